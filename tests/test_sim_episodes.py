"""Episodes: reachable, stored geodesics reproduced, Habitat layout, validated loading, goal images."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mgnav.errors import ConfigError, EpisodeError
from mgnav.sim import DIFFICULTY_BINS, SceneConfig, World, generate_episodes, generate_scene, load_episodes, render_goal, save_episodes


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(1001, SceneConfig(min_rooms=3, max_rooms=4)), resolution=64)
    yield w
    w.close()


@pytest.fixture(scope="module")
def episodes(world):
    return {t: generate_episodes(t, [world], 4, seed=0, progress=False) for t in ("imagenav", "instance-imagenav")}


def test_episodes_are_reachable_and_geodesics_reproduce(world, episodes) -> None:
    for task, eps in episodes.items():
        assert len(eps) == 4, task
        for ep in eps:
            assert world.is_navigable(ep.start_position)
            d = world.geodesic_to_goals(ep.start_position, ep.success_points())
            assert math.isfinite(d)
            assert d == pytest.approx(ep.geodesic_distance, abs=1e-4)
            lo, hi = DIFFICULTY_BINS[ep.difficulty]
            assert lo <= ep.geodesic_distance <= hi
            assert ep.geodesic_distance >= ep.euclidean_distance - 1e-4


def test_instance_goals_have_visible_view_points(world, episodes) -> None:
    for ep in episodes["instance-imagenav"]:
        g = ep.goal
        assert g.object_category == world.scene.objects[g.object_id].category
        assert all(world.is_navigable(v.position) for v in g.view_points)
        view = render_goal(world, ep)
        assert (view["instance"] == g.object_id).mean() >= 0.01
        assert view["rgb"].shape == (64, 64, 3)


def test_imagenav_goal_image_is_rendered_at_goal(world, episodes) -> None:
    ep = episodes["imagenav"][0]
    assert np.allclose(np.array(ep.image_goal.position) - [0, world.agent.camera_height, 0], ep.goal.position)
    assert np.median(render_goal(world, ep)["depth"]) >= 0.8


def test_goal_images_of_another_robot(world, episodes) -> None:
    """An ImageNav goal is seen by the evaluated robot's own camera at the goal (habitat-lab's ImageGoalSensor);
    an InstanceImageNav goal image keeps its stored camera, whoever is evaluated."""
    from mgnav.embodiment import DEFAULT
    from mgnav.sim.episodes import yaw_from_quaternion

    tall = DEFAULT.replace(name="tall", sensor_height=1.25, rgb_width=64, rgb_height=64, depth_width=64, depth_height=64)
    with World(world.scene, embodiment=tall) as other:
        ep = episodes["imagenav"][0]
        yaw = yaw_from_quaternion(ep.image_goal.rotation)
        goal = render_goal(other, ep)["rgb"]
        assert np.array_equal(goal, other.render(np.asarray(ep.goal.position), yaw)["rgb"])
        assert not np.array_equal(goal, render_goal(world, ep)["rgb"])  # 0.37 m higher: another picture
        inst = episodes["instance-imagenav"][0]
        cam = np.asarray(inst.image_goal.position)
        stored = other.render(cam - [0, tall.sensor_height, 0], yaw_from_quaternion(inst.image_goal.rotation))
        assert np.array_equal(render_goal(other, inst)["rgb"], stored["rgb"])


def test_habitat_layout_round_trip(tmp_path, episodes) -> None:
    for task, eps in episodes.items():
        path = tmp_path / f"{task}.json.gz"
        save_episodes(path, eps)
        again = load_episodes(path)
        assert [e.to_dict() for e in again] == [e.to_dict() for e in eps]
    raw = episodes["instance-imagenav"][0].to_dict()
    for key in ("episode_id", "scene_id", "start_position", "start_rotation", "goals", "goal_object_id", "object_category"):
        assert key in raw
    goal = raw["goals"][0]
    assert {"position", "radius", "view_points", "image_goals"} <= goal.keys()
    assert {"position", "rotation", "hfov", "image_dimensions"} <= goal["image_goals"][0].keys()


def test_malformed_episode_files(tmp_path, episodes) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2")
    with pytest.raises(EpisodeError, match="does not parse"):
        load_episodes(bad)
    bad.write_text(json.dumps({"version": 1, "task": "imagenav"}))
    with pytest.raises(EpisodeError, match="episodes"):
        load_episodes(bad)
    d = episodes["imagenav"][0].to_dict()
    d["start_rotation"] = [0, 0, 0, 3]
    bad.write_text(json.dumps({"version": 1, "task": "imagenav", "episodes": [d]}))
    with pytest.raises(EpisodeError, match="unit quaternion"):
        load_episodes(bad)
    d = episodes["imagenav"][0].to_dict()
    del d["goals"][0]["position"]
    bad.write_text(json.dumps({"version": 1, "task": "imagenav", "episodes": [d]}))
    with pytest.raises(EpisodeError, match="malformed"):
        load_episodes(bad)
    with pytest.raises(EpisodeError, match="does not exist"):
        load_episodes(tmp_path / "nope.json")
    with pytest.raises(ConfigError, match="objectnav"):
        generate_episodes("objectnav", [], 1)
