"""`mgnav train geometry`: pre-train the compact geometry model on simulator view pairs.

Pairs of overlapping views from training scenes (`--scene-seeds`, within 0-999) teach the aggregator the
relative camera pose of the goal view in the observation's robot frame and coarse depth of both views. Pairs
are cached in shards under `--data`, the training state is written atomically every `--checkpoint-every` steps
into the run folder (`mgnav.lab.training`), and `--resume` continues it. The final evaluation is on pairs from
evaluation scenes (`--eval-seeds`, >= 1000) against the trivial baseline that predicts the training mean.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from mgnav.io_utils import atomic_write_text
from mgnav.lab.geometry_data import PairConfig, PairShards, swap_pose, world_source
from mgnav.lab.training import (
    CONFIG,
    WEIGHTS,
    RunFolder,
    add_train_arguments,
    check_positive,
    command_of,
    parse_held_out_seeds,
    parse_train_seeds,
    resolve_device,
    resume,
    save_checkpoint,
    warmup_cosine_lr,
)
from mgnav.policy.geometry import GeometryConfig, GeometryModel
from mgnav.policy.vggt_loading import save_geometry

HELP = "pre-train the compact VGGT-style geometry model on simulator view pairs (pose + depth)"


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 600
    batch_size: int = 32
    lr: float = 8e-4
    weight_decay: float = 0.05
    warmup: int = 100
    depth_weight: float = 0.5
    yaw_weight: float = 1.0
    seed: int = 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    s = TrainSettings()
    add_train_arguments(parser, "geometry", scene_seeds="0-299", steps=s.steps, seed=s.seed, threads=1)
    parser.add_argument("--eval-seeds", default="1000-1039", help="held-out evaluation scene seeds, >= 1000")
    parser.add_argument("--pairs-per-scene", type=int, default=24)
    parser.add_argument("--batch-size", type=int, default=s.batch_size)
    parser.add_argument("--lr", type=float, default=s.lr)
    parser.add_argument("--checkpoint-every", type=int, default=200, help="steps between training states")


# ----------------------------------------------------------------------------------------------------------
# Batches


def _images(rgb: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(rgb).permute(0, 3, 1, 2).float().div_(255.0)


def augment(
    obs: np.ndarray, goal: np.ndarray, d_obs: np.ndarray, d_goal: np.ndarray, pose: np.ndarray, swap: np.ndarray, flip: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs where `swap`: the two views exchanged, the pose inverted. Pairs where `flip`: both views mirrored
    left-right, which mirrors the scene, so the goal's left offset and heading change sign."""
    obs, goal = np.where(swap[:, None, None, None], goal, obs), np.where(swap[:, None, None, None], obs, goal)
    d_obs, d_goal = np.where(swap[:, None, None], d_goal, d_obs), np.where(swap[:, None, None], d_obs, d_goal)
    pose = pose.copy()
    pose[swap] = swap_pose(pose[swap])
    obs[flip], goal[flip] = obs[flip][:, :, ::-1], goal[flip][:, :, ::-1]
    d_obs[flip], d_goal[flip] = d_obs[flip][:, :, ::-1], d_goal[flip][:, :, ::-1]
    pose[flip, 1] *= -1.0
    pose[flip, 2] *= -1.0
    return obs, goal, d_obs, d_goal, pose


def _batch(data: dict[str, np.ndarray], index: np.ndarray, rng: np.random.Generator | None) -> dict[str, torch.Tensor]:
    """Tensors of pairs `index`; with `rng`, each pair swapped and mirrored with probability 1/2 (`augment`)."""
    obs, goal = data["obs_rgb"][index], data["goal_rgb"][index]
    d_obs, d_goal = data["obs_depth"][index].astype(np.float32), data["goal_depth"][index].astype(np.float32)
    pose = data["pose"][index]
    if rng is not None:
        swap, flip = rng.random(len(index)) < 0.5, rng.random(len(index)) < 0.5
        obs, goal, d_obs, d_goal, pose = augment(obs, goal, d_obs, d_goal, pose, swap, flip)
    depth = np.stack((d_obs, d_goal), axis=1)
    return {
        "obs": _images(np.ascontiguousarray(obs)),
        "goal": _images(np.ascontiguousarray(goal)),
        "depth": torch.from_numpy(np.ascontiguousarray(depth)),
        "pose": torch.from_numpy(np.ascontiguousarray(pose)),
    }


