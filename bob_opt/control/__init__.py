"""Control: the feedforward velocity PID executor and its monitoring."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.control.executor import ExecutionRecord, ExecutorConfig, PIDGains, execute

#: The public names: those imported for type checkers above, each loaded on first use.
__getattr__, __dir__, __all__ = attach(__name__)
