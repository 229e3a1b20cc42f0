"""The policy's run-time decoder (`mgnav.policy.fast_decoder`) gives the reference modules' numbers: the same
samples, critic scores, choice and stop decision for both modes, and the same noise stream afterwards; its ONNX
Runtime graph (`mgnav.policy.onnx_runtime`) gives them to float rounding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mgnav.errors import InvalidInputError

from mgnav.policy import NavDPNetwork, PolicyConfig
from mgnav.policy.navpolicy import NavPolicy


def _policies():
    torch.manual_seed(0)
    net = NavDPNetwork(PolicyConfig(adapter=False)).eval()
    return NavPolicy(net, use_adapter=False, runtime="torch"), NavPolicy(net, use_adapter=False, runtime="reference")


def _frames(seed: int):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (128, 128, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 5.0, (128, 128, 1)).astype(np.float32)
    return rgb, depth


def _side_by_side(first: NavPolicy, second: NavPolicy, steps: int):
    """(mode, first's step, second's step) over the same frames, both modes a step; the memory queue and the
    generator carry over between calls."""
    goal_rgb = _frames(99)[0]
    for step in range(steps):
        rgb, depth = _frames(step)
        for name, call in (("pointgoal", lambda p: p.pointgoal(rgb, depth, np.array([2.0, -0.5], np.float32))),
                           ("imagegoal", lambda p: p.imagegoal(rgb, depth, goal_rgb))):
            yield name, call(first), call(second)


def test_fast_decoder_matches_reference_over_an_episode():
    for name, a, b in _side_by_side(*_policies(), steps=4):
        np.testing.assert_allclose(a.samples, b.samples, rtol=0, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(a.critic, b.critic, rtol=0, atol=1e-5, err_msg=name)
        np.testing.assert_array_equal(a.waypoints, b.waypoints)
        assert a.stop == b.stop and a.stop_prob == b.stop_prob


def test_fast_denoiser_serves_one_condition_only():
    fast, _ = _policies()
    with pytest.raises(InvalidInputError, match=r"\(1, C, D\)"):
        fast.fast.denoiser(torch.zeros(2, 5, fast.config.token_dim))


@pytest.mark.parametrize("denoise_steps", [None, 3])
def test_the_onnx_runtime_graph_matches_the_fast_decoder_over_an_episode(denoise_steps):
    torch.manual_seed(0)
    net = NavDPNetwork(PolicyConfig(adapter=False)).eval()
    onnx, fast = (NavPolicy(net, use_adapter=False, runtime=r, samples=(4, 6), denoise_steps=denoise_steps)
                  for r in ("onnx", "torch"))
    for name, a, b in _side_by_side(onnx, fast, steps=3):  # shapes seen again reuse their graph
        # (DDIM's first step divides by sqrt(alpha_bar) of the noisiest step: rounding grows to ~2e-5)
        np.testing.assert_allclose(a.samples, b.samples, rtol=0, atol=1e-4, err_msg=name)
        np.testing.assert_allclose(a.critic, b.critic, rtol=0, atol=1e-4, err_msg=name)
        assert a.stop == b.stop
    assert len(onnx.onnx._sessions) == 2  # one graph per (K, condition rows, threads)
    assert all(p.requires_grad for p in net.parameters())  # the export leaves the weights as it found them


def test_a_runtime_is_one_of_three():
    net = NavDPNetwork(PolicyConfig(adapter=False)).eval()
    assert NavPolicy(net, use_adapter=False).runtime == "onnx"  # the CPU's default
    with pytest.raises(InvalidInputError, match="runtime must be one of onnx, torch, reference, got 'tensorrt'"):
        NavPolicy(net, use_adapter=False, runtime="tensorrt")


def test_the_onnx_geometry_graph_gives_the_models_pooled_tokens():
    from mgnav.policy.geometry_model import GeometryConfig, GeometryModel
    from mgnav.policy.onnx_runtime import OnnxGeometry

    torch.manual_seed(0)
    model = GeometryModel(GeometryConfig(image_size=32, patch_size=8, embed_dim=32, depth=2, num_heads=2,
                                         pose_hidden=16)).eval()
    onnx = OnnxGeometry(model)
    for seed in range(2):
        obs, goal = torch.rand(2, 1, 3, 32, 32, generator=torch.Generator().manual_seed(seed))
        with torch.inference_mode():
            expected = model.pooled_tokens(obs, goal)
        np.testing.assert_allclose(onnx.pooled_tokens(obs, goal).numpy(), expected.numpy(), rtol=0, atol=1e-5)
    assert len(onnx._sessions) == 1 and onnx.config is model.config
