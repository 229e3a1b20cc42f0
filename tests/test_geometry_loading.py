"""Checkpoints: the official VGGT layout, MG-Nav's own format, and the errors of both."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import save_file

from mgnav.errors import CheckpointError
from mgnav.policy.geometry import GeometryConfig, GeometryModel
from mgnav.policy.vggt_loading import load_geometry, save_geometry

# VGGT-1B's layout (DINOv2 patch embedding, camera + 4 register tokens, QK-norm, RoPE) at toy size.
TINY_OFFICIAL = GeometryConfig.vggt_1b().replace(
    image_size=28, patch_size=14, embed_dim=32, depth=2, num_heads=2, backbone_depth=2, backbone_heads=2, pose_hidden=16
)


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)
    torch.manual_seed(0)


def _official_state(model: GeometryModel) -> dict[str, torch.Tensor]:
    """What a facebookresearch/vggt checkpoint holds: aggregator.* plus heads this project does not map."""
    state = {k: v.clone() for k, v in model.state_dict().items() if k.startswith("aggregator.")}
    state["camera_head.trunk.0.norm1.weight"] = torch.ones(4)
    state["depth_head.scratch.output_conv2.2.bias"] = torch.zeros(1)
    return state


def _randomise(model: GeometryModel) -> None:
    # Layer scales start at 0.01; make every block matter so a wrongly mapped key changes the output.
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.2 * torch.randn_like(p))


@pytest.mark.parametrize("suffix", [".pt", ".safetensors"])
def test_official_layout_round_trip(tmp_path, suffix):
    source = GeometryModel(TINY_OFFICIAL).eval()
    _randomise(source)
    path = tmp_path / f"model{suffix}"
    state = _official_state(source)
    if suffix == ".pt":
        torch.save(state, path)
    else:
        save_file(state, str(path))
    loaded = load_geometry(path, config=TINY_OFFICIAL)
    assert not loaded.heads_trained
    obs, goal = torch.rand(2, 3, 28, 28), torch.rand(2, 3, 28, 28)
    with torch.no_grad():
        expected = source.pooled_tokens(obs, goal)
        got = loaded.pooled_tokens(obs, goal)
    assert torch.equal(expected, got)
    with pytest.raises(CheckpointError, match="untrained"):
        loaded.predict_relative_pose(obs, goal)


def test_official_nested_and_prefixed_state_dicts(tmp_path):
    source = GeometryModel(TINY_OFFICIAL)
    state = {f"module.{k}": v for k, v in _official_state(source).items()}
    torch.save({"model": state, "epoch": 3}, tmp_path / "ckpt.pt")
    loaded = load_geometry(tmp_path / "ckpt.pt", config=TINY_OFFICIAL)
    assert torch.equal(loaded.aggregator.camera_token, source.aggregator.camera_token)


def test_mismatched_keys_are_named(tmp_path):
    state = _official_state(GeometryModel(TINY_OFFICIAL))
    del state["aggregator.global_blocks.1.attn.q_norm.weight"]
    state["aggregator.frame_blocks.9.attn.qkv.weight"] = torch.zeros(3)
    state["aggregator.camera_token"] = torch.zeros(1, 2, 1, 48)
    torch.save(state, tmp_path / "bad.pt")
    with pytest.raises(CheckpointError) as info:
        load_geometry(tmp_path / "bad.pt", config=TINY_OFFICIAL)
    message = str(info.value)
    assert "aggregator.global_blocks.1.attn.q_norm.weight" in message and "missing" in message
    assert "aggregator.frame_blocks.9.attn.qkv.weight" in message and "unexpected" in message
    assert "aggregator.camera_token" in message and "(1, 2, 1, 48)" in message


def test_full_size_default_rejects_a_small_checkpoint_with_a_hint(tmp_path):
    torch.save(_official_state(GeometryModel(TINY_OFFICIAL)), tmp_path / "small.pt")
    with pytest.raises(CheckpointError, match="embed_dim=32") as info:
        load_geometry(tmp_path / "small.pt")  # into GeometryConfig.vggt_1b()
    assert "embed_dim=1024" in str(info.value)


def test_missing_or_foreign_checkpoints(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_geometry(tmp_path / "nowhere.pt")
    torch.save({"encoder.weight": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="aggregator"):
        load_geometry(tmp_path / "other.pt")
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="safetensors"):
        load_geometry(tmp_path / "junk.safetensors")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="model.safetensors"):
        load_geometry(tmp_path / "empty")


@pytest.mark.parametrize("half", [False, True])
def test_mgnav_checkpoint_round_trip(tmp_path, half):
    cfg = GeometryConfig(image_size=32, patch_size=8, embed_dim=32, depth=2, num_heads=2, pose_hidden=16)
    model = GeometryModel(cfg).eval()
    _randomise(model)
    folder = save_geometry(model, tmp_path / "geom", half=half)
    assert json.loads((folder / "config.json").read_text())["config"]["embed_dim"] == 32
    assert not list(folder.glob("*.tmp"))
    loaded = load_geometry(folder)
    assert loaded.config == cfg and loaded.heads_trained
    obs, goal = torch.rand(2, 3, 32, 32), torch.rand(2, 3, 32, 32)
    a, b = model.predict_relative_pose(obs, goal), loaded.predict_relative_pose(obs, goal)
    if half:
        assert torch.allclose(a, b, atol=5e-2) and not torch.equal(a, b)
    else:
        assert torch.equal(a, b)
    with pytest.raises(CheckpointError, match="requested"):
        load_geometry(folder, config=cfg.replace(depth=3))


def test_dinov2_patch_embedding_matches_timm():
    """The DINOv2 backbone inside the official layout computes what timm's DINOv2-with-registers computes.
    timm folds the class token's position into the token itself (no_embed_class)."""
    timm = pytest.importorskip("timm")
    ours = GeometryModel(TINY_OFFICIAL).aggregator.patch_embed.eval()
    with torch.no_grad():
        for p in ours.parameters():
            p.add_(0.2 * torch.randn_like(p))
    reference = timm.create_model(
        "vit_small_patch14_reg4_dinov2", pretrained=False, img_size=28, embed_dim=32, depth=2, num_heads=2
    ).eval()
    state = {k: v for k, v in ours.state_dict().items() if k.startswith(("blocks.", "norm.", "patch_embed."))}
    state["cls_token"] = ours.cls_token + ours.pos_embed[:, :1]
    state["reg_token"] = ours.register_tokens
    state["pos_embed"] = ours.pos_embed[:, 1:]
    reference.load_state_dict(state)
    images = torch.rand(2, 3, 28, 28)
    with torch.no_grad():
        expected = reference.forward_features(images)[:, reference.num_prefix_tokens :]
        got = ours(images)
    assert torch.allclose(got, expected, atol=1e-5)


def test_shipped_compact_model_loads_and_has_a_card():
    from mgnav.policy.vggt_loading import SHIPPED_DIR

    assert (SHIPPED_DIR / "model.safetensors").stat().st_size <= 10 * 1024 * 1024
    assert "mgnav train geometry" in (SHIPPED_DIR / "CARD.md").read_text()
    model = load_geometry()
    assert model.heads_trained and model.config == GeometryConfig()
    obs = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        assert model.pooled_tokens(obs, obs).shape == (1, 8, 256)
