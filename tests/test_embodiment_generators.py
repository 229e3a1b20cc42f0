"""Tours and episodes for another robot: `mgnav tour --embodiment` and `mgnav episodes --embodiment` render
with its cameras at its camera height and keep to its body's navigable space."""

from __future__ import annotations

import json

import numpy as np

from mgnav.cli import main
from mgnav.embodiment import DEFAULT
from mgnav.sim import SceneConfig, World, generate_scene
from mgnav.sim.episodes import load_episodes

ROBOT = DEFAULT.replace(name="tall-wide", rgb_width=40, rgb_height=30, rgb_hfov=60.0, depth_width=32,
                        depth_height=24, depth_hfov=80.0, sensor_height=1.2, radius=0.3, height=1.3)


def test_a_tour_takes_the_embodiments_cameras_and_height(tmp_path):
    scene_file, robot_file, out = tmp_path / "scene.json", tmp_path / "robot.json", tmp_path / "tour"
    generate_scene(5, SceneConfig(min_rooms=3, max_rooms=3)).save(scene_file)
    ROBOT.save(robot_file)
    assert main(["tour", "--scene", str(scene_file), "--out", str(out), "--embodiment", str(robot_file),
                 "--step", "1.0", "--look-around", "2"]) == 0
    camera = json.loads((out / "meta.json").read_text())
    assert (camera["width"], camera["height"], camera["hfov"], camera["camera_height"]) == (32, 24, 80.0, 1.2)
    assert (camera["rgb"]["width"], camera["rgb"]["height"], camera["rgb"]["hfov"]) == (40, 30, 60.0)


def test_episodes_take_the_embodiments_goal_camera_and_body(tmp_path, capsys):
    robot_file, out = tmp_path / "robot.json", tmp_path / "episodes.json"
    ROBOT.save(robot_file)
    assert main(["episodes", "--task", "instance-imagenav", "--scene-seeds", "1000", "--episodes", "2",
                 "--out", str(out), "--embodiment", str(robot_file)]) == 0
    episodes = load_episodes(out)
    assert len(episodes) == 2
    with World(generate_scene(1000), embodiment=ROBOT) as world:
        for ep in episodes:
            assert world.is_navigable(ep.start_position)  # the wide body fits where it starts
            ig = ep.image_goal
            assert (ig.hfov, list(ig.image_dimensions)) == (60.0, [40, 30])
            assert np.isclose(ig.position[1], 1.2)  # goal camera at the robot's camera height
