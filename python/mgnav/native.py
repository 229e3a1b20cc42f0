"""`core_attr(name)`: a function or class of the Rust extension `mgnav._core`, for the modules that keep a numpy
reference beside it and run that reference without the extension (or with an older build that lacks the name)."""

from __future__ import annotations

from typing import Any


def core_attr(name: str) -> Any:
    """`mgnav._core.<name>`, or None without the extension or without that name in it."""
    try:
        from mgnav import _core
    except ImportError:  # pragma: no cover - the extension is always built in an install
        return None
    return getattr(_core, name, None)
