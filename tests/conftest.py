"""Shared fixtures: one built-in scene set up once per test session, as `mgnav eval` sets it up (its world,
tour, memory and episodes; `mgnav.scene_setup`), in a session cache that the tests driving `mgnav eval`,
`mgnav viz` or an example pass as their cache, so the suite records the scene's tour and builds its graph once.

Tests marked `slow` (registered in pyproject.toml) are the suite's slowest: they record tours, build graphs, run
whole episodes or start processes; `pytest -m "not slow"` leaves them out for a quick check."""

from __future__ import annotations

import pytest

SCENE_SEED = 1000  # an evaluation scene: `mgnav eval --scene-seeds 1000`
SCENE_TASK = "imagenav"
SCENE_ENCODER = "classical"  # no weights, fast: these tests check the harness, not recall
SCENE_EPISODES = 3


@pytest.fixture(scope="session")
def scene_cache(tmp_path_factory):
    """The session's cache of tours, embeddings, memories and episodes (`--cache` / `MGNAV_CACHE`)."""
    return tmp_path_factory.mktemp("scene-cache")


@pytest.fixture(scope="session")
def prepared_scene(scene_cache):
    """Scene SCENE_SEED prepared in `scene_cache` exactly as `mgnav eval --task imagenav --encoder classical`
    prepares it (default resolution, segmenter and graph settings), with SCENE_EPISODES episodes."""
    from mgnav.scene_setup import prepare_scene

    prepared = prepare_scene(SCENE_SEED, task=SCENE_TASK, episodes=SCENE_EPISODES, encoder=SCENE_ENCODER,
                             cache=scene_cache)
    yield prepared
    prepared.close()


@pytest.fixture(scope="session")
def scene_world(prepared_scene):
    return prepared_scene.world


@pytest.fixture(scope="session")
def scene_tour(prepared_scene):
    return prepared_scene.tour


@pytest.fixture(scope="session")
def scene_memory(prepared_scene):
    return prepared_scene.memory


@pytest.fixture(scope="session")
def scene_episodes(prepared_scene):
    return prepared_scene.episodes
