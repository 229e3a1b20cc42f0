"""`mgnav train depth`: train the monocular depth network on simulator views.

Views are rendered at the agent's camera (128 px, hfov 90) from free floor positions of training scenes
(`--scene-seeds`, within 0-999) at random headings, from the built-in robot's camera height or, with
`--camera-heights LO-HI`, from a height drawn per view, which the network then takes as an input
(`DepthConfig.height_input`: one that saw one height reads the floor's place in the image as distance, and
misjudges every other robot's goal images). They are cached in shards of ten scenes under `--data` (written
atomically, so an interrupted generation resumes). Training minimises the L1 error of log-depth with left-right
mirroring; the run folder is `mgnav.lab.training`'s and `--resume` continues it. The final evaluation is on
views of held-out evaluation scenes (`--eval-seeds`, >= 1000), against the training-mean depth image.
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

from mgnav.embodiment import DEFAULT, PRESETS
from mgnav.errors import ConfigError
from mgnav.lab.training import (
    WEIGHTS,
    RunFolder,
    add_fine_tune_arguments,
    add_train_arguments,
    check_positive,
    command_of,
    fine_tune_signature,
    hard_light_draws,
    init_text,
    parse_held_out_seeds,
    parse_train_seeds,
    relight,
    render_missing_shards,
    resolve_device,
    resume,
    save_checkpoint,
    warmup_cosine_lr,
)
from mgnav.perception.depth import DepthConfig, MonoDepth, save_depth, shipped_name, to_input

HELP = "train the monocular depth network that places goal images on the scan map"
SEEDS_PER_SHARD = 10
BUILT_IN_HEIGHTS = (DEFAULT.sensor_height,) * 2  # the recipe the first shipped network was trained with
# the camera heights of the robot presets: the card gives the held-out error at each
PRESET_HEIGHTS = tuple(sorted({e.sensor_height for e in PRESETS.values()}))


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
    s = TrainSettings()
    add_train_arguments(parser, "depth", scene_seeds="0-149", steps=s.steps, seed=s.seed, threads=2)
    parser.add_argument("--eval-seeds", default="1000-1019", help="held-out evaluation scene seeds, >= 1000")
    parser.add_argument("--views-per-scene", type=int, default=s.views_per_scene)
    parser.add_argument("--batch-size", type=int, default=s.batch_size)
    parser.add_argument("--lr", type=float, default=s.lr)
    parser.add_argument("--checkpoint-every", type=int, default=200, help="steps between training states")
    add_fine_tune_arguments(parser, "depth", "python/mgnav/assets/depth/depth.safetensors",
                            "brightness and contrast, the first shipped network's",
                            "also the hard world's light on three views in four")
    parser.add_argument("--camera-heights", default=f"{DEFAULT.sensor_height:g}", metavar="H|LO-HI",
                        help="camera height of the views (m): one height, or a range each view draws from uniformly "
                             "(default: the built-in robot's, %(default)s)")


def parse_heights(text: str) -> tuple[float, float]:
    """`0.88` or `0.5-1.5` -> (lo, hi) metres, within (0, 3]."""
    try:
        lo, _, hi = str(text).partition("-")
        heights = (float(lo), float(hi or lo))
    except ValueError:
        raise ConfigError(f"--camera-heights {text!r} is not a height or a range LO-HI in metres (e.g. 0.5-1.5)") from None
    if not 0.0 < heights[0] <= heights[1] <= 3.0:
        raise ConfigError(f"--camera-heights {text!r}: expected 0 < LO <= HI <= 3 m")
    return heights


# ----------------------------------------------------------------------------------------------------------
# Views


def scene_views(seed: int, count: int, config: DepthConfig, heights: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """`count` views of scene `seed`: RGB at the model's input size, depth at its output size (area mean);
    cameras at the built-in robot's height, or at heights drawn from `heights` (lo, hi)."""
    from mgnav.lab.geometry_data import area_resize, world_source

    rng = np.random.default_rng([seed, 104729])  # views depend only on the scene seed
    source = world_source(seed, config.image_size)
    try:
        positions = source.sample_positions(rng, count)
        rgbs, depths, cameras = [], [], []
        for position in positions:
            yaw = float(rng.uniform(-math.pi, math.pi))
            if heights not in (None, BUILT_IN_HEIGHTS):  # the built-in height draws nothing more
                position = np.array([position[0], rng.uniform(*heights), position[2]])
            rgb, depth = source.render(position, yaw)
            depth = np.asarray(depth, dtype=np.float32).reshape(rgb.shape[:2])
            rgbs.append(rgb)  # rendered at the input size (128 px)
            depths.append(area_resize(depth, config.output_size).astype(np.float16))
            cameras.append(position[1])
    finally:
        source.close()
    return {"rgb": np.stack(rgbs), "depth": np.stack(depths), "height": np.asarray(cameras, np.float32)}


