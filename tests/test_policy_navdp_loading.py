"""NavDP-format state dicts (InternRobotics/NavDP key layout) load into a ViT configuration of the same layout."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from mgnav.errors import CheckpointError
from mgnav.policy import NavDPNetwork, PolicyConfig
from mgnav.policy.navdp_loading import load_navdp_checkpoint, load_navdp_state_dict, navdp_key_to_ours, ours_key_to_navdp

torch.set_num_threads(1)

# NavDP's layout at toy sizes: ViT backbones (patch 14), 2-frame memory, 3-D points and waypoints.
TINY_NAVDP = PolicyConfig.navdp_full(
    image_size=28, obs_size=(28, 28), token_dim=16, heads=2, depth=2, backbone_dim=12, backbone_depth=1,
    backbone_heads=2, former_heads=2, former_layers=1, former_ff=24, memory_size=2, queries_per_frame=2,
    horizon=5,
)


def navdp_layout_state(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights under NavDP's names, with the extras a real NavDP file has: the template decoder layer,
    the pixel-goal encoder, DINOv2's mask token, and position tables stored for a 518 px (37 x 37) grid."""
    g = torch.Generator().manual_seed(seed)
    state = {}
    for key, value in NavDPNetwork(TINY_NAVDP).state_dict().items():
        if key == "nogoal_token":
            continue  # NavDP has none (it uses zeros)
        name = ours_key_to_navdp(key)
        if name.endswith("pos_embed"):
            value = torch.zeros(1, 1 + 37 * 37, value.shape[2])
        state[name] = torch.randn(value.shape, generator=g)
    for key, value in list(state.items()):
        if key.startswith("decoder.layers.0."):
            state["decoder_layer." + key[len("decoder.layers.0.") :]] = value.clone()
    state["pixel_encoder.project_layer.weight"] = torch.randn(16, 12, generator=g)
    state["rgbd_encoder.rgb_model.mask_token"] = torch.zeros(1, 12)
    return state


def test_key_mapping_is_invertible_for_our_keys():
    for key in NavDPNetwork(TINY_NAVDP).state_dict():
        assert navdp_key_to_ours(ours_key_to_navdp(key)) == key
    assert navdp_key_to_ours("decoder_layer.linear1.weight") is None
    assert navdp_key_to_ours("rgbd_encoder.rgb_model.blocks.0.attn.qkv.weight") == (
        "rgbd_encoder.rgb_model.model.blocks.0.attn.qkv.weight"
    )


def test_navdp_file_loads_and_drives_the_network(tmp_path):
    state = navdp_layout_state()
    path = tmp_path / "navdp.ckpt"
    torch.save({"module." + k: v for k, v in state.items()}, path)  # DDP-prefixed, as training scripts save
    net, report = load_navdp_checkpoint(path, TINY_NAVDP)
    assert "decoder_layer.linear1.weight" in report.ignored and "pixel_encoder.project_layer.weight" in report.ignored
    assert "rgbd_encoder.rgb_model.pos_embed" in report.resampled and report.filled == ["nogoal_token"]
    ours = net.state_dict()
    assert torch.equal(ours["decoder.layers.1.linear2.weight"], state["decoder.layers.1.linear2.weight"])
    assert torch.equal(ours["rgbd_encoder.depth_model.model.blocks.0.ls1.gamma"],
                       state["rgbd_encoder.depth_model.blocks.0.ls1.gamma"])
    assert ours["rgbd_encoder.rgb_model.model.pos_embed"].shape == (1, 1 + 4, 12)
    # The loaded network runs both goal modes (3-D points and waypoints, as NavDP).
    with torch.no_grad():
        queue = torch.randn(1, 2, 4, 12)
        memory = net.memory_tokens(queue, torch.full((1, 1, 28, 28), 2.0))
        cond = net.condition(memory, net.point_goal_token(torch.tensor([[1.0, 0.5]])))
        eps = net.predict_noise(torch.randn(1, 5, 3), torch.tensor([3]), cond)
        assert eps.shape == (1, 5, 3) and torch.isfinite(eps).all()
        assert net.image_goal_token(torch.rand(1, 3, 28, 28), torch.rand(1, 3, 28, 28)).shape == (1, 16)


def test_mismatches_are_named():
    net = NavDPNetwork(TINY_NAVDP)
    state = navdp_layout_state()
    bad = dict(state)
    bad["action_head.weight"] = torch.zeros(2, 16)
    with pytest.raises(CheckpointError, match=r"action_head.weight.*\(2, 16\).*\(3, 16\)"):
        load_navdp_state_dict(net, bad)
    missing = {k: v for k, v in state.items() if not k.startswith("critic_head")}
    with pytest.raises(CheckpointError, match="missing key 'critic_head.weight'"):
        load_navdp_state_dict(net, missing)
    with pytest.raises(CheckpointError, match="adapter=False"):
        load_navdp_state_dict(NavDPNetwork(dataclasses.replace(TINY_NAVDP, adapter=True)), state)
    with pytest.raises(CheckpointError, match="backbone='vit'"):
        load_navdp_state_dict(NavDPNetwork(PolicyConfig(adapter=False, stop_head=False)), state)
    before = net.state_dict()["critic_head.weight"].clone()
    with pytest.raises(CheckpointError):
        load_navdp_state_dict(net, bad)
    assert torch.equal(net.state_dict()["critic_head.weight"], before)  # nothing loaded on failure


def test_full_size_configuration_matches_navdp_shapes():
    cfg = PolicyConfig.navdp_full()
    assert (cfg.n_queries, cfg.n_condition, cfg.horizon, cfg.token_dim) == (128, 132, 24, 384)
    assert cfg.patches_per_image == 256  # 224 px / 14
