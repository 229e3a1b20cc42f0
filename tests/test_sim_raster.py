"""The Rust rasterizer against pybullet's TinyRenderer, the reference it reproduces, on fixed views of small
built-in scenes: metric depth within 1 cm and instance ids equal on at least 99 % of the pixels of every view,
and RGB close enough that the shipped compact encoder sees the same image (mean embedding cosine >= 0.98).
Also: culling never changes an image, a camera per call, caller-owned buffers, and clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.sim import World, generate_scene
from mgnav.sim.raster import Frame, RasterRenderer, make_renderer, reference_views
from mgnav.sim.render import CameraConfig, SceneRenderer

CAMERA = CameraConfig(width=64, height=64)


@pytest.fixture(scope="module")
def pair():
    scene = generate_scene(1000)
    ref, ours = SceneRenderer(scene, CAMERA), RasterRenderer(scene, CAMERA)
    views = reference_views(scene)
    yield [(ref.render(*v), ours.render(*v)) for v in views]
    ref.close()
    ours.close()


def test_depth_and_instances_agree_with_tinyrenderer(pair):
    for k, (a, b) in enumerate(pair):
        depth_ok = float((np.abs(a["depth"] - b["depth"]) < 0.01).mean())
        ids_ok = float((a["instance"] == b["instance"]).mean())
        assert depth_ok >= 0.99, f"view {k}: depth within 1 cm on {100 * depth_ok:.2f} % of pixels"
        assert ids_ok >= 0.99, f"view {k}: instance ids equal on {100 * ids_ok:.2f} % of pixels"
    assert any((a["instance"] >= 0).any() for a, _ in pair)  # the views do show objects


def test_rgb_embeds_like_tinyrenderer(pair):
    from mgnav.perception import load_encoder

    encoder = load_encoder("compact")
    a = encoder.encode(np.stack([p[0]["rgb"] for p in pair])).cls
    b = encoder.encode(np.stack([p[1]["rgb"] for p in pair])).cls
    cosine = (a * b).sum(1)
    assert float(cosine.mean()) >= 0.98, cosine
    assert float(np.abs(pair[0][0]["rgb"].astype(int) - pair[0][1]["rgb"].astype(int)).mean()) < 2.0


def test_culling_never_changes_an_image():
    scene = generate_scene(1)  # eight rooms: most of the scene is hidden from any one room
    with World(scene, resolution=32) as w:
        assert w.renderer_name == "rust" and isinstance(w.renderer, RasterRenderer)
        rng = np.random.default_rng(5)
        poses = [(w.sample_navigable(rng), rng.uniform(-math.pi, math.pi), rng.uniform(-0.4, 0.4)) for _ in range(25)]
        culled = [w.render(p, y, pitch) for p, y, pitch in poses]
        w.renderer.set_culling(False)
        for (p, y, pitch), a in zip(poses, culled):
            b = w.render(p, y, pitch)
            assert (a["rgb"] == b["rgb"]).all() and (a["instance"] == b["instance"]).all()
            assert (a["depth"] == b["depth"]).all()


def test_a_camera_per_call_into_caller_buffers():
    scene = generate_scene(1000)
    r = RasterRenderer(scene, CAMERA)
    eye, yaw = np.array([*scene.rooms[0].center[:1], 0.88, scene.rooms[0].center[1]]), 0.3
    wide = CameraConfig(width=48, height=32, hfov=100.0)
    frame = Frame.empty(wide)
    before = frame.rgb.__array_interface__["data"][0]
    out = r.render_into(frame, eye, yaw, 0.0, wide)
    assert out is frame and frame.rgb.__array_interface__["data"][0] == before
    assert frame.depth.shape == (32, 48, 1) and frame.instance.dtype == np.int32
    # the centre column sees the same wall at the same depth whatever the field of view
    narrow = r.render(eye, yaw, 0.0, CameraConfig(width=48, height=32, hfov=60.0))
    assert abs(float(narrow["depth"][16, 24, 0]) - float(frame.depth[16, 24, 0])) < 0.02
    # the default camera's fresh arrays, as SceneRenderer.render gives them
    a, b = r.render(eye, yaw), r.render(eye, yaw)
    assert a["rgb"] is not b["rgb"] and (a["rgb"] == b["rgb"]).all() and a["depth"].shape == (64, 64, 1)


def test_bad_input_is_a_clear_error():
    scene = generate_scene(1000)
    r = make_renderer("rust", scene, CAMERA)
    with pytest.raises(InvalidInputError, match="rgb must have shape"):
        r.render_into(Frame(np.zeros((8, 8, 3), np.uint8), np.zeros((64, 64, 1), np.float32), np.zeros((64, 64), np.int32)),
                      np.zeros(3), 0.0)
    with pytest.raises(InvalidInputError, match="renderer must be one of"):
        make_renderer("opengl", scene)
    with pytest.raises(InvalidInputError, match="renderer must be one of"):
        World(scene, resolution=16, renderer="tiny")
    with pytest.raises(InvalidInputError, match="hidden face"):
        r.raster.add_box((0, 0, 0), (1, 1, 1), 0.0, (1, 1, 1), hidden=["+w"])
    with pytest.raises(InvalidInputError, match="texture"):
        r.raster.add_box((0, 0, 0), (1, 1, 1), 0.0, (1, 1, 1), texture=999)
    r.close()
    with pytest.raises(InvalidInputError, match="closed"):
        r.render(np.zeros(3), 0.0)


def test_obstacles_appear_and_go_in_both_renderers():
    scene = generate_scene(1000)
    for renderer in ("rust", "pybullet"):
        with World(scene, resolution=32, renderer=renderer) as w:
            rng = np.random.default_rng(0)
            assert w.add_obstacles(2, rng) == 2
            w.clear_obstacles()