def _loss(model: GeometryModel, batch: dict[str, torch.Tensor], s: TrainSettings) -> tuple[torch.Tensor, dict[str, float]]:
    out = model(batch["obs"], batch["goal"])
    target = batch["pose"]
    position = F.smooth_l1_loss(out.pose[:, :2], target[:, :2], beta=0.1)
    yaw = F.mse_loss(out.pose[:, 2:], target[:, 2:])
    log_target = batch["depth"].clamp(min=model.config.min_depth, max=model.config.max_depth).log()
    if log_target.shape[-2:] != out.log_depth.shape[-2:]:
        log_target = F.interpolate(log_target, size=out.log_depth.shape[-2:], mode="area")
    depth = F.l1_loss(out.log_depth, log_target)
    total = position + s.yaw_weight * yaw + s.depth_weight * depth
    parts = {"loss": total, "position": position, "yaw": yaw, "depth": depth}
    return total, {k: float(v.detach()) for k, v in parts.items()}


# ----------------------------------------------------------------------------------------------------------
# Evaluation against the mean predictor


def _angle(sin: np.ndarray, cos: np.ndarray) -> np.ndarray:
    return np.arctan2(sin, cos)


def pose_errors(pred: np.ndarray, target: np.ndarray) -> dict[str, float]:
    """Mean / median errors of (forward, left, sin, cos) predictions: metres and degrees."""
    pos = np.hypot(pred[:, 0] - target[:, 0], pred[:, 1] - target[:, 1])
    dyaw = _angle(pred[:, 2], pred[:, 3]) - _angle(target[:, 2], target[:, 3])
    yaw = np.degrees(np.abs((dyaw + np.pi) % (2 * np.pi) - np.pi))
    return {
        "forward_mae_m": float(np.abs(pred[:, 0] - target[:, 0]).mean()),
        "left_mae_m": float(np.abs(pred[:, 1] - target[:, 1]).mean()),
        "position_mean_m": float(pos.mean()),
        "position_median_m": float(np.median(pos)),
        "yaw_mean_deg": float(yaw.mean()),
        "yaw_median_deg": float(np.median(yaw)),
    }


def depth_abs_rel(pred: np.ndarray, target: np.ndarray, min_depth: float) -> float:
    t = np.maximum(target, min_depth)
    return float((np.abs(pred - t) / t).mean())


@torch.no_grad()
def evaluate(model: GeometryModel, data: dict[str, np.ndarray], train: dict[str, np.ndarray], batch_size: int = 64) -> dict[str, dict[str, float]]:
    model.eval()
    poses, depths = [], []
    for start in range(0, len(data["pose"]), batch_size):
        b = _batch(data, np.arange(start, min(start + batch_size, len(data["pose"]))), rng=None)
        poses.append(model.predict_relative_pose(b["obs"], b["goal"]).numpy())
        depths.append(model.predict_depth(b["obs"], b["goal"]).numpy())
    pred_pose, pred_depth = np.concatenate(poses), np.concatenate(depths)
    target_pose = data["pose"].astype(np.float64)
    target_depth = np.stack((data["obs_depth"], data["goal_depth"]), axis=1).astype(np.float32)
    if target_depth.shape[-2:] != pred_depth.shape[-2:]:
        target_depth = F.interpolate(torch.from_numpy(target_depth), size=pred_depth.shape[-2:], mode="area").numpy()
    # The trivial baseline: the training mean pose (mean heading from the mean sin / cos) and the
    # training mean depth at every pixel.
    mean = train["pose"].astype(np.float64).mean(axis=0)
    norm = math.hypot(mean[2], mean[3]) or 1.0
    mean_pose = np.array([mean[0], mean[1], mean[2] / norm, mean[3] / norm])
    mean_depth = np.concatenate((train["obs_depth"], train["goal_depth"])).astype(np.float32).mean(axis=0)
    mean_depth = F.interpolate(torch.from_numpy(mean_depth)[None, None], size=pred_depth.shape[-2:], mode="area").numpy()[0, 0]
    md = model.config.min_depth
    model.train()
    return {
        "model": {**pose_errors(pred_pose, target_pose), "depth_abs_rel": depth_abs_rel(pred_depth, target_depth, md)},
        "mean_baseline": {
            **pose_errors(np.broadcast_to(mean_pose, target_pose.shape), target_pose),
            "depth_abs_rel": depth_abs_rel(np.broadcast_to(mean_depth, target_depth.shape), target_depth, md),
        },
    }


