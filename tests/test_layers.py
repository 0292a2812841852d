"""The pipeline's layering, from the source: which subpackage may import which.

The order is written once, :data:`LAYERS` (lowest first): a subpackage may import those
before it, never one after it ("upward"). The chaining methods of the README's API
(``Plan.time``, ``TimedPlan.verify``, ``VerifiedPlan.execute``, ``Run.report``) and the
arm model's MJCF and URDF writers still import upward, inside functions: they are
:data:`KNOWN_UPWARD`, each named with its file. Any other upward import fails, and so
does a known one that has gone (take it off the list), so the list only shrinks. No
module-level import cycle is allowed at all.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "bob_opt"

#: Lowest first: the shared leaves, then the stages in the order the data goes through
#: them, then what drives them. tasks sits above the stages it builds on (a task file
#: becomes a scene and steps, and Task.plan plans them); report reads the task's figures.
LAYERS = ("errors", "_validate", "_cache", "_lazy", "_geometry", "_sampling", "_toml",
          "model", "kinematics", "ik", "collision", "physics", "scene", "planning", "timing",
          "verify", "hardware", "emulator", "control", "sysid", "tasks", "report", "bench", "cli",
          "__init__")

#: (importer, imported): files. To be removed by the one-way pipeline work (issue 26):
#: the chaining methods move to one API module. (model/ is a leaf: its MJCF, URDF and
#: inverse dynamics are physics/.)
KNOWN_UPWARD = {
    ("planning", "timing"): {"planning/plan.py"},
    ("timing", "verify"): {"timing/plan.py"},
    ("verify", "control"): {"verify/plan.py"},
    ("control", "report"): {"control/run.py"},
}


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


def test_no_import_runs_up_the_layers_but_the_known_ones():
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
    new = {edge: files for edge, files in upward.items() if edge not in KNOWN_UPWARD}
    assert not new, f"imports that run up the layers: {new}"
    spread = {edge: files - KNOWN_UPWARD[edge] for edge, files in upward.items()
              if edge in KNOWN_UPWARD and files - KNOWN_UPWARD[edge]}
    assert not spread, f"known upward imports in new files: {spread}"
    gone = {edge for edge in KNOWN_UPWARD if edge not in upward}
    assert not gone, f"fixed, so take them off KNOWN_UPWARD: {gone}"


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
    """What makes the known list honest: imports inside functions are found too."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from bob_opt.report.writer import write_outputs\n"
                     "import bob_opt.model\n")
    assert _imports(probe) >= {"bob_opt.report.writer", "bob_opt.model"}
    assert "bob_opt.report.writer" not in _imports(probe, top_level_only=True)
