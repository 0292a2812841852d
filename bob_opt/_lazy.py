"""Lazy public names for a package (PEP 562), so that importing it loads nothing heavy.

    if TYPE_CHECKING:
        from bob_opt.timing.trajectory import Trajectory, TrajectorySample

    __getattr__, __dir__, __all__ = attach(__name__)

The package's ``if TYPE_CHECKING:`` imports are the one list of its lazy names: type
checkers read them as imports, and :func:`attach` reads them (from the package's
source) as the names to load. A name is imported from its module the first time it is
read, then kept in the package's namespace. ``dir(package)`` lists every public name
before any is loaded.
"""

from __future__ import annotations

import ast
import importlib
import sys
import types
from pathlib import Path
from typing import Any, Callable


def attach(package: str) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package``: its public names are those
    its ``if TYPE_CHECKING:`` block imports, each from the module it names there."""
    file = sys.modules[package].__file__
    assert file is not None, package
    names = _type_checking_imports(file)

    def __getattr__(name: str) -> Any:
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *names})

    # A name that is also its module's (bob_opt.planning.astar, the function, in the
    # module astar): importing the submodule binds the package's attribute to the
    # module. The package keeps the name for the function, as an eager import would.
    shadowed = {name for name, module in names.items() if module == f"{package}.{name}"}
    if shadowed:
        sys.modules[package].__class__ = _keeping(shadowed)
    return __getattr__, __dir__, sorted(names)


def _type_checking_imports(path: str) -> dict[str, str]:
    """{name: module} of the ``from MODULE import NAME`` lines in the top-level
    ``if TYPE_CHECKING:`` blocks of the source at ``path``."""
    tree = ast.parse(Path(path).read_text(encoding="utf-8"))
    names: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) \
                and node.test.id == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.module and not stmt.level:
                    names.update({a.asname or a.name: stmt.module for a in stmt.names})
    if not names:
        raise ImportError(f"{path}: no 'if TYPE_CHECKING:' imports to take lazy names from")
    return names


def _keeping(shadowed: set[str]) -> type:
    class LazyPackage(types.ModuleType):
        def __setattr__(self, name: str, value: Any) -> None:
            if name in shadowed and isinstance(value, types.ModuleType):
                return  # the submodule stays in sys.modules; the name stays the function
            super().__setattr__(name, value)

    return LazyPackage


class _Deferred(types.ModuleType):
    """A stand-in for a module not yet imported: the first attribute read imports the
    real module (taking the stand-in's place in ``sys.modules``) and is answered by it,
    as is every read after. Unlike :class:`importlib.util.LazyLoader`'s modules, an
    ``import`` statement of the name does not count as a use (it reads ``__spec__``,
    which the stand-in has)."""

    def __getattr__(self, attr: str) -> Any:
        real = self.__dict__.get("_real")
        if real is None:
            if sys.modules.get(self.__name__) is self:
                del sys.modules[self.__name__]
            real = importlib.import_module(self.__name__)
            self.__dict__["_real"] = real
        return getattr(real, attr)


def defer_module(name: str) -> None:
    """Put a stand-in for ``name`` in ``sys.modules`` (:class:`_Deferred`) that imports
    the module when it is first used, so that a library importing it at module level for
    an optional feature does not pay for it. Nothing happens when it is already
    imported or cannot be found."""
    import importlib.util

    if name in sys.modules:
        return
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return
    if spec is None:
        return
    stand_in = _Deferred(name)
    stand_in.__spec__ = spec
    sys.modules[name] = stand_in


def import_toppra():
    """toppra, without the ~0.5 s of ``matplotlib.pyplot`` that its algorithm and
    parametrizer modules import at module level only for their plotting helpers:
    pyplot is deferred (:func:`defer_module`) and loads if anything uses it."""
    if "toppra" not in sys.modules:
        defer_module("matplotlib.pyplot")
    import toppra

    return toppra