def ensure_views(folder: Path, seeds: list[int], count: int, config: DepthConfig, desc: str,
                 heights: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """Renders the missing shards (a progress bar per scene), then loads all of them."""
    tag = "" if heights in (None, BUILT_IN_HEIGHTS) else f"-h{heights[0]:g}-{heights[1]:g}-v2"
    path = lambda b: folder / f"views_{b[0]:05d}-{b[-1]:05d}-n{count}{tag}.npz"  # noqa: E731
    blocks = render_missing_shards(
        seeds, SEEDS_PER_SHARD, path, lambda seed: scene_views(seed, count, config, heights),
        lambda parts: {k: np.concatenate([p[k] for p in parts]) for k in ("rgb", "depth", "height")}, desc)
    loaded = []
    for b in blocks:
        with np.load(path(b)) as fh:
            part = {k: fh[k] for k in ("rgb", "depth")}
            # shards written before heights were stored hold the built-in robot's
            part["height"] = fh["height"] if "height" in fh else np.full(len(part["rgb"]), DEFAULT.sensor_height, np.float32)
            loaded.append(part)
    return {k: np.concatenate([p[k] for p in loaded]) for k in ("rgb", "depth", "height")}


# ----------------------------------------------------------------------------------------------------------
# Training


def _batch(data: dict[str, np.ndarray], index: np.ndarray, config: DepthConfig, rng: np.random.Generator | None,
           lighting: str = "mild"):
    rgb, depth = data["rgb"][index], data["depth"][index].astype(np.float32)
    if rng is not None:  # mirroring a view mirrors the scene: depth mirrors with it
        flip = rng.random(len(index)) < 0.5
        rgb[flip], depth[flip] = rgb[flip][:, :, ::-1], depth[flip][:, :, ::-1]
    x = to_input(rgb, config.image_size)
    if rng is not None:  # brightness and contrast jitter: textures and lights differ between scenes
        gain = torch.from_numpy(rng.uniform(0.8, 1.2, (len(index), 1, 1, 1)).astype(np.float32))
        bias = torch.from_numpy(rng.uniform(-0.08, 0.08, (len(index), 1, 1, 1)).astype(np.float32))
        x = (x * gain + bias).clamp_(0.0, 1.0)
        if lighting == "strong":
            (x,) = relight(rng, x)
    target = torch.from_numpy(np.ascontiguousarray(depth)).clamp(config.min_depth, config.max_depth).log()[:, None]
    return x, torch.from_numpy(data["height"][index].astype(np.float32)), target


def initial_model(path: Path, config: DepthConfig) -> MonoDepth:
    """The network `--init` names, refused when its configuration is not the one this run trains."""
    from mgnav.perception.depth import load_depth

    model = load_depth(path)  # (a missing or unreadable file is its clear error)
    if model.config != config:
        raise ConfigError(f"--init {path}: a depth network of configuration {asdict(model.config)}, this run trains "
                          f"{asdict(config)} (--camera-heights decides whether the height is an input)")
    return model


def under_hard_light(data: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    """The same views, each under its own draw of the hard world's episode light (`--world hard`; the views
    carry no instance buffer, so no object is repainted)."""
    draws = hard_light_draws(len(data["rgb"]), seed)
    return {**data, "rgb": np.stack([d.apply(im, None) for d, im in zip(draws, data["rgb"])])}


@torch.no_grad()
def evaluate(model: MonoDepth, data: dict[str, np.ndarray], mean_depth: np.ndarray, batch: int = 64) -> dict[str, dict[str, float]]:
    """abs-rel and the share of pixels within 1.25x (delta1) for the model and the mean-depth baseline."""
    model.eval()
    c = model.config
    pred = np.concatenate([model(*_batch(data, np.arange(i, min(i + batch, len(data["rgb"]))), c, None)[:2]).exp()
                           .clamp(c.min_depth, c.max_depth)[:, 0].numpy() for i in range(0, len(data["rgb"]), batch)])
    model.train()
    target = np.clip(data["depth"].astype(np.float32), c.min_depth, c.max_depth)

    def scores(p: np.ndarray) -> dict[str, float]:
        ratio = np.maximum(p / target, target / p)
        return {"abs_rel": float((np.abs(p - target) / target).mean()), "delta1": float((ratio < 1.25).mean())}

    return {"model": scores(pred), "mean_baseline": scores(np.broadcast_to(mean_depth, target.shape))}


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    torch.set_num_threads(max(1, args.threads))
    train_seeds, eval_seeds = parse_train_seeds(args.scene_seeds), parse_held_out_seeds(args.eval_seeds)
    check_positive(args, "steps", "batch_size", "views_per_scene", "checkpoint_every")
    device = resolve_device(args.device)
    run_dir = RunFolder.open(args, "depth")
    s = TrainSettings(steps=args.steps, batch_size=args.batch_size, lr=args.lr, views_per_scene=args.views_per_scene, seed=args.seed)
    heights = parse_heights(args.camera_heights)
    config = DepthConfig(height_input=heights[0] != heights[1])  # views of many heights: the height is an input
    init = None if args.init is None else initial_model(args.init, config)  # a bad --init fails before the views
    train = ensure_views(run_dir.data, train_seeds, s.views_per_scene, config, "train views", heights)
    held_out = ensure_views(run_dir.data, eval_seeds, s.views_per_scene, config, "eval views", heights)
    views_s = time.perf_counter() - started
    print(f"views: {len(train['rgb'])} training ({len(train_seeds)} scenes), {len(held_out['rgb'])} held-out")

    # What must match to resume: all but the step count (a larger --steps trains on).
    settings = {k: v for k, v in asdict(s).items() if k != "steps"}
    signature = {"config": asdict(config), "settings": settings, "train_seeds": args.scene_seeds}
    if heights != BUILT_IN_HEIGHTS:
        signature["camera_heights"] = list(heights)
    signature.update(fine_tune_signature(args))
    torch.manual_seed(s.seed)
    model = MonoDepth(config)
    if init is not None:
        model.load_state_dict(init.state_dict())
    model = model.to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=s.lr, weight_decay=s.weight_decay)
    rng = np.random.default_rng(s.seed)
    step, elapsed_before = resume(run_dir.state, signature, model, opt, rng, args.resume)

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - started

    log_path = run_dir.path / "log.jsonl"
    model.train()
    with tqdm(total=s.steps, initial=step, desc="train depth", unit="step") as bar:
        while step < s.steps:
            for group in opt.param_groups:
                group["lr"] = warmup_cosine_lr(step, s.lr, s.warmup, s.steps, floor=0.05)
            x, height, target = _batch(train, rng.integers(0, len(train["rgb"]), s.batch_size), config, rng,
                                       args.lighting)
            loss = F.l1_loss(model(x.to(device), height.to(device)), target.to(device))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix(loss=f"{loss.item():.3f}")
            if step % args.checkpoint_every == 0 or step == s.steps:
                save_checkpoint(run_dir.state, model, opt, step, elapsed(), signature, rng)
                with open(log_path, "a") as fh:
                    fh.write(json.dumps({"step": step, "elapsed_s": round(elapsed(), 1), "loss": loss.item()}) + "\n")

    model = model.cpu()
    mean_depth = train["depth"].astype(np.float32).mean(axis=0)
    metrics = evaluate(model, held_out, mean_depth)
    hard_light = evaluate(model, under_hard_light(held_out, s.seed), mean_depth)["model"]
    by_height = {}
    for h in PRESET_HEIGHTS:
        views = ensure_views(run_dir.data, eval_seeds, s.views_per_scene, config, f"eval views at {h:g} m", (h, h))
        by_height[f"{h:g}"] = evaluate(model, views, mean_depth)
    report = {"steps": s.steps, "wall_s_total": round(elapsed(), 1), "wall_s_views_this_invocation": round(views_s, 1),
              "train_views": int(len(train["rgb"])), "eval_views": int(len(held_out["rgb"])),
              "train_seeds": args.scene_seeds, "eval_seeds": args.eval_seeds, "settings": asdict(s),
              "camera_heights": list(heights), "lighting": args.lighting,
              "init": signature.get("init"), **metrics,
              "under_hard_light": hard_light, "by_camera_height": by_height}
    save_depth(model, run_dir.path, extra={"steps": str(s.steps)}, name=WEIGHTS)
    run_dir.write_results(report, _card(args, report, config, run_dir.weights),
                          {"format": "mgnav-depth", "config": asdict(config), "steps": s.steps})
    print(f"{'held-out views':<16} {'model':>8} {'mean baseline':>14}")
    for k in metrics["model"]:
        print(f"{k:<16} {metrics['model'][k]:>8.3f} {metrics['mean_baseline'][k]:>14.3f}")
    print(f"run folder: {run_dir.path}")
    if args.export_to_assets:
        # a network of other heights ships beside the built-in robot's, never over it
        weights, card = shipped_name(heights)
        run_dir.export_to_assets({WEIGHTS: weights, "card.md": card})
    return 0


def _card(args: argparse.Namespace, report: dict, config: DepthConfig, weights: Path) -> str:
    m, b = report["model"], report["mean_baseline"]
    rows = "\n".join(f"| {k} | {m[k]:.3f} | {b[k]:.3f} |" for k in m)
    height_rows = "\n".join(
        f"| {h} m | {r['model']['abs_rel']:.3f} / {r['mean_baseline']['abs_rel']:.3f} | "
        f"{r['model']['delta1']:.3f} / {r['mean_baseline']['delta1']:.3f} |" for h, r in report["by_camera_height"].items())
    size_kb = weights.stat().st_size / 1024
    command = command_of(args, "depth")
    return f"""# Monocular depth network (goal placement)

Trained by this project on its own simulator; no pretrained weights were used{init_text(report)}.

- Command: `{command}`
- Seed: {args.seed}; {report['steps']} steps of batch {args.batch_size}; wall time {report['wall_s_total'] / 60:.1f} min
  over the invocations that trained it ({platform.machine()} CPU, {args.threads} threads, shared box), of which
  {report['wall_s_views_this_invocation'] / 60:.1f} min of view rendering in the last invocation (views cached
  by an earlier invocation are not counted).
- Data: {report['train_views']} views of training scenes {report['train_seeds']} (free floor positions, random
  headings, the agent's camera: 128 px, hfov 90, {_heights_text(report['camera_heights'])}); evaluation on
  {report['eval_views']} views of held-out scenes {report['eval_seeds']}, drawn the same way. Loss: L1 on log-depth; left-right mirroring, brightness / contrast jitter{_lighting_text(report)}.
- Architecture: U-Net, strided 3x3 convolutions with batch norm to 1/32 (channels {list(config.widths)}),
  bilinear upsampling with skip connections back to 1/2; input {config.image_size} px, output
  {config.output_size} px log-depth.
- File: `{shipped_name(tuple(report['camera_heights']))[0]}` when shipped, `model.safetensors` in the run folder (fp16, {size_kb:.0f} KB); load with
  `mgnav.perception.depth.load_depth()` (the shipped one) or `load_depth(RUN_DIR)`.

## Held-out depth error

The baseline predicts the training-mean depth image.

| metric | model | mean baseline |
|---|---|---|
{rows}

Under the hard world's episode light (`--world hard`: exposure, gamma and a colour cast drawn per view; the
goal image's light): abs_rel {report['under_hard_light']['abs_rel']:.3f}, delta1 {report['under_hard_light']['delta1']:.3f}.

By camera height (held-out views of the same scenes, every view at that height: the robot presets' heights):

| camera height | abs_rel (model / mean baseline) | delta1 (model / mean baseline) |
|---|---|---|
{height_rows}
"""


def _lighting_text(report: dict) -> str:
    return ("; and on three views in four the hard world's range of light (exposure 0.6-1.4, gamma 0.8-1.25, an 8 % "
            "colour cast: `--lighting strong`)") if report.get("lighting") == "strong" else ""


def _heights_text(heights) -> str:
    lo, hi = heights
    if lo == hi:
        return f"camera {lo:g} m above the floor"
    return f"camera {lo:g}-{hi:g} m above the floor, drawn per view and given to the network as a fourth input channel"


__all__ = ["HELP", "add_arguments", "run", "evaluate", "parse_heights", "scene_views", "TrainSettings"]