# ----------------------------------------------------------------------------------------------------------
# Checkpoints


def _trim_log(path: Path, step: int) -> None:
    """Keeps the log lines of steps up to `step` (all of them gone on a fresh start), so the log of a resumed
    or restarted run describes that run only."""
    if not path.is_file():
        return
    kept = [line for line in path.read_text().splitlines() if line.strip() and json.loads(line)["step"] <= step]
    atomic_write_text(path, "".join(line + "\n" for line in kept))


# ----------------------------------------------------------------------------------------------------------
# The command


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    torch.set_num_threads(max(1, args.threads))
    train_seeds, eval_seeds = parse_train_seeds(args.scene_seeds), parse_held_out_seeds(args.eval_seeds)
    check_positive(args, "steps", "batch_size", "pairs_per_scene", "checkpoint_every")
    device = resolve_device(args.device)
    run_dir = RunFolder.open(args, "geometry")
    settings = TrainSettings(steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed)
    config = GeometryConfig()
    pair_cfg = PairConfig(image_size=config.image_size, depth_size=config.grid * config.depth_upsample, pairs_per_scene=args.pairs_per_scene)

    shards = PairShards(run_dir.data, pair_cfg)
    make = lambda seed: world_source(seed, config.image_size)  # noqa: E731
    train = shards.ensure(train_seeds, make, desc="train pairs")
    held_out = shards.ensure(eval_seeds, make, desc="eval pairs")
    pairs_s = time.perf_counter() - started  # ~0 when every shard was already cached
    print(f"pairs: {len(train['pose'])} training ({len(train_seeds)} scenes), {len(held_out['pose'])} held-out ({len(eval_seeds)} scenes)")

    signature = {  # what must match to resume: all but the step count (a larger --steps trains on)
        "config": config.to_dict(),
        "pairs": asdict(pair_cfg),
        "settings": {k: v for k, v in asdict(settings).items() if k != "steps"},
        "train_seeds": args.scene_seeds,
    }
    torch.manual_seed(settings.seed)
    model = GeometryModel(config)
    model.source = "mgnav train geometry"
    model.to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    rng = np.random.default_rng(settings.seed)
    step, elapsed_before = resume(run_dir.state, signature, model, opt, rng, args.resume)

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - started

    n = len(train["pose"])
    log_path = run_dir.path / "log.jsonl"
    _trim_log(log_path, step)
    model.train()
    with tqdm(total=settings.steps, initial=step, desc="train geometry", unit="step") as bar:
        while step < settings.steps:
            for group in opt.param_groups:
                group["lr"] = warmup_cosine_lr(step, settings.lr, settings.warmup, settings.steps, floor=0.1)
            batch = {k: v.to(device) for k, v in _batch(train, rng.integers(0, n, settings.batch_size), rng).items()}
            loss, parts = _loss(model, batch, settings)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix({k: f"{v:.3f}" for k, v in parts.items()})
            if step % args.checkpoint_every == 0 or step == settings.steps:
                save_checkpoint(run_dir.state, model, opt, step, elapsed(), signature, rng)
                with open(log_path, "a") as fh:
                    fh.write(json.dumps({"step": step, "elapsed_s": round(elapsed(), 1), **parts}) + "\n")

    model.cpu()
    metrics = evaluate(model, held_out, train)
    train_s = elapsed()
    report = {
        "steps": settings.steps,
        "wall_s_total": round(train_s, 1),
        "wall_s_pairs_this_invocation": round(pairs_s, 1),
        "train_pairs": int(n),
        "eval_pairs": int(len(held_out["pose"])),
        "train_seeds": args.scene_seeds,
        "eval_seeds": args.eval_seeds,
        "settings": asdict(settings),
        **metrics,
    }
    save_geometry(model, run_dir.path, half=True, extra={"steps": str(settings.steps)})  # model.safetensors, config.json
    run_dir.write_results(report, _card(args, report, config, run_dir.weights))
    _print_metrics(metrics)
    print(f"run folder: {run_dir.path}")
    if args.export_to_assets:
        run_dir.export_to_assets({WEIGHTS: "model.safetensors", CONFIG: "config.json", "card.md": "CARD.md"})
    return 0


