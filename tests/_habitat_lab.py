"""habitat-lab's own dataset classes, imported where habitat-lab is installed (`pip install --no-deps
habitat-lab==0.3.320260507` and its light dependencies; see docs/habitat.md). habitat-sim, magnum, corrade, numba
and habitat-lab's top-down map module are stubbed while importing: the dataset code never calls them. The stubs
are removed from sys.modules afterwards, so no other test sees a fake habitat_sim."""

from __future__ import annotations

import functools
import importlib.machinery
import sys
import types
import warnings

_STUBBED = ("habitat_sim", "habitat_sim.agent", "habitat_sim.agent.agent", "habitat_sim.utils", "habitat_sim.utils.common",
            "habitat_sim.physics", "habitat_sim.gfx", "habitat_sim.logging", "habitat_sim.nav", "habitat_sim.sensor",
            "habitat_sim.simulator", "habitat_sim.sim", "magnum", "corrade",
            "habitat.utils.visualizations", "habitat.utils.visualizations.maps",
            "habitat.utils.visualizations.fog_of_war", "habitat.utils.visualizations.utils")


class _Meta(type):
    def __getattr__(cls, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _Stub

    def __or__(cls, other):
        return cls

    __ror__ = __or__

    def __getitem__(cls, key):
        return cls


class _Stub(metaclass=_Meta):
    def __init__(self, *args, **kwargs):
        pass


class _Module(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _Stub


def _identity(*args, **kwargs):
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]
    return lambda f: f


@functools.lru_cache(maxsize=1)
def load() -> types.SimpleNamespace | None:
    """habitat-lab's dataset and episode classes, or None where habitat-lab (or a dependency) is absent."""
    stubs: dict[str, types.ModuleType] = {}
    for name in _STUBBED:
        m = _Module(name)
        m.__path__ = []  # type: ignore[attr-defined]
        m.__spec__ = importlib.machinery.ModuleSpec(name, None)
        stubs[name] = m
    numba = types.ModuleType("numba")
    numba.njit = numba.jit = _identity  # type: ignore[attr-defined]
    stubs["numba"] = numba
    for name, m in stubs.items():
        parent, _, child = name.rpartition(".")
        if parent in stubs:
            setattr(stubs[parent], child, m)
    inserted = [name for name in stubs if name not in sys.modules]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys.modules.update({name: stubs[name] for name in inserted})
        try:
            import attr
            import habitat
            from habitat.datasets.image_nav.instance_image_nav_dataset import InstanceImageNavDatasetV1
            from habitat.datasets.pointnav.pointnav_dataset import PointNavDatasetV1
            from habitat.tasks.nav import instance_image_nav_task as iin
            from habitat.tasks.nav import nav, object_nav_task
        except Exception:  # noqa: BLE001 - any failure means: not usable here
            return None
        finally:
            for name in inserted:
                if sys.modules.get(name) is stubs[name]:
                    del sys.modules[name]
    return types.SimpleNamespace(
        version=habitat.__version__, attr=attr, PointNavDatasetV1=PointNavDatasetV1,
        InstanceImageNavDatasetV1=InstanceImageNavDatasetV1, classes={
            "NavigationEpisode": nav.NavigationEpisode, "NavigationGoal": nav.NavigationGoal,
            "InstanceImageGoalNavEpisode": iin.InstanceImageGoalNavEpisode, "InstanceImageGoal": iin.InstanceImageGoal,
            "InstanceImageParameters": iin.InstanceImageParameters, "ObjectViewLocation": object_nav_task.ObjectViewLocation,
        })
