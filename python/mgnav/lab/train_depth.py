"""`mgnav train depth`: train the monocular depth network on simulator views.

Views are rendered at the agent's camera (128 px, hfov 90) from free floor positions of training scenes
(seeds 0-999) at random headings, and cached in shards of ten scenes (written atomically, so an interrupted
generation resumes). Training minimises the L1 error of log-depth with left-right mirroring; checkpoints are
written atomically and a re-run into the same `--out` resumes. The final evaluation is on views of held-out
evaluation scenes (seeds >= 1000), against the training-mean depth image.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from mgnav.errors import ConfigError
from mgnav.io_utils import atomic_write, atomic_write_json, atomic_write_npz, atomic_write_text
from mgnav.perception.depth import SHIPPED_DIR, WEIGHTS_NAME, DepthConfig, MonoDepth, save_depth, to_input
from mgnav.sim.seeds import parse_seeds
from mgnav.lab.training import add_run_arguments, check_seed_split, resume, save_checkpoint, warmup_cosine_lr

HELP = "train the monocular depth network that places goal images on the scan map"
SEEDS_PER_SHARD = 10


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 3000
    batch_size: int = 24
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup: int = 100
    views_per_scene: int = 64
    seed: int = 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_run_arguments(parser, TrainSettings(), out="runs/depth", data="view shards", train_seeds="0-149",
                      eval_seeds="1000-1019", threads=2, shipped_dir=SHIPPED_DIR)
    parser.add_argument("--views-per-scene", type=int, default=TrainSettings.views_per_scene)


# ----------------------------------------------------------------------------------------------------------
# Views


def scene_views(seed: int, count: int, config: DepthConfig) -> dict[str, np.ndarray]:
    """`count` views of scene `seed`: RGB at the model's input size, depth at its output size (area mean)."""
    from mgnav.lab.geometry_data import area_resize, world_source

    rng = np.random.default_rng([seed, 104729])  # views depend only on the scene seed
    source = world_source(seed, config.image_size)
    try:
        positions = source.sample_positions(rng, count)
        rgbs, depths = [], []
        for position in positions:
            rgb, depth = source.render(position, float(rng.uniform(-math.pi, math.pi)))
            depth = np.asarray(depth, dtype=np.float32).reshape(rgb.shape[:2])
            rgbs.append(rgb)  # rendered at the input size (128 px)
            depths.append(area_resize(depth, config.output_size).astype(np.float16))
    finally:
        source.close()
    return {"rgb": np.stack(rgbs), "depth": np.stack(depths)}


def ensure_views(folder: Path, seeds: list[int], count: int, config: DepthConfig, desc: str) -> dict[str, np.ndarray]:
    """Renders the missing shards (a progress bar per scene), then loads all of them."""
    blocks = [seeds[i : i + SEEDS_PER_SHARD] for i in range(0, len(seeds), SEEDS_PER_SHARD)]
    path = lambda b: folder / f"views_{b[0]:05d}-{b[-1]:05d}-n{count}.npz"  # noqa: E731
    todo = [b for b in blocks if not path(b).is_file()]
    with tqdm(total=sum(len(b) for b in todo), desc=desc, unit="scene", disable=not todo) as bar:
        for block in todo:
            parts = []
            for seed in block:
                parts.append(scene_views(seed, count, config))
                bar.update(1)
            data = {k: np.concatenate([p[k] for p in parts]) for k in ("rgb", "depth")}
            atomic_write_npz(path(block), data)
    loaded = []
    for b in blocks:
        with np.load(path(b)) as fh:
            loaded.append({k: fh[k] for k in ("rgb", "depth")})
    return {k: np.concatenate([p[k] for p in loaded]) for k in ("rgb", "depth")}


# ----------------------------------------------------------------------------------------------------------
# Training


