"""The VGGT-style aggregator: shapes, alternating attention, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mgnav.errors import ConfigError, InvalidInputError
from mgnav.policy.geometry import GeometryConfig, GeometryModel, prepare_images

TINY = GeometryConfig(image_size=32, patch_size=8, embed_dim=32, depth=2, num_heads=2, pose_hidden=16)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    torch.manual_seed(0)


def _pair(b: int = 2, size: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.rand(b, 3, size, size), torch.rand(b, 3, size, size)


def test_output_shapes():
    model = GeometryModel(TINY).eval()
    obs, goal = _pair()
    out = model(obs, goal)
    assert out.features.shape == (2, 2, 64, 4, 4)
    assert out.pose.shape == (2, 4)
    assert out.log_depth.shape == (2, 2, 8, 8)
    layers = model.aggregate(obs, goal).layers
    assert len(layers) == TINY.depth and layers[0].shape == (2, 2, TINY.patch_start + 16, 64)
    tokens = model.pooled_tokens(obs, goal, grid=(2, 2))
    assert tokens.shape == (2, model.num_pooled_tokens((2, 2)), model.feature_dim) == (2, 8, 64)
    assert model.pooled_tokens(obs, goal, grid=(1, 3)).shape == (2, 6, 64)
    pose = model.predict_relative_pose(obs, goal)
    assert pose.shape == (2, 4)
    assert torch.allclose(pose[:, 2:].norm(dim=1), torch.ones(2), atol=1e-5)
    depth = model.predict_depth(obs, goal)
    assert depth.shape == (2, 2, 8, 8) and float(depth.min()) >= TINY.min_depth


def test_pooled_tokens_are_averages_of_the_feature_maps():
    model = GeometryModel(TINY).eval()
    obs, goal = _pair(1)
    with torch.no_grad():
        maps = model.feature_maps(obs, goal)  # (1, 2, D, 4, 4)
        tokens = model.pooled_tokens(obs, goal, grid=(2, 2))
    # token 1 = observation, top-right quadrant; token 6 = goal, bottom-left quadrant
    assert torch.allclose(tokens[0, 1], maps[0, 0, :, :2, 2:].mean(dim=(1, 2)), atol=1e-5)
    assert torch.allclose(tokens[0, 6], maps[0, 1, :, 2:, :2].mean(dim=(1, 2)), atol=1e-5)


def test_global_attention_mixes_frames_and_frame_attention_does_not():
    model = GeometryModel(TINY).eval()
    obs, goal = _pair(1)
    other_goal = torch.rand_like(goal)
    with torch.no_grad():
        a = model.aggregate(obs, goal).layers[0]
        b = model.aggregate(obs, other_goal).layers[0]
    c = TINY.embed_dim
    # Layer 0's frame block has only seen the observation's own tokens ...
    assert torch.allclose(a[:, 0, :, :c], b[:, 0, :, :c], atol=1e-6)
    # ... its global block has attended to the goal's tokens.
    assert (a[:, 0, :, c:] - b[:, 0, :, c:]).abs().max() > 1e-4
    # And the goal frame's own frame-block output did change.
    assert (a[:, 1, :, :c] - b[:, 1, :, :c]).abs().max() > 1e-4


def test_first_frame_has_its_own_camera_token():
    model = GeometryModel(TINY).eval()
    img = torch.rand(1, 3, 32, 32)
    with torch.no_grad():
        model.aggregator.camera_token[0, 0].fill_(1.0)
        model.aggregator.camera_token[0, 1].fill_(-1.0)
        out = model.aggregate(img, img).layers[0]
    # Same image in both slots: only the reference-frame tokens tell them apart.
    assert (out[:, 0] - out[:, 1]).abs().max() > 1e-3


def test_dinov2_patch_embed_layout_runs():
    cfg = TINY.replace(patch_embed="dinov2", backbone_depth=1, backbone_heads=2, patch_size=4, image_size=16)
    model = GeometryModel(cfg).eval()
    keys = set(model.state_dict())
    for key in ("aggregator.patch_embed.cls_token", "aggregator.patch_embed.pos_embed",
                "aggregator.patch_embed.register_tokens", "aggregator.patch_embed.patch_embed.proj.weight",
                "aggregator.patch_embed.blocks.0.ls1.gamma", "aggregator.frame_blocks.1.attn.q_norm.weight",
                "aggregator.global_blocks.1.mlp.fc2.bias", "aggregator.camera_token", "aggregator.register_token"):
        assert key in keys, key
    assert model(*_pair(1, 16)).features.shape == (1, 2, 64, 4, 4)


def test_vggt_1b_layout_sizes():
    cfg = GeometryConfig.vggt_1b()
    assert (cfg.image_size, cfg.patch_size, cfg.embed_dim, cfg.depth, cfg.num_register_tokens) == (518, 14, 1024, 24, 4)
    assert cfg.grid == 37 and cfg.feature_dim == 2048


@pytest.mark.parametrize(
    "obs, message",
    [
        (torch.rand(2, 3, 30, 30), "shape"),
        (torch.rand(2, 32, 32, 3), "shape"),
        (torch.randint(0, 255, (2, 3, 32, 32), dtype=torch.uint8), "dtype"),
        (torch.full((2, 3, 32, 32), float("nan")), "NaN"),
        (torch.rand(2, 3, 32, 32) * 255, "[0, 1]"),
        (torch.rand(3, 3, 32, 32), "batch"),
        (np.zeros((2, 3, 32, 32), np.float32), "torch.Tensor"),
    ],
)
def test_bad_input_is_named(obs, message):
    model = GeometryModel(TINY)
    with pytest.raises(InvalidInputError, match="obs|batch") as info:
        model.pooled_tokens(obs, torch.rand(2, 3, 32, 32))
    assert message in str(info.value)


def test_bad_grid_and_config():
    model = GeometryModel(TINY)
    with pytest.raises(InvalidInputError, match="grid"):
        model.pooled_tokens(*_pair(), grid=(0, 2))
    with pytest.raises(InvalidInputError, match="grid"):
        model.pooled_tokens(*_pair(), grid=(5, 5))
    with pytest.raises(ConfigError, match="image_size"):
        GeometryConfig(image_size=30, patch_size=8)
    with pytest.raises(ConfigError, match="patch_embed"):
        GeometryConfig(patch_embed="resnet")


def test_prepare_images_resizes_uint8():
    rgb = np.random.default_rng(0).integers(0, 256, (2, 128, 128, 3), dtype=np.uint8)
    x = prepare_images(rgb, 32)
    assert x.shape == (2, 3, 32, 32) and x.dtype == torch.float32
    assert 0.0 <= float(x.min()) and float(x.max()) <= 1.0
    assert prepare_images(rgb[0], 32).shape == (1, 3, 32, 32)
    with pytest.raises(InvalidInputError, match="uint8"):
        prepare_images(rgb.astype(np.float32), 32)
    with pytest.raises(InvalidInputError, match="shape"):
        prepare_images(rgb[..., :2], 32)


def test_rotary_embedding_depends_only_on_relative_position():
    from mgnav.policy.geometry import RotaryEmbedding2D

    rope = RotaryEmbedding2D(100.0)
    q, k = torch.randn(1, 2, 1, 16), torch.randn(1, 2, 1, 16)

    def score(pq: tuple[int, int], pk: tuple[int, int]) -> torch.Tensor:
        rq = rope(q, torch.tensor([[pq]]))
        rk = rope(k, torch.tensor([[pk]]))
        return (rq * rk).sum(-1)

    assert torch.allclose(score((1, 2), (3, 5)), score((4, 6), (6, 9)), atol=1e-5)
    assert not torch.allclose(score((1, 2), (3, 5)), score((1, 2), (5, 3)), atol=1e-3)
    rotated = rope(q, torch.tensor([[[7, 3]]]))
    assert torch.allclose(rotated.norm(dim=-1), q.norm(dim=-1), atol=1e-5)


def test_the_aggregator_alone_gives_the_same_tokens():
    model = GeometryModel(TINY).eval()
    obs, goal = _pair(2)
    with torch.no_grad():
        assert torch.equal(model.aggregator.pooled_tokens(obs, goal), model.pooled_tokens(obs, goal))
    with pytest.raises(InvalidInputError, match="goal"):
        model.aggregator.pooled_tokens(obs, goal[:, :, :16])
