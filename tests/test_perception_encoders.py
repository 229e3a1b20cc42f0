from __future__ import annotations

import numpy as np
import pytest
import torch


from mgnav.errors import CheckpointError, ConfigError, InvalidInputError
from mgnav.perception import registry
from mgnav.perception import (
    ClassicalEncoder,
    VitEncoder,
    VitSpec,
    build_vit,
    load_encoder,
    read_vit,
    save_vit,
    timm_to_official,
)

torch.set_num_threads(1)

TINY = VitSpec(embed_dim=32, depth=2, num_heads=2, patch_size=14, image_size=42, layer_scale_init=0.1)


def _images(n: int = 3, side: int = 50, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, side, side, 3), dtype=np.uint8)


def _official_file(tmp_path, spec: VitSpec, seed: int = 0):
    torch.manual_seed(seed)
    model = build_vit(spec)
    path = tmp_path / "dinov2_tiny.pth"
    torch.save(timm_to_official(model, spec), path)
    return model, path


def _reference(model, spec: VitSpec, images: np.ndarray) -> np.ndarray:
    return VitEncoder(model, spec, name="ref", device="cpu").encode(images).cls


@pytest.mark.parametrize("registers", [0, 4])
def test_official_layout_round_trip_gives_identical_outputs(tmp_path, monkeypatch, registers):
    spec = VitSpec(**{**TINY.to_dict(), "registers": registers})
    model, path = _official_file(tmp_path, spec)
    sd = torch.load(path, weights_only=True)
    assert "blocks.1.ls1.gamma" in sd and "mask_token" in sd and ("register_tokens" in sd) == bool(registers)
    assert sd["pos_embed"].shape == (1, 1 + spec.grid**2, spec.embed_dim)  # CLS position first, as on the hub
    monkeypatch.setitem(registry.DINOV2_SPECS, "vits14", spec)
    enc = load_encoder(f"dinov2-vits14:{path}", device="cpu", image_size=spec.image_size)
    imgs = _images()
    out = enc.encode(imgs)
    np.testing.assert_allclose(out.cls, _reference(model, spec, imgs), atol=1e-5)
    assert out.patches.shape == (3, spec.grid, spec.grid, spec.embed_dim)
    assert enc.spec.registers == registers  # read from the checkpoint


def test_official_checkpoint_loads_at_another_input_size(tmp_path, monkeypatch):
    model, path = _official_file(tmp_path, TINY)
    monkeypatch.setitem(registry.DINOV2_SPECS, "vits14", TINY)
    enc = load_encoder(f"dinov2-vits14:{path}", device="cpu", image_size=70)  # 3x3 grid -> 5x5
    out = enc.encode(_images())
    assert out.patches.shape[1:3] == (5, 5)
    assert np.isfinite(out.cls).all()
    assert not np.allclose(enc.module.pos_embed[0, 1:4].numpy(), 0)


def test_checkpoint_with_wrong_depth_names_the_keys(tmp_path, monkeypatch):
    deeper = VitSpec(**{**TINY.to_dict(), "depth": 3})
    _, path = _official_file(tmp_path, deeper)
    monkeypatch.setitem(registry.DINOV2_SPECS, "vits14", TINY)
    with pytest.raises(CheckpointError, match=r"unexpected keys \[blocks\.2\."):
        load_encoder(f"dinov2-vits14:{path}", image_size=42)
    sd = torch.load(path, weights_only=True)
    del sd["norm.weight"]
    torch.save(sd, path)
    monkeypatch.setitem(registry.DINOV2_SPECS, "vits14", deeper)
    with pytest.raises(CheckpointError, match=r"missing keys \[norm\.weight\]"):
        load_encoder(f"dinov2-vits14:{path}", image_size=42)


def test_checkpoint_with_wrong_width_names_the_shapes(tmp_path, monkeypatch):
    _, path = _official_file(tmp_path, TINY)
    wider = VitSpec(**{**TINY.to_dict(), "embed_dim": 64, "num_heads": 2})
    monkeypatch.setitem(registry.DINOV2_SPECS, "vits14", wider)
    with pytest.raises(CheckpointError, match=r"patch_embed.proj.bias: checkpoint \(32,\) vs model \(64,\)"):
        load_encoder(f"dinov2-vits14:{path}", image_size=42)