def _batch(data: dict[str, np.ndarray], index: np.ndarray, config: DepthConfig, rng: np.random.Generator | None):
    rgb, depth = data["rgb"][index], data["depth"][index].astype(np.float32)
    if rng is not None:  # mirroring a view mirrors the scene: depth mirrors with it
        flip = rng.random(len(index)) < 0.5
        rgb[flip], depth[flip] = rgb[flip][:, :, ::-1], depth[flip][:, :, ::-1]
    x = to_input(rgb, config.image_size)
    if rng is not None:  # brightness and contrast jitter: textures and lights differ between scenes
        gain = torch.from_numpy(rng.uniform(0.8, 1.2, (len(index), 1, 1, 1)).astype(np.float32))
        bias = torch.from_numpy(rng.uniform(-0.08, 0.08, (len(index), 1, 1, 1)).astype(np.float32))
        x = (x * gain + bias).clamp_(0.0, 1.0)
    target = torch.from_numpy(np.ascontiguousarray(depth)).clamp(config.min_depth, config.max_depth).log()[:, None]
    return x, target


@torch.no_grad()
def evaluate(model: MonoDepth, data: dict[str, np.ndarray], mean_depth: np.ndarray, batch: int = 64) -> dict[str, dict[str, float]]:
    """abs-rel and the share of pixels within 1.25x (delta1) for the model and the mean-depth baseline."""
    model.eval()
    c = model.config
    pred = np.concatenate([model(_batch(data, np.arange(i, min(i + batch, len(data["rgb"]))), c, None)[0]).exp()
                           .clamp(c.min_depth, c.max_depth)[:, 0].numpy() for i in range(0, len(data["rgb"]), batch)])
    model.train()
    target = np.clip(data["depth"].astype(np.float32), c.min_depth, c.max_depth)

    def scores(p: np.ndarray) -> dict[str, float]:
        ratio = np.maximum(p / target, target / p)
        return {"abs_rel": float((np.abs(p - target) / target).mean()), "delta1": float((ratio < 1.25).mean())}

    return {"model": scores(pred), "mean_baseline": scores(np.broadcast_to(mean_depth, target.shape))}


