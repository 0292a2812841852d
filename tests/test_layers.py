"""The pipeline's layering, from the source: which subpackage may import which.

The order is written once, :data:`LAYERS` (lowest first): a subpackage may import those
before it, never one after it ("upward"), anywhere in a file (inside functions too). The
chaining methods of the README's API (``plan.time()``, ``.verify()``, ``.execute()``,
``.report()``) live in ``bob_opt/api.py``, above the stages they chain, so no stage
imports a later one. No module-level import cycle is allowed at all. The README's table
of stages is checked against the same order.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "bob_opt"

#: Lowest first: the shared leaves, then the stages in the order the data goes through
#: them, then what drives them. api chains the stages (bob_opt.plan(...).time().verify()
#: .execute().report()); tasks sits above it (a task file becomes a scene and steps, and
#: Task.plan plans them into api's Plan); the studio, the benches and the CLI drive tasks.
LAYERS = ("errors", "_validate", "_cache", "_lazy", "_precompile", "_geometry", "_sampling", "_toml",
          "_resources", "model", "kinematics", "ik", "collision", "physics", "scene", "planning", "timing",
          "verify", "hardware", "emulator", "control", "sysid", "report", "api", "tasks",
          "studio", "bench", "cli", "__init__")


def _package(path: Path) -> str:
    rel = path.relative_to(ROOT)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    """The bob_opt modules ``path`` imports (anywhere, or at module level only)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else ast.walk(tree)
    found = set()
    for node in nodes:
        if top_level_only and isinstance(node, ast.If):  # `if TYPE_CHECKING:` is for checkers
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bob_opt"):
            found.add(node.module)
            if node.module != "bob_opt":  # `from bob_opt import x`: the package's names
                found.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("bob_opt"))
    return found


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _sources() -> list[Path]:
    return sorted(p for p in ROOT.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_subpackage_has_a_layer():
    assert {_package(p) for p in _sources()} <= set(LAYERS)


def test_no_import_runs_up_the_layers():
    rank = {name: k for k, name in enumerate(LAYERS)}
    upward: dict[tuple[str, str], set[str]] = defaultdict(set)
    for path in _sources():
        here = _package(path)
        for module in _imports(path):
            parts = module.split(".")
            if len(parts) < 2 or parts[1] == "__version__":
                continue  # the package itself: its lazy names and version, above all
            there = parts[1]
            if there != here and there in rank and rank[there] > rank[here]:
                upward[(here, there)].add(str(path.relative_to(ROOT)))
    assert not upward, f"imports that run up the layers: {dict(upward)}"


def test_no_module_level_import_cycle():
    modules = {_module_name(p): p for p in _sources()}
    graph = {name: {m for m in _imports(path, top_level_only=True) if m in modules and m != name}
             for name, path in modules.items()}
    state: dict[str, int] = {}  # 1: on the stack, 2: done

    def visit(name: str, stack: list[str]) -> None:
        state[name] = 1
        for nxt in sorted(graph[name]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt] if nxt in stack else [name, nxt]
                raise AssertionError(f"module-level import cycle: {' -> '.join(cycle)}")
            if nxt not in state:
                visit(nxt, stack + [nxt])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])


def test_the_walk_finds_imports_inside_functions(tmp_path):
    """Imports inside functions are found too (a late import is still an edge)."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from bob_opt.report.writer import write_outputs\n"
                     "import bob_opt.model\n")
    assert _imports(probe) >= {"bob_opt.report.writer", "bob_opt.model"}
    assert "bob_opt.report.writer" not in _imports(probe, top_level_only=True)


def test_the_readmes_table_of_stages_is_in_layer_order():
    """The README's table names every subpackage with a layer of its own (not the shared
    leaves), each once, in :data:`LAYERS` order."""
    readme = (ROOT.parent / "README.md").read_text(encoding="utf-8")
    rows = [line for line in readme.splitlines() if line.startswith("| ") and "`bob_opt/" in line]
    named = []
    for row in rows:
        where = row.split("|")[2]
        first = where.split("`bob_opt/")[1].split("`")[0]
        named.append(first.rstrip("/").removesuffix(".py"))
    stages = [name for name in LAYERS if not name.startswith("_") and name != "errors"]
    assert named == stages, f"README's table: {named}, layers: {stages}"


#: The API's entry points that choose the default arm model when given none: {name: (the
#: model's parameter, its position)}. Inside the library every call passes one, so that a
#: model given at the top (``--model FILE``, ``Scene(model=...)``) is the one used all
#: the way down. The CLI picks the model a run uses, and the benches measure the
#: default arm: they may leave it to the default.
ENTRY_POINTS = {"forward_kinematics": ("model", 2), "frames": ("model", 2),
                "inverse_kinematics": ("model", 4), "solve_closed_form": ("model", 4),
                "solve_ik": ("model", 4), "Scene": ("model", 1), "reachable": ("where", 0),
                "load_task": ("model", 1), "time_path": ("limits", 2)}


def test_the_library_passes_its_model_to_the_entry_points_that_default_it():
    import inspect

    from bob_opt.ik.closed_form import inverse_kinematics, solve_closed_form
    from bob_opt.ik.nlp import solve_ik
    from bob_opt.ik.reach import reachable
    from bob_opt.kinematics.forward import forward_kinematics, frames
    from bob_opt.scene.scene import Scene
    from bob_opt.tasks.task import load_task
    from bob_opt.timing import time_path

    for name, func in [("forward_kinematics", forward_kinematics), ("frames", frames),
                       ("inverse_kinematics", inverse_kinematics),
                       ("solve_closed_form", solve_closed_form), ("solve_ik", solve_ik),
                       ("Scene", Scene.__init__), ("reachable", reachable),
                       ("load_task", load_task), ("time_path", time_path)]:
        params = [p for p in inspect.signature(func).parameters if p != "self"]
        key, index = ENTRY_POINTS[name]
        assert params.index(key) == index and \
            inspect.signature(func).parameters[key].default is None, name
    missing = []
    for path in _sources():
        if _package(path) in ("cli", "bench"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Call):
                continue
            func = node.func
            name = func.id if isinstance(func, ast.Name) else \
                func.attr if isinstance(func, ast.Attribute) else None
            if name not in ENTRY_POINTS:
                continue
            key, index = ENTRY_POINTS[name]
            if len(node.args) > index or any(isinstance(a, ast.Starred) for a in node.args) \
                    or any(k.arg in (key, None) for k in node.keywords):
                continue
            missing.append(f"{path.relative_to(ROOT)}:{node.lineno} {name}(...) without {key}")
    assert not missing, "\n".join(missing)


def test_no_subpackage_imports_another_ones_private_names():
    """A leading underscore is private to its subpackage (the shared leaves, bob_opt/_*.py,
    are public to all): no import of ``_name`` from another subpackage."""
    found = []
    for path in _sources():
        here = _package(path)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.ImportFrom) and node.module
                    and node.module.startswith("bob_opt.")):
                continue
            parts = node.module.split(".")
            if parts[1] == here:
                continue
            private = [a.name for a in node.names if a.name.startswith("_")
                       and not a.name.startswith("__")]
            private += [p for p in parts[2:] if p.startswith("_") and not p.startswith("__")]
            if private:
                found.append(f"{path.relative_to(ROOT)}: {node.module} {private}")
    assert not found, "\n".join(found)
