"""Habitat interop: habitat-lab's dataset layouts, built-in scenes exported for habitat-sim, and an agent and
environment backend for an official habitat install.

What needs nothing beyond the project (pure Python, importable everywhere):

- `mgnav.habitat.datasets`: episode files in habitat-lab's PointNav-v1 (ImageNav) and InstanceImageNav-v1 layouts,
  both ways;
- `mgnav.habitat.export`: `mgnav export habitat SCENE_SEED --out DIR` (a habitat-sim scene dataset);
- `mgnav.habitat.observations`: habitat observation keys, depth units and actions mapped onto the project's,
  and tours recorded along a navmesh path.

What needs habitat-lab (`mgnav.habitat.agent`) or habitat-sim (`mgnav.habitat.env`) goes through `require`, which
raises one ImportError line naming what to install.
"""

from __future__ import annotations

import importlib
from types import ModuleType

_INSTALL = {
    "habitat": "habitat-lab is not installed: pip install habitat-lab==0.3.320260507 (see docs/habitat.md)",
    "habitat_sim": "habitat-sim is not installed: conda install habitat-sim -c conda-forge -c aihabitat (see docs/habitat.md)",
}


def require(module: str) -> ModuleType:
    """Import `habitat` or `habitat_sim`, or raise an ImportError of one line that says how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(_INSTALL.get(module, f"{module} is not installed")) from exc


def available(module: str) -> bool:
    try:
        require(module)
    except ImportError:
        return False
    return True


__all__ = ["require", "available"]