def test_missing_weights_paths_are_checkpoint_errors(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_encoder(f"dinov2-vitl14:{tmp_path / 'nope.pth'}")
    with pytest.raises(CheckpointError, match="do not exist"):
        load_encoder(f"compact:{tmp_path / 'nope.safetensors'}")
    with pytest.raises(CheckpointError, match="config.json"):
        load_encoder(f"hf:{tmp_path}")
    with pytest.raises(ConfigError, match="unknown kind"):
        load_encoder("resnet")


def test_hugging_face_folder_matches_the_model_it_was_saved_from(tmp_path):
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    cfg = Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64,
                       patch_size=14, image_size=42)  # fmt: skip
    ref = Dinov2Model(cfg).eval()
    ref.save_pretrained(tmp_path)
    enc = load_encoder(f"hf:{tmp_path}", device="cpu", image_size=42)
    imgs = _images()
    out = enc.encode(imgs)
    from mgnav.perception.images import to_model_input

    with torch.no_grad():
        expect = ref(pixel_values=to_model_input(imgs, (42, 42), torch.device("cpu"))).pooler_output
    np.testing.assert_allclose(out.cls, torch.nn.functional.normalize(expect, dim=-1).numpy(), atol=1e-5)
    assert out.patches.shape == (3, 3, 3, 32) and enc.dim == 32


def test_compact_save_and_load_is_fp16_faithful(tmp_path):
    torch.manual_seed(1)
    model = build_vit(TINY)
    path = save_vit(model, TINY, tmp_path / "enc.safetensors", {"steps": 7})
    loaded, spec, meta = read_vit(path)
    assert spec == TINY and meta["steps"] == "7"
    enc = load_encoder(f"compact:{path}", device="cpu")
    assert enc.name.startswith("compact-") and enc.dim == 32
    imgs = _images()
    np.testing.assert_allclose(enc.encode(imgs).cls, _reference(model, TINY, imgs), atol=2e-2)
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write left no temp file


def test_encode_contract_batching_and_determinism():
    enc = load_encoder("random-compact:3", device="cpu", batch_size=2)
    imgs = _images(5, side=64)
    a, b = enc.encode(imgs), enc.encode(imgs)
    np.testing.assert_array_equal(a.cls, b.cls)
    assert a.cls.dtype == np.float32 and a.cls.shape == (5, enc.dim)
    np.testing.assert_allclose(np.linalg.norm(a.cls, axis=1), 1.0, atol=1e-5)
    # batch boundaries do not change results
    np.testing.assert_allclose(enc.encode(imgs[3:4]).cls[0], a.cls[3], atol=1e-5)
    # one (H, W, 3) image is a batch of one; other seeds give other weights
    assert enc.encode(imgs[0]).cls.shape == (1, enc.dim)
    assert not np.allclose(load_encoder("random-compact:4", device="cpu").encode(imgs[:1]).cls, a.cls[:1])


def test_the_onnx_runtime_gives_pytorchs_embeddings_for_any_batch():
    onnx = load_encoder("random-compact:3", device="cpu", batch_size=4)
    torch_ = load_encoder("random-compact:3", device="cpu", batch_size=4, runtime="torch")
    assert (onnx.runtime, torch_.runtime) == ("onnx", "torch")
    imgs = _images(6, side=64)
    for batch in (imgs[:1], imgs):  # one graph serves every batch size (6 = a batch of 4, then of 2)
        a, b = onnx.encode(batch), torch_.encode(batch)
        np.testing.assert_allclose(a.cls, b.cls, rtol=0, atol=1e-4)
        np.testing.assert_allclose(a.patches, b.patches, rtol=0, atol=1e-4)
    assert len(onnx._sessions) == 1
    np.testing.assert_array_equal(onnx.encode(imgs[2:3]).cls[0], onnx.encode(imgs).cls[2])  # batch-invariant
    with pytest.raises(ConfigError, match="encoder runtime must be 'onnx' or 'torch', got 'tvm'"):
        load_encoder("random-compact:3", device="cpu", runtime="tvm")


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((2, 32, 32, 3), np.float32), "uint8"),
        (np.zeros((2, 32, 32), np.uint8), "shape"),
        (np.zeros((2, 32, 32, 4), np.uint8), "shape"),
        (np.zeros((0, 32, 32, 3), np.uint8), "empty batch"),
        ([[1, 2, 3]], "numpy"),
    ],
)
def test_bad_images_are_rejected_clearly(bad, match):
    for enc in (load_encoder("random-compact", device="cpu"), ClassicalEncoder()):
        with pytest.raises(InvalidInputError, match=match):
            enc.encode(bad)


def test_classical_descriptor_is_normalised_and_discriminative():
    enc = ClassicalEncoder()
    rng = np.random.default_rng(0)
    red = np.zeros((1, 64, 64, 3), np.uint8)
    red[..., 0] = 200
    stripes = np.zeros((1, 64, 64, 3), np.uint8)
    stripes[:, :, ::8] = 255
    noisy_red = np.clip(red + rng.integers(0, 20, red.shape), 0, 255).astype(np.uint8)
    out = enc.encode(np.concatenate([red, stripes, noisy_red]))
    np.testing.assert_allclose(np.linalg.norm(out.cls, axis=1), 1.0, atol=1e-5)
    assert out.cls[0] @ out.cls[2] > out.cls[0] @ out.cls[1]
    assert out.patches.shape == (3, 4, 4, enc.dim)


