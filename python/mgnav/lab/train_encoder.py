"""`mgnav train encoder`: train the compact default encoder for place recognition on training-split scenes.

Frames come in pairs of nearby, overlapping views (see `place_data`); every batch holds a few places of a few
scenes, so most negatives are other places of the same scene - the ones localization must tell apart. The
loss is the multi-positive InfoNCE on the CLS token (the descriptor the SMG stores), with the positive set of
each frame given by `PositiveRule` over all pairs of the batch and its grey zone (close, not positive) left out
of the softmax. The run folder is `mgnav.lab.training`'s; `--resume` continues it.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from mgnav.errors import CheckpointError, ConfigError
from mgnav.lab.place_data import PairConfig, PlaceFrames, PositiveRule, load_place_frames
from mgnav.lab.training import (
    LIGHTING,
    WEIGHTS,
    RunFolder,
    add_train_arguments,
    command_of,
    load_train_state,
    parse_train_seeds,
    resolve_device,
    save_train_state,
)
from mgnav.perception.compact import save_vit
from mgnav.perception.images import IMAGENET_MEAN, IMAGENET_STD
from mgnav.perception.vit import COMPACT_SPEC, build_vit

HELP = "train the compact encoder (place recognition on training-split scenes)"
VAL_SEEDS = "990-999"  # held out of training, still in the training split (0-999)


@dataclass(frozen=True)
class TrainConfig:
    scene_seeds: str = "0-199"  # training scenes
    val_seeds: str = VAL_SEEDS
    places: int = 24  # places per scene (two views each)
    steps: int = 360
    batch_scenes: int = 4
    batch_places: int = 8  # places per scene in a batch: batch = batch_scenes * batch_places * 2 frames
    lr: float = 1e-3
    weight_decay: float = 0.05
    warmup: int = 20
    temperature: float = 0.07
    seed: int = 0
    val_every: int = 60
    checkpoint_every: int = 20
    stem: str = "conv"  # the compact ViT's patch embedding: "conv" (default) or "patch" (DINOv2's linear one)
    grey_zone: bool = True  # leave close-but-not-positive pairs out of the loss
    lighting: str = "mild"  # photometric augmentation: "mild" (brightness, contrast, +-5 % per channel) or
    # "strong" (the hard world's range of light: exposure 0.6-1.4, gamma 0.8-1.25, casts of 10 % per channel)
    init: str = ""  # a compact encoder's weights to start from (fine-tuning; "" trains from scratch)

    def __post_init__(self) -> None:
        train = parse_train_seeds(self.scene_seeds)
        val = parse_train_seeds(self.val_seeds, "--val-seeds")
        if set(train) & set(val):
            raise ConfigError(f"--scene-seeds {self.scene_seeds} and --val-seeds {self.val_seeds} overlap: "
                              "validation scenes are held out of training")
        if self.batch_places > self.places or self.batch_scenes > len(train):
            raise ConfigError(f"batch of {self.batch_scenes} scenes x {self.batch_places} places exceeds the data ({len(train)} x {self.places})")
        if self.lighting not in LIGHTING:
            raise ConfigError(f"--lighting {self.lighting!r}: expected one of {', '.join(LIGHTING)}")
        if self.init and not Path(self.init).is_file():
            raise ConfigError(f"--init {self.init!r}: no such weights file")
        if self.stem not in ("conv", "patch"):
            raise ConfigError(f"--stem {self.stem!r}: expected 'conv' or 'patch'")
        if self.steps <= 0 or self.lr <= 0 or self.temperature <= 0:
            raise ConfigError("steps, lr and temperature must be positive")


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    add_train_arguments(p, "encoder", scene_seeds=d.scene_seeds, steps=d.steps, seed=d.seed, threads=2)
    p.add_argument("--val-seeds", default=d.val_seeds, help="validation scenes, held out of training but in the "
                   "training split (default %(default)s)")
    for name in ("places", "batch_scenes", "batch_places", "val_every", "checkpoint_every", "warmup"):
        p.add_argument("--" + name.replace("_", "-"), type=int, default=getattr(d, name))
    for name in ("lr", "weight_decay", "temperature"):
        p.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(d, name))
    p.add_argument("--stem", choices=("conv", "patch"), default=d.stem, help="patch embedding of the compact ViT")
    p.add_argument("--no-grey-zone", dest="grey_zone", action="store_false", help="push every non-positive pair apart")
    p.add_argument("--lighting", choices=LIGHTING, default=d.lighting, help="photometric augmentation: mild "
                   "(default) or strong (the hard world's range of exposure, gamma and colour casts)")
    p.add_argument("--init", default=d.init, metavar="WEIGHTS", help="start from these compact weights (e.g. the "
                   "shipped assets/encoder/compact.safetensors) instead of from scratch")
    p.add_argument("--max-minutes", type=float, default=None, help="stop (and write the model) after this much training wall time")


# ---- data ------------------------------------------------------------------------------------------------------


def sample_batch(frames: PlaceFrames, by_scene: dict[int, np.ndarray], cfg: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """Indices of `batch_places` whole pairs from each of `batch_scenes` scenes."""
    scenes = rng.choice(list(by_scene), size=cfg.batch_scenes, replace=False)
    idx = []
    for s in scenes:
        first = by_scene[int(s)][::2]  # pairs are stored consecutively: (2k, 2k+1)
        for a in rng.choice(first, size=min(cfg.batch_places, len(first)), replace=False):
            idx += [a, a + 1]
    return np.array(idx)


def augment(x: torch.Tensor, g: torch.Generator, lighting: str = "mild") -> torch.Tensor:
    """Random crops (scale 0.8-1, small shifts) and photometric jitter on a float batch in [0, 1]."""
    b = len(x)
    scale = 0.8 + 0.2 * torch.rand(b, generator=g)
    shift = (1 - scale)[:, None] * (2 * torch.rand(b, 2, generator=g) - 1)
    theta = torch.zeros(b, 2, 3)
    theta[:, 0, 0] = theta[:, 1, 1] = scale
    theta[:, :, 2] = shift
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    bright = 0.8 + 0.4 * torch.rand(b, 1, 1, 1, generator=g)
    contrast = 0.8 + 0.4 * torch.rand(b, 1, 1, 1, generator=g)
    gain = 0.95 + 0.1 * torch.rand(b, 3, 1, 1, generator=g)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    if lighting == "mild":
        return ((x - mean) * contrast + mean).mul(bright * gain).clamp(0, 1)
    exposure = torch.exp(math.log(0.6) + math.log(1.4 / 0.6) * torch.rand(b, 1, 1, 1, generator=g))
    cast = (1.0 + 0.1 * torch.randn(b, 3, 1, 1, generator=g)).clamp(0.5, 1.5)
    gamma = 0.8 + 0.45 * torch.rand(b, 1, 1, 1, generator=g)
    return ((x - mean) * contrast + mean).mul(exposure * cast).clamp(0, 1).pow(gamma)


def prepare(rgb: np.ndarray, size: int, g: torch.Generator | None, lighting: str = "mild") -> torch.Tensor:
    x = torch.from_numpy(rgb).permute(0, 3, 1, 2).float().div(255)
    x = F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
    if g is not None:
        x = augment(x, g, lighting)
    m = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    s = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    return (x - m) / s


# ---- objective and metric -----------------------------------------------------------------------------------------


def multi_positive_infonce(z: torch.Tensor, positive: torch.Tensor, temperature: float, ignore: torch.Tensor | None = None) -> torch.Tensor:
    """Mean over anchors with a positive of -mean_p log softmax_j(z_a . z_j / t)[p], over j neither the anchor
    nor in its ignored (grey-zone) set."""
    sim = z @ z.T / temperature
    skip = torch.eye(len(z), dtype=torch.bool, device=z.device) if ignore is None else ignore
    log_prob = sim.masked_fill(skip, -1e9).log_softmax(dim=1)
    pos = positive.float()
    has = pos.sum(1) > 0
    per_anchor = -(log_prob * pos).sum(1)[has] / pos.sum(1)[has]
    return per_anchor.mean()


def place_recall_at_1(emb: np.ndarray, frames: PlaceFrames, rule: PositiveRule) -> float:
    """Share of frames whose nearest frame of the same scene, outside the frame's own pair, is a positive
    (frames with no positive outside their pair do not count). Leaving the pair partner out makes the
    metric about recognising a place from another visit, as localization on a graph must."""
    hits, total = 0, 0
    for s in np.unique(frames.scene):
        idx = np.flatnonzero(frames.scene == s)
        pos = rule.mask(frames.positions[idx], frames.yaws[idx], frames.scene[idx])
        pair = np.arange(len(idx)) ^ 1  # frames 2k and 2k+1 are one pair
        pos[np.arange(len(idx)), pair] = False
        sim = emb[idx] @ emb[idx].T
        np.fill_diagonal(sim, -np.inf)
        sim[np.arange(len(idx)), pair] = -np.inf
        nn = sim.argmax(1)
        has = pos.any(1)
        hits += int(pos[np.arange(len(idx)), nn][has].sum())
        total += int(has.sum())
    return hits / max(total, 1)


@torch.no_grad()
def embed(model: torch.nn.Module, rgb: np.ndarray, size: int, batch: int = 128, device: Any = "cpu") -> np.ndarray:
    model.eval()
    out = [F.normalize(model.forward_features(prepare(rgb[i : i + batch], size, None).to(device))[:, 0], dim=-1).cpu()
           for i in range(0, len(rgb), batch)]
    return torch.cat(out).numpy()


# ---- loop ---------------------------------------------------------------------------------------------------------


def _resume_key(config: dict) -> dict:
    """What must match to resume: everything but how often to validate and checkpoint, and how long to train."""
    return {k: v for k, v in config.items() if k not in ("val_every", "checkpoint_every", "steps")}


def lr_at(step: int, cfg: TrainConfig) -> float:
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    t = (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup)
    return cfg.lr * 0.5 * (1 + math.cos(math.pi * min(t, 1.0)))


def run(args: argparse.Namespace) -> int:
    cfg = TrainConfig(**{k: getattr(args, k) for k in TrainConfig.__dataclass_fields__})
    torch.set_num_threads(max(1, args.threads))
    device = resolve_device(args.device)
    run_dir = RunFolder.open(args, "encoder")
    pairs = PairConfig(places=cfg.places)
    rule = PositiveRule()
    train = load_place_frames(parse_train_seeds(cfg.scene_seeds), run_dir.data, pairs, desc="training scenes")
    val = load_place_frames(parse_train_seeds(cfg.val_seeds), run_dir.data, pairs, desc="validation scenes")
    by_scene = {int(s): np.flatnonzero(train.scene == s) for s in np.unique(train.scene)}
    spec = replace(COMPACT_SPEC, stem=cfg.stem)
    size = spec.image_size

    torch.manual_seed(cfg.seed)
    model = build_vit(spec).to(device)
    if cfg.init:
        from mgnav.perception.compact import load_compact

        start = load_compact(cfg.init, device="cpu")
        if start.spec != spec:
            raise ConfigError(f"--init {cfg.init}: a {start.spec.stem} encoder, this run trains {spec.stem}")
        model.load_state_dict(start.module.state_dict())
    decay = [p for n, p in model.named_parameters() if p.ndim >= 2 and "pos_embed" not in n]
    no_decay = [p for n, p in model.named_parameters() if not (p.ndim >= 2 and "pos_embed" not in n)]
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=cfg.lr)
    state = {"step": 0, "elapsed_s": 0.0, "history": []}
    if args.resume:
        saved = load_train_state(run_dir.state)
        if _resume_key(saved.get("config", {})) != _resume_key(asdict(cfg)):
            raise CheckpointError(f"{run_dir.state} belongs to another run {saved.get('config')}; use another --out")
        model.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        state = saved["state"]
        print(f"resuming from step {state['step']}")
    else:
        r0 = place_recall_at_1(embed(model, val.rgb, size, device=device), val, rule)
        state["history"].append({"step": 0, "val_recall_at_1": r0})
        print(f"{'from --init' if cfg.init else 'untrained'}: validation place recall@1 = {100 * r0:.1f}%")

    def save_checkpoint() -> None:
        save_train_state(run_dir.state, {"config": asdict(cfg), "model": model.state_dict(),
                                         "optimizer": opt.state_dict(), "state": state})

    rng = np.random.default_rng([cfg.seed, state["step"]])  # a resumed run draws fresh batches
    g = torch.Generator().manual_seed(cfg.seed * 100003 + state["step"])
    bar = tqdm(total=cfg.steps, initial=state["step"], desc="training encoder", unit="step")
    t_start, elapsed0 = time.perf_counter(), state["elapsed_s"]
    loss_ema = None
    while state["step"] < cfg.steps:
        if args.max_minutes is not None and state["elapsed_s"] >= 60 * args.max_minutes:
            print(f"time budget of {args.max_minutes} min reached at step {state['step']}")
            break
        model.train()
        idx = sample_batch(train, by_scene, cfg, rng)
        pose = (train.positions[idx], train.yaws[idx], train.scene[idx])
        positive = torch.from_numpy(rule.mask(*pose)).to(device)
        ignore = torch.from_numpy(rule.ignore_mask(*pose)).to(device) if cfg.grey_zone else None
        z = F.normalize(model.forward_features(prepare(train.rgb[idx], size, g, cfg.lighting).to(device))[:, 0], dim=-1)
        loss = multi_positive_infonce(z, positive, cfg.temperature, ignore)
        for group in opt.param_groups:
            group["lr"] = lr_at(state["step"], cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        state["step"] += 1
        state["elapsed_s"] = elapsed0 + time.perf_counter() - t_start
        loss_ema = loss.item() if loss_ema is None else 0.95 * loss_ema + 0.05 * loss.item()
        bar.update(1)
        bar.set_postfix(loss=f"{loss_ema:.3f}")
        if state["step"] % cfg.val_every == 0 or state["step"] == cfg.steps:
            r = place_recall_at_1(embed(model, val.rgb, size, device=device), val, rule)
            state["history"].append({"step": state["step"], "loss_ema": loss_ema, "val_recall_at_1": r})
            tqdm.write(f"step {state['step']}: loss {loss_ema:.3f}, validation place recall@1 {100 * r:.1f}%")
        if state["step"] % cfg.checkpoint_every == 0:
            save_checkpoint()
    bar.close()
    save_checkpoint()
    final = place_recall_at_1(embed(model, val.rgb, size, device=device), val, rule)
    metrics = {
        "config": asdict(cfg),
        "steps_done": state["step"],
        "train_wall_s": round(state["elapsed_s"], 1),
        "train_frames": len(train),
        "val_seeds": cfg.val_seeds,
        "val_frames": len(val),
        "val_place_recall_at_1": final,
        "val_place_recall_at_1_untrained": state["history"][0]["val_recall_at_1"],
        "history": state["history"],
        "positive_rule": asdict(rule),
    }
    meta = {"steps": state["step"], "seed": cfg.seed, "val_place_recall_at_1": f"{final:.4f}", "train_scenes": cfg.scene_seeds}
    path = save_vit(model, spec, run_dir.weights, meta)
    run_dir.write_results(metrics, _card(args, metrics), {"format": "mgnav-vit", "spec": spec.to_dict()})
    print(f"validation place recall@1 {100 * final:.1f}% (untrained {100 * metrics['val_place_recall_at_1_untrained']:.1f}%)")
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) and {run_dir.path / 'metrics.json'}")
    if args.export_to_assets:
        run_dir.export_to_assets({WEIGHTS: "compact.safetensors", "card.md": "CARD.md"})
    return 0


def _card(args: argparse.Namespace, m: dict) -> str:
    return f"""# Compact encoder (`load_encoder("compact")`)

A DINOv2-style ViT {f"fine-tuned from `{args.init}`" if args.init else "trained by this project from scratch"} on the project's simulator for place
recognition ({args.lighting} lighting augmentation); its CLS token is the keyframe descriptor of the SMG.
Written by `mgnav train encoder`.

- Command: `{command_of(args, "encoder")}`
- Seed: {args.seed}; {m['steps_done']} steps; {m['train_wall_s'] / 60:.1f} min of training wall time.
- Data: {m['train_frames']} frames of training scenes {args.scene_seeds} ({args.places} places per scene, two views
  each); validation on {m['val_frames']} frames of scenes {m['val_seeds']} (held out of training, in the training
  split). No evaluation scene (>= 1000) was seen.
- Metrics: validation place recall@1 {100 * m['val_place_recall_at_1']:.1f} % (untrained
  {100 * m['val_place_recall_at_1_untrained']:.1f} %); localization recall on evaluation scenes comes from
  `mgnav recall`.
"""
