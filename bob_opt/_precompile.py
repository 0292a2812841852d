"""A run's kernels compiled in a second process while the run goes on.

numba compiles a kernel at its first call and keeps it in its cache on disk, so the first
run on a machine (an empty cache) compiles for seconds, one kernel after another, on one
core while the other waits. ``bob run`` therefore starts a helper at once (:func:`start`,
``python -m bob_opt.cli.precompile`` with the kernels' group names): it calls each group's
kernels on a tiny problem, in the order the run first needs them, and writes each group's
name on its output once the group is in the cache. The run, at a group's first call,
waits for that name (:func:`ready`) and then loads the kernels from the cache, while it
has imported, read its task and planned in the meantime.

Where the cache already holds them the helper only looks and names them, well before the
run needs them. Where it cannot help (no writable cache, a helper that fails, is killed
or takes longer than :data:`WAIT`), the run compiles the kernel itself, as without it.
:func:`stop` ends a helper the run no longer needs.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time

#: The helper's module (``python -m``).
HELPER = "bob_opt.cli.precompile"
#: [s] The longest a run waits for the helper in all, on a busy machine too, before it
#: compiles a kernel itself.
WAIT = 120.0

_helper: subprocess.Popen | None = None
_named: set[str] = set()
_waited = 0.0


def start(groups: list[str]) -> None:
    """Start the helper on ``groups`` (the names its module knows), unless one runs or ran
    in this process already, or ``BOB_OPT_PRECOMPILE=0``."""
    global _helper
    if _helper is not None or _named or os.environ.get("BOB_OPT_PRECOMPILE", "1") == "0":
        return
    try:
        # unbuffered: a line read takes no more than the line, so select() sees the rest
        _helper = subprocess.Popen([sys.executable, "-m", HELPER, *groups], bufsize=0,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL)
    except OSError:  # no process to spare: the run compiles what it needs itself
        _helper = None


def ready(group: str) -> None:
    """Return once the helper has named ``group`` (its kernels are in the cache), or has
    ended, or has had :data:`WAIT` seconds in all; at once when no helper runs."""
    global _waited
    if _helper is None or group in _named:
        return
    out = _helper.stdout
    assert out is not None
    t0 = time.monotonic()
    try:
        while group not in _named:
            left = WAIT - _waited - (time.monotonic() - t0)
            if left <= 0 or not select.select([out], [], [], left)[0]:
                stop()
                return
            line = out.readline()
            if not line:  # the helper ended without naming it
                stop()
                return
            _named.add(line.decode(errors="replace").strip())
    finally:
        _waited += time.monotonic() - t0


def stop() -> None:
    """End the helper, if one runs (a kernel it was compiling is then compiled, if ever
    needed, by whoever calls it first)."""
    global _helper
    helper, _helper = _helper, None
    if helper is None:
        return
    if helper.poll() is None:
        helper.kill()
    helper.wait()
    if helper.stdout is not None:
        helper.stdout.close()