def test_conv_stem_vit_keeps_the_token_grid_and_round_trips(tmp_path):
    from mgnav.perception import COMPACT_SPEC

    assert COMPACT_SPEC.stem == "conv"
    spec = VitSpec(**{**TINY.to_dict(), "stem": "conv"})
    torch.manual_seed(0)
    model = build_vit(spec)
    enc = VitEncoder(model, spec, name="conv", device="cpu")
    imgs = _images()
    out = enc.encode(imgs)
    assert out.patches.shape == (3, spec.grid, spec.grid, spec.embed_dim)
    path = save_vit(model, spec, tmp_path / "conv.safetensors")
    assert read_vit(path)[1] == spec
    np.testing.assert_allclose(load_encoder(f"compact:{path}", device="cpu").encode(imgs).cls, out.cls, atol=2e-2)
    with pytest.raises(CheckpointError, match="linear patch embedding"):
        timm_to_official(model, spec)
    with pytest.raises(ConfigError, match="stem"):
        VitSpec(embed_dim=32, depth=1, num_heads=2, stem="resnet")


def test_place_rule_and_loss():
    from mgnav.lab.place_data import PositiveRule
    from mgnav.lab.train_encoder import multi_positive_infonce

    rule = PositiveRule()
    pos = np.array([[0, 0, 0], [0.5, 0, 0], [2.0, 0, 0], [6.0, 0, 0], [0, 0, 0]], float)
    yaw = np.array([0.0, 0.3, 0.0, 0.0, 3.0])
    scene = np.array([0, 0, 0, 0, 0])
    p, grey = rule.mask(pos, yaw, scene), rule.ignore_mask(pos, yaw, scene)
    assert p[0].tolist() == [False, True, False, False, False]  # frame 4 looks the other way
    assert grey[0].tolist() == [True, False, True, False, False]  # 2 m ahead: neither positive nor negative
    torch.manual_seed(0)
    z = torch.nn.functional.normalize(torch.randn(5, 8), dim=-1)
    good = z.clone()
    good[1] = good[0]
    assert multi_positive_infonce(good, torch.from_numpy(p), 0.1, torch.from_numpy(grey)) < multi_positive_infonce(
        z, torch.from_numpy(p), 0.1, torch.from_numpy(grey)
    )


def test_shipped_compact_encoder_loads_and_is_small():
    from mgnav.perception import COMPACT_SPEC, SHIPPED_WEIGHTS

    assert SHIPPED_WEIGHTS.stat().st_size <= 20e6
    assert (SHIPPED_WEIGHTS.parent / "CARD.md").is_file()
    enc = load_encoder("compact", device="cpu")
    assert enc.spec == COMPACT_SPEC and enc.name.startswith("compact-")
    out = enc.encode(_images(2, side=128))
    assert out.cls.shape == (2, COMPACT_SPEC.embed_dim) and np.isfinite(out.cls).all()
    # trained weights differ from the untrained network of the same seed
    assert not np.allclose(out.cls, load_encoder("random-compact", device="cpu").encode(_images(2, side=128)).cls, atol=1e-2)


def test_strong_lighting_augmentation_spans_the_hard_worlds_light():
    from mgnav.lab.train_encoder import augment

    x = torch.full((256, 3, 16, 16), 0.5)
    g = torch.Generator().manual_seed(0)
    mild = augment(x, g, "mild").mean(dim=(1, 2, 3))
    strong = augment(x, torch.Generator().manual_seed(0), "strong")
    means = strong.mean(dim=(1, 2, 3))
    assert strong.min() >= 0 and strong.max() <= 1
    assert means.std() > 2 * mild.std()  # exposure 0.6-1.4 and gamma against brightness +-20 %
    channel_spread = strong.mean(dim=(2, 3)).std(dim=1)  # colour casts: channels move apart
    assert channel_spread.mean() > 0.02


def test_fine_tuning_starts_from_the_given_weights_and_checks_them(tmp_path):
    from mgnav.errors import ConfigError
    from mgnav.lab.train_encoder import TrainConfig

    with pytest.raises(ConfigError, match="--init"):
        TrainConfig(init=str(tmp_path / "missing.safetensors"))
    with pytest.raises(ConfigError, match="--lighting"):
        TrainConfig(lighting="dark")
