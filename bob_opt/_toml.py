"""Validated reading of TOML files (task files, the arm model file): every error names
the file, the key path and the problem.

A :class:`Table` wraps one TOML table. Each accessor checks type and range and records
the key as known; :meth:`Table.done` then rejects any key that was not read, so a typo
is an error, not a silently ignored setting. The error raised is an
:class:`~bob_opt.errors.InputError` (task files) or the subclass a reader chooses
(:class:`~bob_opt.errors.ModelError` for the arm model).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Iterator, Sequence

from bob_opt.errors import InputError

_MISSING = object()


def load_toml(path: str | Path, error: type[InputError] = InputError,
              what: str = "a task file") -> "Table":
    """Read a TOML file into a :class:`Table`; a missing or broken file is an ``error``
    (``what`` the file should be, for the message)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise error("file", "not found", str(path)) from None
    except IsADirectoryError:
        raise error("file", f"is a directory, not {what}", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise error("file", f"not valid TOML ({exc})", str(path)) from None
    except UnicodeDecodeError:
        raise error("file", "not valid UTF-8 text", str(path)) from None
    return Table(data, "", str(path), error)


class Table:
    """One TOML table with a key path (``holders[2]``) and its source file."""

    def __init__(self, data: Any, path: str, source: str,
                 error: type[InputError] = InputError) -> None:
        if not isinstance(data, dict):
            raise error(path or "<root>", f"expected a table, got {_kind(data)}", source)
        self._data = data
        self.path = path
        self.source = source
        self._error = error
        self._seen: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def error(self, name: str, problem: str) -> InputError:
        return self._error(self.key(name), problem, self.source)

    def has(self, name: str) -> bool:
        return name in self._data

    def _get(self, name: str, default: Any) -> Any:
        self._seen.add(name)
        if name in self._data:
            return self._data[name]
        if default is _MISSING:
            raise self.error(name, "missing required key")
        return default

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        """The value as written, marked as read (for keys of more than one type)."""
        return self._get(name, default)

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        min: float | None = None,
        max: float | None = None,
        positive: bool = False,
    ) -> float:
        value = self._get(name, default)
        return _check_number(value, self, name, min, max, positive)

    def integer(self, name: str, default: Any = _MISSING, *, min: int | None = None,
                max: int | None = None) -> int:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {_kind(value)}")
        return _check_range(value, self, name, min, max)

    def string(self, name: str, default: Any = _MISSING, *,
               choices: Sequence[str] | None = None) -> str:
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {_kind(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"unknown value {value!r}; expected one of {', '.join(choices)}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {_kind(value)}")
        return value

    def vector(self, name: str, length: int, default: Any = _MISSING, *,
               min: float | None = None, max: float | None = None) -> tuple[float, ...]:
        value = self._get(name, default)
        if not isinstance(value, list) or len(value) != length:
            raise self.error(name, f"expected a list of {length} numbers, got {_kind(value)}")
        return tuple(
            _check_number(v, self, f"{name}[{i}]", min, max, False) for i, v in enumerate(value)
        )

    def vector3(self, name: str, default: Any = _MISSING, *, min: float | None = None,
                max: float | None = None) -> tuple[float, float, float]:
        """:meth:`vector` of length 3, typed as a point."""
        x, y, z = self.vector(name, 3, default, min=min, max=max)
        return x, y, z

    def points(self, name: str, dim: int, *, min_count: int = 1) -> list[tuple[float, ...]]:
        value = self._get(name, _MISSING)
        if not isinstance(value, list) or len(value) < min_count:
            raise self.error(name, f"expected a list of at least {min_count} points, "
                                   f"got {_kind(value)}")
        out = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != dim:
                raise self.error(f"{name}[{i}]", f"expected {dim} numbers, got {_kind(p)}")
            out.append(tuple(_check_number(v, self, f"{name}[{i}][{k}]", None, None, False)
                             for k, v in enumerate(p)))
        return out

    def table(self, name: str, default: Any = _MISSING) -> "Table":
        value = self._get(name, default)
        return Table(value, self.key(name), self.source, self._error)

    def tables(self, name: str, *, min_count: int = 0) -> list["Table"]:
        value = self._get(name, [] if min_count == 0 else _MISSING)
        if not isinstance(value, list):
            raise self.error(name, f"expected a list of tables, got {_kind(value)}")
        if len(value) < min_count:
            raise self.error(name, f"needs at least {min_count} entries, got {len(value)}")
        return [Table(v, f"{self.key(name)}[{i}]", self.source, self._error)
                for i, v in enumerate(value)]

    def items(self) -> Iterator[tuple[str, Any]]:
        return iter(self._data.items())

    def done(self) -> None:
        """Raise on the first key that no accessor read (a typo or an unknown setting)."""
        unknown = [k for k in self._data if k not in self._seen]
        if unknown:
            known = sorted(self._seen)
            raise self.error(unknown[0], f"unknown key; known keys here: {', '.join(known)}")


def _check_number(value: Any, table: Table, name: str, min: float | None, max: float | None,
                  positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise table.error(name, f"expected a number, got {_kind(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise table.error(name, f"must be finite, got {value}")
    if positive and value <= 0:
        raise table.error(name, f"must be > 0, got {value}")
    return _check_range(value, table, name, min, max)


def _check_range(value, table: Table, name: str, min, max):
    if min is not None and value < min:
        raise table.error(name, f"must be >= {min}, got {value}")
    if max is not None and value > max:
        raise table.error(name, f"must be <= {max}, got {value}")
    return value


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__
