"""The policy's run-time decoder (`mgnav.policy.fast_decoder`) gives the reference modules' numbers: the same
samples, critic scores, choice and stop decision for both modes, and the same noise stream afterwards."""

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
    return NavPolicy(net, use_adapter=False, fast=True), NavPolicy(net, use_adapter=False, fast=False)


def _frames(seed: int):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 255, (128, 128, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 5.0, (128, 128, 1)).astype(np.float32)
    return rgb, depth


def test_fast_decoder_matches_reference_over_an_episode():
    fast, ref = _policies()
    goal_rgb = _frames(99)[0]
    for step in range(4):  # the memory queue and the generator carry over between calls
        rgb, depth = _frames(step)
        for name, call in (("pointgoal", lambda p: p.pointgoal(rgb, depth, np.array([2.0, -0.5], np.float32))),
                           ("imagegoal", lambda p: p.imagegoal(rgb, depth, goal_rgb))):
            a, b = call(fast), call(ref)
            np.testing.assert_allclose(a.samples, b.samples, rtol=0, atol=1e-5, err_msg=name)
            np.testing.assert_allclose(a.critic, b.critic, rtol=0, atol=1e-5, err_msg=name)
            np.testing.assert_array_equal(a.waypoints, b.waypoints)
            assert a.stop == b.stop and a.stop_prob == b.stop_prob


def test_fast_denoiser_serves_one_condition_only():
    fast, _ = _policies()
    with pytest.raises(InvalidInputError, match=r"\(1, C, D\)"):
        fast.fast.denoiser(torch.zeros(2, 5, fast.config.token_dim))
