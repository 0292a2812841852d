"""A cache on disk for generated text that is slow to make and fully determined by its
inputs (the emulated arm's MJCF: trimesh, boolean unions and FK to build, a few
milliseconds to read).

The folder is ``$BOB_OPT_CACHE``, else ``$XDG_CACHE_HOME/bob_opt``, else
``~/.cache/bob_opt``; ``BOB_OPT_CACHE=off`` turns the cache off. An entry's name is the
SHA-256 of everything it was made from, the generating code's source included
(:func:`source_digest`), so a changed input or a changed program never reads an old
entry. Entries are written atomically; a folder that cannot be written only means the
text is made again next time.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Callable

_ROOT = Path(__file__).resolve().parent
_MEMORY: dict[str, str] = {}
_DIGESTS: dict[tuple[str, ...], str] = {}


def folder() -> Path | None:
    """The cache folder, or None when the cache is off."""
    explicit = os.environ.get("BOB_OPT_CACHE")
    if explicit is not None:
        return None if explicit.strip().lower() in ("", "off", "0", "no") else Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "bob_opt"


def source_digest(*packages: str) -> str:
    """SHA-256 of the source of ``packages`` (subfolders of bob_opt, e.g. "model"), and
    of the package's data files there: what a generated entry depends on."""
    key = tuple(sorted(packages))
    if key not in _DIGESTS:
        h = hashlib.sha256()
        for name in key:
            for path in sorted((_ROOT / name).rglob("*")):
                if path.suffix in (".py", ".toml") and "__pycache__" not in path.parts:
                    h.update(str(path.relative_to(_ROOT)).encode() + b"\0" + path.read_bytes())
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def cached_text(kind: str, key: str, make: Callable[[], str]) -> str:
    """The text for ``key`` (a string that determines it fully): from this process's
    memory, else the cache folder, else ``make()`` (then stored)."""
    name = hashlib.sha256(f"{kind}\0{key}".encode()).hexdigest()
    text = _MEMORY.get(name)
    if text is not None:
        return text
    root = folder()
    path = root / kind / f"{name}.txt" if root is not None else None
    if path is not None:
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            text = None
    if text is None:
        text = make()
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(f".{name}.{os.getpid()}.tmp")
                tmp.write_text(text, encoding="utf-8")
                os.replace(tmp, path)
            except OSError:
                pass
    _MEMORY[name] = text
    return text
