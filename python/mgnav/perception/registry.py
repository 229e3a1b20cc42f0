"""`load_encoder(spec)`: one string names every encoder MG-Nav can run.

    compact[:PATH]            the trained compact default (shipped file unless PATH is given)
    random-compact[:SEED]     the same network, untrained (baseline)
    dinov2-vits14:PATH        official DINOv2 checkpoint (torch-hub .pth layout, or .safetensors of it);
    dinov2-vitb14:PATH        also vitl14 - the paper's configuration
    random-dinov2-vitl14      ViT-L/14 with random weights (for cost measurements)
    hf:FOLDER                 a Hugging Face DINOv2 folder (save_pretrained / hub snapshot)
    classical                 HSV histogram + HOG (OpenCV), learning-free baseline
"""

from __future__ import annotations

from pathlib import Path

import torch

from mgnav.errors import ConfigError
from mgnav.perception.classical import ClassicalEncoder
from mgnav.perception.compact import load_compact, random_compact
from mgnav.perception.dinov2_checkpoint import load_official
from mgnav.perception.encoder import Encoder
from mgnav.perception.hf_dinov2 import HfDinov2Encoder
from mgnav.perception.vit import DINOV2_SPECS, VitEncoder, build_vit

ENCODER_SPECS = ("compact", "random-compact", "dinov2-vits14:", "dinov2-vitb14:", "dinov2-vitl14:", "hf:", "classical")
DINOV2_DEFAULT_SIZE = 224  # 16 x 16 patches; the released models were trained at 224 then 518


def load_encoder(
    spec: str = "compact",
    *,
    device: str | torch.device | None = None,
    image_size: int | None = None,
    batch_size: int = 64,
    runtime: str | None = None,
) -> Encoder:
    """Build the encoder named by `spec` (see the module docstring). `image_size` overrides the input side of
    ViT backends (a multiple of the patch size); `device` None picks CUDA when present; `runtime` is the neural
    backends' ("onnx", the CPU's default, or "torch": `TorchEncoder`)."""
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"encoder spec {spec!r}: expected one of {', '.join(ENCODER_SPECS)}")
    kind, _, arg = spec.partition(":")
    kw = {"device": device, "batch_size": batch_size, "runtime": runtime}
    if kind == "classical":
        return ClassicalEncoder()
    if kind == "compact":
        enc = load_compact(arg or None, **kw)
        return enc if image_size is None else _resized(enc, image_size, kw)
    if kind == "random-compact":
        return random_compact(_int(arg or "0", spec), **kw)
    if kind.startswith("dinov2-") or kind.startswith("random-dinov2-"):
        size_name = kind.split("dinov2-", 1)[1]
        if size_name not in DINOV2_SPECS:
            raise ConfigError(f"encoder spec {spec!r}: unknown DINOv2 size {size_name!r}, expected {sorted(DINOV2_SPECS)}")
        vit = DINOV2_SPECS[size_name].at_size(image_size or DINOV2_DEFAULT_SIZE)
        if kind.startswith("random-"):
            return VitEncoder(build_vit(vit), vit, name=f"random-dinov2-{size_name}@{vit.image_size}", **kw)
        if not arg:
            raise ConfigError(f"encoder spec {spec!r}: expected dinov2-{size_name}:PATH to a checkpoint")
        model, vit = load_official(arg, vit)
        return VitEncoder(model, vit, name=f"dinov2-{size_name}:{Path(arg).name}@{vit.image_size}", **kw)
    if kind == "hf":
        if not arg:
            raise ConfigError(f"encoder spec {spec!r}: expected hf:FOLDER")
        return HfDinov2Encoder(arg, image_size=image_size or DINOV2_DEFAULT_SIZE, **kw)
    raise ConfigError(f"encoder spec {spec!r}: unknown kind {kind!r}, expected one of {', '.join(ENCODER_SPECS)}")


def _int(text: str, spec: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ConfigError(f"encoder spec {spec!r}: {text!r} is not an integer seed") from None


def _resized(enc: VitEncoder, image_size: int, kw: dict) -> VitEncoder:
    """The same weights at another input size (positions resampled by timm)."""
    from timm.layers import resample_abs_pos_embed

    spec = enc.spec.at_size(image_size)
    model = build_vit(spec)
    sd = enc.module.state_dict()
    prefix = 0 if spec.registers else 1
    sd["pos_embed"] = resample_abs_pos_embed(
        sd["pos_embed"], new_size=(spec.grid, spec.grid), num_prefix_tokens=prefix, verbose=False
    )
    model.load_state_dict(sd)
    return VitEncoder(model, spec, name=f"{enc.name}@{image_size}", **kw)


SEGMENTER_SPECS = ("none", "gt", "gt-hard", "gt-perfect", "owlv2:FOLDER,sam:FOLDER")


def make_segmenter(spec: str, categories=None, *, seed: int = 0, device: str | torch.device | None = None):
    """The segmenter named by `spec`:

        none                       no segmenter (keyframe-only graphs)
        gt                         the world's instance buffer, degraded by the default RealismProfile
        gt-hard                    the same with the hard world's errors (RealismProfile.hard())
        gt-perfect                 the instance buffer as is (an oracle, for ablations)
        owlv2:FOLDER,sam:FOLDER    OWLv2 boxes + SAM masks from local Hugging Face folders

    `categories` (instance id -> category id) is needed by the ground-truth kinds."""
    import numpy as np

    from mgnav.perception.segment import GroundTruthSegmenter, RealismProfile

    if spec == "none":
        return None
    if spec in ("gt", "gt-hard", "gt-perfect"):
        if categories is None:
            raise ConfigError(f"segmenter {spec!r} needs the instance -> category table of the world")
        from mgnav.sim.categories import CATEGORIES

        profile = {"gt": RealismProfile, "gt-hard": RealismProfile.hard, "gt-perfect": RealismProfile.perfect}[spec]()
        return GroundTruthSegmenter(np.asarray(categories, np.int64), profile, seed=seed, num_categories=len(CATEGORIES))
    if spec.startswith("owlv2:"):
        parts = dict(p.split(":", 1) for p in spec.split(",") if ":" in p)
        if "owlv2" not in parts or "sam" not in parts:
            raise ConfigError(f"segmenter {spec!r}: expected owlv2:FOLDER,sam:FOLDER")
        from mgnav.perception.open_vocab import OpenVocabSegmenter

        return OpenVocabSegmenter(parts["owlv2"], parts["sam"], device=device)
    raise ConfigError(f"segmenter {spec!r}: expected one of {', '.join(SEGMENTER_SPECS)}")
