"""``python -m bob_opt.cli``: the ``bob`` command."""

from bob_opt.cli import entry

entry()
