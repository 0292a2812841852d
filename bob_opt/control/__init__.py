"""Control: the feedforward velocity PID executor and its monitoring."""

from __future__ import annotations

from typing import TYPE_CHECKING

from bob_opt._lazy import attach

if TYPE_CHECKING:
    from bob_opt.control.executor import ExecutionRecord, ExecutorConfig, PIDGains, execute

__getattr__, __dir__, __all__ = attach(__name__, {
    "ExecutionRecord": "bob_opt.control.executor",
    "ExecutorConfig": "bob_opt.control.executor",
    "PIDGains": "bob_opt.control.executor",
    "execute": "bob_opt.control.executor",
})
