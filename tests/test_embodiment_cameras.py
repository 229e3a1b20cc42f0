"""Separate RGB and depth cameras: the world renders each sensor with its own intrinsics (one render call per
camera), the environment delivers them at their own sizes, and the agent sees depth through the RGB camera
where RGB pixel masks index it."""

from __future__ import annotations

import numpy as np
import pytest

from mgnav.agent.frames import FramePrep
from mgnav.embodiment import DEFAULT
from mgnav.sim import NavEnv, World, generate_scene

# HM3D InstanceImageNav's cameras (42-degree RGB inside 58-degree depth), small and landscape for speed
TWO = DEFAULT.replace(name="two-cameras", rgb_width=40, rgb_height=30, rgb_hfov=42.0, depth_width=48,
                      depth_height=36, depth_hfov=58.0)
RGB_ONLY = TWO.replace(name="rgb-camera", depth_width=40, depth_height=30, depth_hfov=42.0)
DEPTH_ONLY = TWO.replace(name="depth-camera", rgb_width=48, rgb_height=36, rgb_hfov=58.0)


@pytest.fixture(scope="module")
def scene():
    return generate_scene(1000)


def test_each_sensor_renders_with_its_own_camera(scene):
    with World(scene, embodiment=TWO) as two, World(scene, embodiment=RGB_ONLY) as rgb_w, \
            World(scene, embodiment=DEPTH_ONLY) as depth_w:
        assert (two.rgb_camera.hfov, two.camera.hfov) == (42.0, 58.0)
        p = two.sample_navigable(np.random.default_rng(0))
        view = two.render(p, 0.7)
        assert view["rgb"].shape == (30, 40, 3) and view["instance"].shape == (30, 40)
        assert view["depth"].shape == (36, 48, 1)
        np.testing.assert_array_equal(view["rgb"], rgb_w.render(p, 0.7)["rgb"])
        np.testing.assert_array_equal(view["instance"], rgb_w.render(p, 0.7)["instance"])
        np.testing.assert_array_equal(view["depth"], depth_w.render(p, 0.7)["depth"])
        # depth seen through the RGB camera is close to what a depth camera with the RGB's intrinsics reads
        prep = FramePrep(TWO, None)
        registered = prep.depth_on_rgb(view["depth"])
        truth = rgb_w.render(p, 0.7)["depth"]
        assert registered.shape == truth.shape
        assert np.median(np.abs(registered - truth)) < 0.05
    with World(scene) as one:  # the built-in robot: one camera, one renderer
        assert one.rgb_camera is one.camera and one._rgb_renderer is None
        assert FramePrep(DEFAULT, (128, 128), 90.0).depth_on_rgb(np.ones((128, 128, 1), np.float32)).shape == (128, 128, 1)


def test_the_env_delivers_each_sensor_at_its_size(scene):
    env = NavEnv(task="instance-imagenav", scene_seeds=(1000,), embodiment=TWO)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["rgb"].shape == (30, 40, 3) and obs["depth"].shape == (36, 48, 1)
        assert obs["instance_imagegoal"].shape == (30, 40, 3) and obs["instance"].shape == (30, 40)
        assert env.observation_space.contains({k: v for k, v in obs.items()})
        assert env.embodiment == TWO
        obs, *_ = env.step(1)
        assert obs["rgb"].shape == (30, 40, 3)
    finally:
        env.close()
