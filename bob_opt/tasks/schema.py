"""Validated reading of task files: :class:`~bob_opt._toml.Table` (every error names
the file, the key path and the problem; unknown keys are errors), shared with the arm
model's reader."""

from bob_opt._toml import Table, load_toml

__all__ = ["Table", "load_toml"]
