"""``python -m bob_opt.cli.precompile GROUP...``: the helper of :mod:`bob_opt._precompile`.

Compiles each named group of kernels in turn, unless numba's cache holds it already, and
writes the group's name on a line of its own once the group is in the cache. Exits at
once, naming nothing, where numba has no cache to write to: the run then compiles for
itself.
"""

from __future__ import annotations

import importlib
import sys

#: Each group: the module whose ``warm_up()`` compiles it, and the kernel whose place in
#: the cache says it is there already; in the order a run first calls them.
GROUPS = {"bounds": ("bob_opt.collision.bounds", "_pair_bounds"),
          "motion": ("bob_opt.collision.motion", "_lowest"),
          "monitor": ("bob_opt.control.monitor", "tip_deviation")}


def _in_cache(kernel) -> bool:
    """Whether numba's cache holds ``kernel`` for its present source (numba's own index;
    read through its private API, so any failure counts as no)."""
    try:
        return bool(kernel._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 (a guess only: the warm-up is always correct)
        return False


def _cached() -> bool:
    """Whether numba keeps what it compiles here (its cache folder can be written)."""
    import os

    from bob_opt.kinematics.forward import place_bodies

    path = getattr(getattr(place_bodies, "_cache", None), "_cache_path", None)
    return path is not None and os.access(path, os.W_OK)


def main(argv: list[str]) -> int:
    unknown = [g for g in argv if g not in GROUPS]
    if unknown:
        print(f"unknown kernel groups: {', '.join(unknown)} (known: {', '.join(GROUPS)})",
              file=sys.stderr)
        return 2
    if not argv or not _cached():
        return 0
    # The first group in the cache: the rest is taken to be there too (a run that found
    # it cold filled the cache), so a warm machine spends no more than this look.
    first = importlib.import_module(GROUPS[argv[0]][0])
    warm = _in_cache(getattr(first, GROUPS[argv[0]][1]))
    for name in argv:
        if not warm:
            importlib.import_module(GROUPS[name][0]).warm_up()
        try:
            print(name, flush=True)
        except BrokenPipeError:  # the run has ended: nothing is waiting
            return 0
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
