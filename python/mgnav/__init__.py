"""MG-Nav: dual-scale zero-shot visual navigation with a Sparse Spatial Memory Graph.

Data flows one way: ``sim -> perception -> smg (Rust core) -> agent -> sim``; ``eval`` drives it.
"""

from __future__ import annotations

from mgnav._core import __version__
from mgnav.errors import *  # noqa: F401,F403
from mgnav.errors import __all__ as _errors_all

__all__ = ["__version__", *_errors_all]
