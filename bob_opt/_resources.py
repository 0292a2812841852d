"""The source checkout's folders beside the package, found in one place.

* ``meshes/`` -- the collision meshes (STL) and their sphere covers, which ``bob meshes``
  writes and the collision world reads;
* ``tasks/`` -- the shipped task files, which the benches and the goldens run.

A clone, and the editable install the README uses, have both. An installed wheel has
neither: the collision world then generates its meshes in memory, ``bob export urdf``
writes generated ones, and whatever needs a shipped task says which file is missing.
"""

from __future__ import annotations

from pathlib import Path

from bob_opt.errors import InputError

#: The folder holding ``bob_opt/``: the source checkout's top.
CHECKOUT = Path(__file__).resolve().parent.parent
#: The collision meshes and sphere covers (may be missing outside a checkout).
MESH_DIR = CHECKOUT / "meshes"
#: The shipped task files (may be missing outside a checkout).
TASKS_DIR = CHECKOUT / "tasks"


def shipped_task(name: str) -> Path:
    """The shipped task file ``tasks/<name>.toml``, or an :class:`InputError` saying it
    lives in a source checkout."""
    path = TASKS_DIR / f"{name}.toml"
    if not path.is_file():
        raise InputError("task", f"the shipped task {path} is not there: the shipped tasks "
                         f"live in a source checkout's tasks/ (clone the repository and "
                         f"install it with pip install -e .)")
    return path
