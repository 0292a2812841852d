"""Lazy public names for a package (PEP 562), so that importing it loads nothing heavy.

    __getattr__, __dir__, __all__ = attach(__name__, {"Trajectory": "bob_opt.timing.trajectory"})

A name is imported from its module the first time it is read, then kept in the
package's namespace. ``dir(package)`` lists every public name before any is loaded.
Type checkers see the same names through the package's ``if TYPE_CHECKING:`` imports.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any, Callable, Mapping


def attach(package: str, names: Mapping[str, str]
           ) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` for ``package``, whose public ``names`` are
    each defined in the module named by its value."""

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


def _keeping(shadowed: set[str]) -> type:
    class LazyPackage(types.ModuleType):
        def __setattr__(self, name: str, value: Any) -> None:
            if name in shadowed and isinstance(value, types.ModuleType):
                return  # the submodule stays in sys.modules; the name stays the function
            super().__setattr__(name, value)

    return LazyPackage
