"""The habitat face without habitat-sim: observation mapping, depth units, actions, the Agent wrapper, tours
recorded along a navmesh path; what needs habitat-sim is skipped where it does not import."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.embodiment import PRESETS, Embodiment
from mgnav.errors import ConfigError, InvalidInputError
from mgnav.habitat import available, require
from mgnav.habitat.agent import HabitatAgent, embodiment_from_habitat_config
from mgnav.habitat.observations import (
    ActionAdapter, fit_frame, from_habitat_action, habitat_to_mgnav, to_habitat_action, tour_poses_from_path, write_tour,
)

IIN = PRESETS["habitat-hm3d-iin"]


def habitat_obs(e: Embodiment, depth_m: float = 2.75, goal: str = "instance_imagegoal") -> dict:
    rgb = np.zeros((e.rgb_height, e.rgb_width, 3), np.uint8)
    rgb[:, : e.rgb_width // 2] = 200  # left half bright: tells a flipped or shifted crop
    norm = (depth_m - e.min_depth) / (e.max_depth - e.min_depth)
    return {"rgb": rgb, "depth": np.full((e.depth_height, e.depth_width, 1), norm, np.float32),
            goal: rgb.copy(), "gps": np.array([0.5, -0.25], np.float32), "compass": np.array([0.1], np.float32)}


def test_observation_mapping_converts_depth_and_fits_frames():
    obs = habitat_to_mgnav(habitat_obs(IIN), IIN)
    assert obs["rgb"].shape == (128, 128, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (128, 128, 1) and np.allclose(obs["depth"], 2.75, atol=1e-5)
    assert obs["instance_imagegoal"].shape == (128, 128, 3)
    assert obs["rgb"][:, :60].mean() == 200 and obs["rgb"][:, 68:].mean() == 0
    assert obs["hfov"] == pytest.approx(42.0)  # a portrait frame is cropped in height: the width keeps its 42 degrees
    assert obs["gps"].tolist() == [0.5, -0.25] and obs["compass"].shape == (1,)
    with pytest.raises(InvalidInputError, match="says depth arrives normalised"):
        habitat_to_mgnav({**habitat_obs(IIN), "depth": np.full((640, 360, 1), 3.0, np.float32)}, IIN)
    metric = IIN.replace(name="metric", normalized_depth=False)
    ramp = np.linspace(0.0, 1.0, 640 * 360, dtype=np.float32).reshape(640, 360, 1)
    with pytest.raises(InvalidInputError, match="looks normalised"):
        habitat_to_mgnav({**habitat_obs(IIN), "depth": ramp}, metric)
    with pytest.raises(InvalidInputError, match="gps_sensor"):
        habitat_to_mgnav({k: v for k, v in habitat_obs(IIN).items() if k != "gps"}, IIN)


def test_fit_frame_crops_width_and_reports_hfov():
    img = np.arange(480 * 640, dtype=np.float32).reshape(480, 640)
    out, hfov = fit_frame(img, 79.0, 128, 128)
    assert out.shape == (128, 128)
    fx = 320 / math.tan(math.radians(79 / 2))
    assert hfov == pytest.approx(math.degrees(2 * math.atan(240 / fx)))


def test_actions_map_both_ways_and_turns_expand():
    assert [to_habitat_action(a)["action"] for a in range(4)] == ["stop", "move_forward", "turn_left", "turn_right"]
    assert from_habitat_action({"action": "TURN_LEFT"}) == 2 and from_habitat_action(3) == 3
    with pytest.raises(InvalidInputError, match="look_up"):
        from_habitat_action("look_up")
    with pytest.raises(InvalidInputError):
        to_habitat_action(4)
    adapter = ActionAdapter(PRESETS["mgnav"], PRESETS["habitat-imagenav"])  # 30-degree agent, 10-degree robot
    assert adapter.expand(2) == [2, 2, 2] and adapter.expand(1) == [1] and adapter.expand(0) == [0]
    with pytest.raises(ConfigError, match="whole multiple"):
        ActionAdapter(PRESETS["mgnav"], PRESETS["mgnav"].replace(turn_angle=20.0))


class _Recorder:
    def __init__(self, actions):
        self.actions, self.goals, self.seen = list(actions), [], []

    def reset(self, goal):
        self.goals.append(goal)

    def act(self, obs):
        self.seen.append(obs)
        return self.actions.pop(0)


def test_agent_wrapper_reads_the_goal_and_repeats_small_turns():
    e = PRESETS["habitat-imagenav"]
    inner = _Recorder([2, 1, 0])
    agent = HabitatAgent(inner, embodiment=e)
    agent.reset()
    got = [agent.act(habitat_obs(e, goal="imagegoal"))["action"] for _ in range(5)]
    assert got == ["turn_left", "turn_left", "turn_left", "move_forward", "stop"]
    assert len(inner.goals) == 1 and inner.goals[0].shape == (128, 128, 3) and len(inner.seen) == 3
    agent.reset()
    with pytest.raises(InvalidInputError, match="no goal image"):
        agent.act({k: v for k, v in habitat_obs(e, goal="imagegoal").items() if k != "imagegoal"})


def test_embodiment_from_habitat_config_matches_the_preset():
    cfg = {"habitat": {"environment": {"max_episode_steps": 1000}, "simulator": {
        "turn_angle": 30, "forward_step_size": 0.25, "habitat_sim_v0": {"allow_sliding": False},
        "agents": {"main_agent": {"height": 1.41, "radius": 0.17, "sim_sensors": {
            "rgb_sensor": {"width": 360, "height": 640, "hfov": 42, "position": [0, 1.31, 0]},
            "depth_sensor": {"width": 360, "height": 640, "hfov": 58, "min_depth": 0.5, "max_depth": 5.0,
                             "position": [0, 1.31, 0]}}}}}}}
    assert embodiment_from_habitat_config(cfg, name="habitat-hm3d-iin") == IIN


def test_tour_along_a_navmesh_path_loads_as_a_tour(tmp_path):
    path = [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, -1.0]]
    pos, yaw, stop = tour_poses_from_path(path, step=0.25, turn_step=30.0, look_around=4)
    assert stop[:4].all() and stop[-4:].all() and not stop[4:-4].any()
    walk = pos[4:-4]
    assert np.allclose(pos[-1], path[-1]) and np.abs(np.diff(yaw[4:-4])).max() <= math.radians(30) + 1e-9
    steps = np.linalg.norm(np.diff(walk, axis=0), axis=1)
    assert steps.max() <= 0.25 + 1e-9
    fwd = np.stack([-np.sin(yaw), np.zeros_like(yaw), -np.cos(yaw)], 1)
    moving = steps > 1e-9
    assert np.allclose(np.diff(walk, axis=0)[moving] / steps[moving, None], fwd[4:-4][1:][moving], atol=1e-9)  # walks facing ahead

    def render(p, y):
        return {"rgb": np.full((128, 128, 3), 7, np.uint8), "depth": np.full((128, 128, 1), 1.5 + p[0], np.float32)}

    tour = write_tour(tmp_path / "tour", pos, yaw, render, scene_id="habitat_test", at_stop=stop)
    assert len(tour) == len(pos) and np.allclose(tour.positions, pos) and np.allclose(tour.yaws, yaw)
    assert tour.depth(len(pos) - 1)[..., 0].mean() == pytest.approx(2.5, abs=1e-3) and tour.rgb(0).mean() == 7
    with pytest.raises(InvalidInputError, match="expected \\(128, 128\\)"):
        write_tour(tmp_path / "bad", pos[:1], yaw[:1], lambda p, y: {"rgb": np.zeros((64, 64, 3), np.uint8), "depth": np.ones((64, 64, 1), np.float32)})


def test_missing_habitat_gives_one_line():
    if available("habitat_sim"):
        pytest.skip("habitat-sim is installed here")
    with pytest.raises(ImportError) as exc:
        require("habitat_sim")
    assert "\n" not in str(exc.value) and "habitat-sim is not installed" in str(exc.value)


def test_habitat_env_on_an_exported_scene(tmp_path):
    if not available("habitat_sim"):
        pytest.skip("habitat-sim is not importable here (no wheel for this Python; docs/habitat.md)")
    from mgnav.habitat.env import HabitatEnv
    from mgnav.habitat.export import export_habitat

    export_habitat(1000, tmp_path, episodes=0)
    env = HabitatEnv("mgnav_01000", str(tmp_path / "mgnav.scene_dataset_config.json"))
    try:
        tour = env.record_tour(tmp_path / "tour", points=3)
        assert len(tour) > 12
    finally:
        env.close()


@pytest.mark.parametrize("config, preset", [
    ("benchmark/nav/instance_imagenav/instance_imagenav_hm3d_v2.yaml", "habitat-hm3d-iin"),
    ("benchmark/nav/instance_imagenav/instance_imagenav_hm3d_v1.yaml", "habitat-hm3d-iin-v1"),
    ("benchmark/nav/imagenav/imagenav_gibson.yaml", "habitat-imagenav"),
    ("benchmark/nav/imagenav/imagenav_mp3d.yaml", "habitat-imagenav"),
])
def test_presets_equal_habitat_lab_benchmark_configs(config, preset):
    """habitat-lab composes its own benchmark config (hydra, structured defaults): the preset must say the same."""
    import warnings

    import _habitat_lab

    if _habitat_lab.load() is None:
        pytest.skip("habitat-lab is not importable here (pip install --no-deps habitat-lab==0.3.320260507 ...; docs/habitat.md)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from habitat.config.default import get_config

        cfg = get_config(config)
    assert embodiment_from_habitat_config(cfg, name=preset) == PRESETS[preset]
