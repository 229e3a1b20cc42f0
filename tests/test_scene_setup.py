"""Scene set-up (`mgnav.scene_setup`): the cache keys `mgnav eval` has always used, a second set-up read from the
cache, the evaluation worker's set-up being the same one, hand-made scenes and bad settings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mgnav.errors import ConfigError
from mgnav.perception import load_encoder
from mgnav.scene_setup import SceneSetup, prepare_scene, scene_id, tour_dir
from mgnav.sim import SceneConfig, generate_scene


def test_cache_layout_is_the_one_eval_results_name(prepared_scene, scene_cache, scene_tour, scene_memory,
                                                   scene_episodes):
    p = prepared_scene
    assert p.tour_dir == tour_dir(scene_cache, 1000) == scene_cache / "tours" / "mgnav_01000-rust-v1"
    assert scene_tour.root == p.tour_dir and scene_tour.meta["scene_id"] == scene_id(1000)
    assert p.memory_key == f"memory/mgnav_01000/{load_encoder('classical').name}-gt-d1-r0.5-rust"
    assert scene_memory.graph.num_nodes > 1 and p.localizer is not None
    assert (scene_cache / "episodes" / "imagenav-mgnav_01000-seed0-n3.json").is_file()
    assert len(scene_episodes) == 3 and {e.scene_id for e in scene_episodes} == {scene_id(1000)}


def test_a_second_set_up_reads_the_cache(prepared_scene, scene_cache):
    before = sorted(f for f in scene_cache.rglob("*") if f.is_file())
    with prepare_scene(1000, prepared_scene.setup, encoder="classical", cache=scene_cache) as again:
        assert sorted(f for f in scene_cache.rglob("*") if f.is_file()) == before  # nothing rebuilt
        assert again._tour is None  # a cached memory does not read the tour
        a, b = prepared_scene.memory, again.memory
        assert np.array_equal(a.graph.positions, b.graph.positions)
        assert np.array_equal(a.keyframe_images, b.keyframe_images) and np.array_equal(a.scan_map, b.scan_map)
        assert [e.to_dict() for e in again.episodes] == [e.to_dict() for e in prepared_scene.episodes]


def test_the_eval_worker_sets_scenes_up_the_same_way(prepared_scene, scene_cache):
    from mgnav.eval.config import EvalConfig
    from mgnav.eval.worker import EpisodeWorker

    config = EvalConfig(task="imagenav", episodes=3, scene_seeds=(1000,), encoder="classical", goal_placement="none")
    worker = EpisodeWorker(config, scene_cache)
    assert worker.setup(1000) == prepared_scene.setup
    assert worker.scene(1000).memory_key == prepared_scene.memory_key
    worker.scene(1000).close()


def test_hand_made_scenes_and_other_resolutions_get_their_own_keys(tmp_path):
    small = generate_scene(5, SceneConfig(min_rooms=3, max_rooms=3))
    one = dataclasses.replace(small, seed=-1, name="flat")
    other = dataclasses.replace(one, objects=one.objects[:-1])
    keys = []
    for scene in (one, other):
        with prepare_scene(scene, memory=False, resolution=32, cache=tmp_path) as p:
            assert p.memory is None and p.episodes == [] and p.memory_key is None
            keys.append(p.tour_dir.name)
    assert keys[0] != keys[1] and all(k.startswith("flat-") and k.endswith("-px32-rust-v1") for k in keys)
    # TinyRenderer's tours keep the keys written before the rasterizer: the two renderers never share one
    with prepare_scene(one, memory=False, resolution=32, cache=tmp_path, renderer="pybullet") as p:
        assert p.tour_dir.name == keys[0].replace("-rust", "") and p.world.renderer_name == "pybullet"
    with pytest.raises(ConfigError, match="renderer"):
        prepare_scene(one, memory=False, cache=tmp_path, renderer="vulkan")


@pytest.mark.parametrize("scene, settings, message", [
    ("1000", {}, "scene seed"),
    (-3, {}, "seed must be >= 0"),
    (1000, {"task": "objectnav"}, "unknown task"),
    (1000, {"episodes": -1}, "episodes"),
    (1000, {"resoluton": 64}, "unknown scene setting"),
])
def test_bad_settings_are_clear_errors(scene, settings, message, tmp_path):
    with pytest.raises(ConfigError, match=message):
        prepare_scene(scene, cache=tmp_path, **settings)


def test_setup_refuses_a_bad_resolution():
    with pytest.raises(ConfigError, match="resolution"):
        SceneSetup(resolution=0)


def test_a_tour_robot_records_its_own_tour_and_the_map_reads_its_camera(tmp_path):
    from mgnav.embodiment import Embodiment
    from mgnav.memory import tour_scan_config

    small = generate_scene(5, SceneConfig(min_rooms=3, max_rooms=3))
    robot = Embodiment.preset("habitat-hm3d-iin").replace(rgb_width=48, rgb_height=48, depth_width=48, depth_height=48)
    with prepare_scene(small, memory=True, tour_robot=robot, encoder="classical", cache=tmp_path) as p:
        tour = p.tour
        assert p.tour_dir.name.startswith("mgnav_00005-rust-habitat-hm3d-iin-") and p.memory_key.count("hm3d") == 1
        assert (tour.meta["hfov"], tour.meta["camera_height"], tour.meta["max_depth"]) == (58.0, 1.31, 5.0)
        assert tour.meta["rgb"]["hfov"] == 42.0 and tour.depth(0).shape[:2] == (48, 48)
        scan = tour_scan_config(tour)
        assert (scan.hfov_deg, scan.camera_height) == (58.0, 1.31) and scan.max_range < 5.0
        assert p.world.embodiment != robot  # episodes are still the built-in robot's
    with prepare_scene(small, memory=False, cache=tmp_path) as built_in:
        assert built_in.tour_dir != p.tour_dir
    with pytest.raises(ConfigError, match="tour_robot"):
        SceneSetup(tour_robot="habitat-hm3d-iin")
