"""Control: the feedforward velocity PID executor and its monitoring."""

from bob_opt.control.executor import ExecutionRecord, ExecutorConfig, PIDGains, execute

__all__ = ["ExecutionRecord", "ExecutorConfig", "PIDGains", "execute"]
