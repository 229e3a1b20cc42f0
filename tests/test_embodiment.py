from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.embodiment import PRESETS, Embodiment
from mgnav.errors import ConfigError, InvalidInputError


def test_builtin_preset_matches_the_simulator():
    from mgnav.sim.metrics import MAX_STEPS
    from mgnav.sim.render import CameraConfig
    from mgnav.sim.world import AgentConfig

    e, agent, cam = Embodiment.preset("mgnav"), AgentConfig(), CameraConfig()
    assert (e.rgb_width, e.rgb_height, e.rgb_hfov) == (cam.width, cam.height, cam.hfov)
    assert (e.depth_width, e.depth_height, e.depth_hfov, e.max_depth) == (cam.width, cam.height, cam.hfov, cam.max_depth)
    assert (e.radius, e.height, e.sensor_height, e.forward_step) == (agent.radius, agent.height, agent.camera_height, agent.forward_step)
    assert math.isclose(e.turn_radians, agent.turn_angle)
    assert e.max_steps == MAX_STEPS and not e.normalized_depth
    assert np.allclose(e.intrinsics("rgb").matrix(), cam.intrinsics())


def test_habitat_presets_carry_the_benchmark_numbers():
    iin = PRESETS["habitat-hm3d-iin"]
    assert (iin.rgb_width, iin.rgb_height, iin.rgb_hfov, iin.depth_hfov) == (360, 640, 42.0, 58.0)
    assert (iin.sensor_height, iin.min_depth, iin.max_depth, iin.radius, iin.height) == (1.31, 0.5, 5.0, 0.17, 1.41)
    assert iin.normalized_depth and not iin.sliding and iin.turn_angle == 30.0
    img = PRESETS["habitat-imagenav"]
    assert (img.rgb_width, img.sensor_height, img.turn_angle, img.radius, img.max_steps) == (256, 1.25, 10.0, 0.1, 1000)


def test_intrinsics_square_pixels_centred():
    k = PRESETS["habitat-hm3d-iin"].intrinsics("depth")
    assert k.fx == k.fy and (k.cx, k.cy) == (180.0, 320.0)
    assert math.isclose(2 * math.degrees(math.atan(180 / k.fx)), 58.0)
    with pytest.raises(InvalidInputError, match="'rgb' or 'depth'"):
        PRESETS["mgnav"].intrinsics("thermal")


def test_json_round_trip_and_resolve(tmp_path):
    robot = Embodiment(name="mine", rgb_width=256, rgb_height=256, depth_width=256, depth_height=256, rgb_hfov=120.0,
                       depth_hfov=120.0, sensor_height=1.0)
    assert Embodiment.from_json(robot.to_json()) == robot
    path = tmp_path / "mine.json"
    path.write_text('{"name": "mine", "rgb_hfov": 120, "sensor_height": 1}')  # JSON integers for float fields
    loaded = Embodiment.resolve(path)
    assert loaded.rgb_hfov == 120.0 and loaded.sensor_height == 1.0 and loaded.radius == 0.18
    assert Embodiment.resolve("habitat-imagenav") is PRESETS["habitat-imagenav"]
    with pytest.raises(ConfigError, match="neither a preset"):
        Embodiment.resolve("no-such-robot")
    with pytest.raises(ConfigError, match="unknown embodiment field.*fov"):
        Embodiment.from_dict({"fov": 90})
    with pytest.raises(ConfigError, match="rgb_width"):
        Embodiment.from_dict({"rgb_width": 12.5})
    with pytest.raises(ConfigError, match="max_depth"):
        Embodiment(min_depth=2.0, max_depth=1.0)


def test_depth_conversion_and_unit_checks():
    iin = PRESETS["habitat-hm3d-iin"]
    norm = np.array([[0.0, 0.5, 1.0]], dtype=np.float32)[..., None]
    assert np.allclose(iin.depth_to_metres(norm)[..., 0], [[0.5, 2.75, 5.0]])
    iin.check_depth(norm)
    with pytest.raises(InvalidInputError, match="says depth arrives normalised"):
        iin.check_depth(norm * 5)
    metric = PRESETS["mgnav"]
    metric.check_depth(norm * 4)
    with pytest.raises(InvalidInputError, match="looks normalised.*depth_to_metres"):
        metric.check_depth(norm)


def test_check_observation_shapes():
    e = PRESETS["mgnav"]
    obs = {"rgb": np.zeros((128, 128, 3), np.uint8), "depth": np.full((128, 128, 1), 3.0, np.float32),
           "imagegoal": np.zeros((64, 64, 3), np.uint8)}
    e.check_observation(obs)
    with pytest.raises(InvalidInputError, match=r"expects uint8 \(128, 128, 3\)"):
        e.check_observation({**obs, "rgb": np.zeros((480, 640, 3), np.uint8)})
    with pytest.raises(InvalidInputError, match="depth'\\] has shape"):
        e.check_observation({**obs, "depth": np.ones((64, 64, 1), np.float32)})
    with pytest.raises(InvalidInputError, match="looks normalised"):
        e.check_observation({**obs, "depth": np.linspace(0, 1, 128 * 128, dtype=np.float32).reshape(128, 128, 1)})
