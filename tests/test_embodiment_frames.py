"""Frames of any camera reach the models at their card's size and field of view: a wider camera is cropped to
its central part of the model's field of view, a narrower one only cut to the model's aspect, and the geometric parts are given the
field of view of the frames they read."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mgnav.agent import AgentConfig, LoopConfig, MGNavAgent
from mgnav.agent.frames import FramePrep, box_hfov, crop_box, model_input_hfov
from mgnav.embodiment import DEFAULT, Embodiment

WIDE = Embodiment.load(Path(__file__).resolve().parents[1] / "docs" / "wide_256_1m.json")
HM3D = Embodiment.preset("habitat-hm3d-iin")


def test_the_wide_camera_file_is_the_documented_one():
    assert (WIDE.rgb_width, WIDE.rgb_height, WIDE.rgb_hfov, WIDE.depth_hfov, WIDE.sensor_height) == (256, 256, 120.0, 120.0, 1.0)


def test_crop_box_spans_the_models_field_of_view_centred():
    top, left, h, w = crop_box((256, 256, 3), 120.0, 90.0, 1.0)
    assert (h, w) == (148, 148) and (top, left) == (54, 54)  # 256 tan 45 / tan 60 = 147.8, same parity as 256
    assert box_hfov(256, w, 120.0) == pytest.approx(90.0, abs=0.2)
    assert crop_box((128, 128), 90.0, 90.0, 1.0) == (0, 0, 128, 128)
    # narrower: never widened, but cut to the model's aspect (squashing would make the pixels non-square)
    assert crop_box((640, 360), 42.0, 90.0, 1.0) == (140, 0, 360, 360)
    top, left, h, w = crop_box((480, 640), 79.0, 90.0, 1.0)
    assert (top, left, h, w) == (0, 80, 480, 480) and box_hfov(640, w, 79.0) < 79.0
    # a landscape frame cropped to a square input keeps the model's aspect
    top, left, h, w = crop_box((480, 640), 120.0, 90.0, 1.0)
    assert h == w and top == (480 - h) // 2 and left == (640 - w) // 2


def test_a_wide_camera_is_cropped_before_resizing_and_the_view_says_so():
    prep = FramePrep(WIDE, (64, 64), 90.0)
    rgb = np.zeros((256, 256, 3), np.uint8)
    rgb[54:202, 54:202] = 200  # the central 90 degrees
    depth = np.full((256, 256, 1), 5.0, np.float32)
    depth[54:202, 54:202] = 2.0
    ids = np.zeros((256, 256), np.int32)
    ids[54:202, 54:202] = 7
    out_rgb, out_depth, out_ids = prep.observation({"rgb": rgb, "depth": depth, "instance": ids})
    assert out_rgb.shape == (64, 64, 3) and (out_rgb == 200).all()  # only the crop reaches the model
    assert out_depth.shape == (64, 64, 1) and (out_depth == 2.0).all() and (out_ids == 7).all()
    assert prep.view.rgb_hfov == pytest.approx(90.0, abs=0.2) and prep.view.depth_hfov == pytest.approx(90.0, abs=0.2)
    assert (prep.view.depth_width, prep.view.sensor_height) == (64, WIDE.sensor_height)
    # a narrower portrait camera keeps its width and field of view and loses rows: square pixels reach the models
    narrow = FramePrep(HM3D, (64, 64), 90.0)
    assert (narrow.view.rgb_hfov, narrow.view.depth_hfov) == (HM3D.rgb_hfov, HM3D.depth_hfov)
    tall = np.zeros((HM3D.depth_height, HM3D.depth_width, 1), np.float32)
    tall[140:500] = 0.5  # the central square, normalised
    _, out_depth, _ = narrow.observation({"rgb": np.zeros((640, 360, 3), np.uint8), "depth": tall})
    assert out_depth.shape == (64, 64, 1) and np.allclose(out_depth, HM3D.min_depth + 0.5 * (HM3D.max_depth - HM3D.min_depth))
    # the built-in camera at the shipped input is left exactly as it is
    assert FramePrep(DEFAULT, (DEFAULT.depth_height, DEFAULT.depth_width), DEFAULT.rgb_hfov).view == DEFAULT


class _Card:
    obs_size = (32, 32)


class _Policy:
    config = _Card()

    def __init__(self):
        self.embodiment = None

    def set_embodiment(self, e):
        self.embodiment = e

    def reset(self):
        pass


def test_the_agents_geometry_reads_the_cropped_frames_field_of_view():
    policy = _Policy()
    assert model_input_hfov(policy) == DEFAULT.rgb_hfov and model_input_hfov(object()) is None
    agent = MGNavAgent(None, None, policy, config=AgentConfig(loop=LoopConfig(variant="policy-only")), embodiment=WIDE)
    assert agent.embodiment == WIDE and agent.view.depth_hfov == pytest.approx(90.0, abs=0.2)
    assert agent.scan_config.hfov_deg == agent.view.depth_hfov and policy.embodiment == agent.view
    # a wall 2 m ahead spans 2 m either side at 90 degrees: the crop's focal length is its true one
    f = agent.view.depth_width / 2 / math.tan(math.radians(agent.view.depth_hfov) / 2)
    assert 2.0 * (agent.view.depth_width / 2) / f == pytest.approx(2.0, rel=0.01)