def _check(args: argparse.Namespace, train: list[int], held_out: list[int]) -> None:
    check_seed_split(train, held_out)
    for name in ("steps", "batch_size", "views_per_scene"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {getattr(args, name)}")


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    torch.set_num_threads(max(1, args.threads))
    train_seeds, eval_seeds = parse_seeds(args.train_seeds), parse_seeds(args.eval_seeds)
    _check(args, train_seeds, eval_seeds)
    s = TrainSettings(steps=args.steps, batch_size=args.batch_size, lr=args.lr, views_per_scene=args.views_per_scene, seed=args.seed)
    config = DepthConfig()
    out = Path(args.out)
    train = ensure_views(out / "views", train_seeds, s.views_per_scene, config, "train views")
    held_out = ensure_views(out / "views", eval_seeds, s.views_per_scene, config, "eval views")
    views_s = time.perf_counter() - started
    print(f"views: {len(train['rgb'])} training ({len(train_seeds)} scenes), {len(held_out['rgb'])} held-out")

    signature = {"config": asdict(config), "settings": asdict(s), "train_seeds": args.train_seeds}
    torch.manual_seed(s.seed)
    model = MonoDepth(config)
    opt = torch.optim.AdamW(model.parameters(), lr=s.lr, weight_decay=s.weight_decay)
    rng = np.random.default_rng(s.seed)
    ckpt = out / "checkpoint.pt"
    step, elapsed_before = resume(ckpt, signature, model, opt, rng, restart=args.restart)

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - started

    log_path = out / "log.jsonl"
    model.train()
    with tqdm(total=s.steps, initial=step, desc="train depth", unit="step") as bar:
        while step < s.steps:
            for group in opt.param_groups:
                group["lr"] = warmup_cosine_lr(step, s.lr, s.warmup, s.steps, floor=0.05)
            x, target = _batch(train, rng.integers(0, len(train["rgb"]), s.batch_size), config, rng)
            loss = F.l1_loss(model(x), target)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{loss.item():.3f}")
            if step % args.checkpoint_every == 0 or step == s.steps:
                save_checkpoint(ckpt, model, opt, step, elapsed(), signature, rng)
                with open(log_path, "a") as fh:
                    fh.write(json.dumps({"step": step, "elapsed_s": round(elapsed(), 1), "loss": loss.item()}) + "\n")

    mean_depth = train["depth"].astype(np.float32).mean(axis=0)
    metrics = evaluate(model, held_out, mean_depth)
    report = {"steps": s.steps, "wall_s_total": round(elapsed(), 1), "wall_s_views_this_invocation": round(views_s, 1),
              "train_views": int(len(train["rgb"])), "eval_views": int(len(held_out["rgb"])),
              "train_seeds": args.train_seeds, "eval_seeds": args.eval_seeds, "settings": asdict(s), **metrics}
    atomic_write_json(out / "metrics.json", report)
    save_depth(model, out / "model", extra={"steps": str(s.steps)})
    print(f"{'held-out views':<16} {'model':>8} {'mean baseline':>14}")
    for k in metrics["model"]:
        print(f"{k:<16} {metrics['model'][k]:>8.3f} {metrics['mean_baseline'][k]:>14.3f}")
    if args.ship:
        SHIPPED_DIR.mkdir(parents=True, exist_ok=True)
        atomic_write(SHIPPED_DIR / WEIGHTS_NAME, lambda p: shutil.copyfile(out / "model" / WEIGHTS_NAME, p))
        atomic_write_text(SHIPPED_DIR / "CARD.md", _card(args, report, config))
        print(f"shipped to {SHIPPED_DIR}")
    return 0


def _card(args: argparse.Namespace, report: dict, config: DepthConfig) -> str:
    m, b = report["model"], report["mean_baseline"]
    rows = "\n".join(f"| {k} | {m[k]:.3f} | {b[k]:.3f} |" for k in m)
    size_kb = (SHIPPED_DIR / WEIGHTS_NAME).stat().st_size / 1024
    command = (f"mgnav train depth --out {args.out} --train-seeds {args.train_seeds} --eval-seeds {args.eval_seeds} "
               f"--views-per-scene {args.views_per_scene} --steps {args.steps} --batch-size {args.batch_size} "
               f"--lr {args.lr} --seed {args.seed} --threads {args.threads} --ship")
    return f"""# Monocular depth network (goal placement)

Trained by this project on its own simulator; no pretrained weights were used.

- Command: `{command}`
- Seed: {args.seed}; {report['steps']} steps of batch {args.batch_size}; wall time {report['wall_s_total'] / 60:.1f} min
  over the invocations that trained it ({platform.machine()} CPU, {args.threads} threads, shared box), of which
  {report['wall_s_views_this_invocation'] / 60:.1f} min of view rendering in the last invocation (views cached
  by an earlier invocation are not counted).
- Data: {report['train_views']} views of training scenes {report['train_seeds']} (free floor positions, random
  headings, the agent's camera: 128 px, hfov 90); evaluation on {report['eval_views']} views of held-out scenes
  {report['eval_seeds']}. Loss: L1 on log-depth; left-right mirroring, brightness / contrast jitter.
- Architecture: U-Net, strided 3x3 convolutions with batch norm to 1/32 (channels {list(config.widths)}),
  bilinear upsampling with skip connections back to 1/2; input {config.image_size} px, output
  {config.output_size} px log-depth.
- File: `{WEIGHTS_NAME}` (fp16, {size_kb:.0f} KB); load with `mgnav.perception.depth.load_depth()`.

## Held-out depth error

The baseline predicts the training-mean depth image.

| metric | model | mean baseline |
|---|---|---|
{rows}
"""


__all__ = ["HELP", "add_arguments", "run", "evaluate", "scene_views", "TrainSettings"]