def _print_metrics(metrics: dict[str, dict[str, float]]) -> None:
    keys = list(metrics["model"])
    print(f"{'held-out pairs':<20} {'model':>10} {'mean baseline':>14}")
    for k in keys:
        print(f"{k:<20} {metrics['model'][k]:>10.3f} {metrics['mean_baseline'][k]:>14.3f}")


def _card(args: argparse.Namespace, report: dict, config: GeometryConfig, weights: Path) -> str:
    m, b = report["model"], report["mean_baseline"]
    rows = "\n".join(f"| {k} | {m[k]:.3f} | {b[k]:.3f} |" for k in m)
    size_kb = weights.stat().st_size / 1024
    command = command_of(args, "geometry")
    return f"""# Compact geometry model (VGGT-style aggregator + pose / depth heads)

Trained by this project on its own simulator; no pretrained weights were used.

- Command: `{command}`
- Seed: {args.seed}; {report['steps']} steps of batch {args.batch_size}; wall time {report['wall_s_total'] / 60:.1f} min
  over the invocations that trained it ({platform.machine()} CPU, {args.threads} threads, shared box), of which
  {report['wall_s_pairs_this_invocation'] / 60:.1f} min of pair generation in the last invocation (pairs cached
  by an earlier invocation into the same --out are not counted).
- Data: {report['train_pairs']} view pairs from training scenes {report['train_seeds']}; evaluation on
  {report['eval_pairs']} pairs from held-out evaluation scenes {report['eval_seeds']}. A pair is two
  navigable camera poses 0.2-2.5 m apart whose views overlap (>= 20 % of the first view's surface points are
  visible in the second); rendered at 128 px, area-resized to {config.image_size} px.
- Architecture: {config.depth} frame + {config.depth} global alternating-attention blocks, dim {config.embed_dim},
  {config.num_heads} heads, patch {config.patch_size} (conv), camera token + {config.num_register_tokens} register
  tokens, 2-D RoPE, QK-norm (facebookresearch/vggt aggregator layout); feature width {config.feature_dim}.
- File: `model.safetensors` (fp16, {size_kb:.0f} KB) + `config.json`; load with
  `mgnav.policy.geometry.load_geometry()`.

## Held-out pose and depth error (lower is better)

The baseline predicts the training mean pose (mean heading from the mean sin / cos) and the training mean
depth at every pixel.

| metric | model | mean baseline |
|---|---|---|
{rows}
"""


__all__ = ["HELP", "add_arguments", "run", "augment", "evaluate", "pose_errors", "TrainSettings"]
