"""`mgnav train goal-check`: train the goal-view check (`mgnav.perception.goal_check`) on rendered pairs.

Pairs of training scenes (`--scene-seeds`) are rendered once and cached in shards (`mgnav.lab.goal_check_data`).
The loss is binary cross-entropy on "taken within 1 m, facing about the same way" (`goal_check_data.labels`)
plus a smooth-L1 regression of the goal camera's pose for views within 3 m that face within 90 degrees of it.
Both images are mirrored together (the pose with them) and jittered in brightness and contrast apart;
`--lighting strong` also puts three pairs in four under one draw of the hard world's light. At the
end the threshold is calibrated on pairs of held-out training scenes (`--val-seeds`, the lowest with the
target precision) and every figure is measured on pairs of evaluation scenes (`--eval-seeds`), in the scene's light
and under the hard world's. The run folder is `mgnav.lab.training`'s; `--resume` continues it, `--init` fine-tunes
given weights, and only `--export-to-assets` replaces the shipped network.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from mgnav.embodiment import Embodiment
from mgnav.errors import ConfigError
from mgnav.lab.goal_check_data import KINDS, PairPlan, ensure_pairs, labels
from mgnav.lab.training import (
    WEIGHTS,
    RunFolder,
    add_embodiment_argument,
    add_fine_tune_arguments,
    add_train_arguments,
    check_positive,
    command_of,
    delivered_camera,
    fine_tune_signature,
    hard_light_draws,
    init_text,
    parse_held_out_seeds,
    parse_train_seeds,
    relight,
    resolve_device,
    resume,
    save_checkpoint,
    warmup_cosine_lr,
)
from mgnav.perception.depth import to_input
from mgnav.perception.goal_check import WEIGHTS_NAME, GoalCheck, GoalCheckConfig, load_goal_check, save_goal_check
from mgnav.policy.navdp import PolicyConfig

HELP = "train the goal-view check: was the goal image taken near here, and where is its camera"
POSE_RANGE_M = 3.0  # views within this geodesic distance (and facing within 90 degrees) learn the goal's pose
POSE_WEIGHT = 0.5
MODEL_INPUT = PolicyConfig().obs_size  # (H, W) of the frames the agent hands its models, the check's among them


@dataclass(frozen=True)
class TrainSettings:  # the defaults are the shipped network's run
    steps: int = 2500
    batch_size: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-4
    warmup: int = 100
    seed: int = 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    s = TrainSettings()
    add_train_arguments(parser, "goal-check", scene_seeds="0-399", steps=s.steps, seed=s.seed, threads=2)
    parser.add_argument("--val-seeds", default="900-939", help="held-out training scenes the threshold is "
                        "calibrated on (within 0-999, outside --scene-seeds; default %(default)s)")
    parser.add_argument("--eval-seeds", default="1000-1039", help="evaluation scenes (>= 1000) of the figures")
    parser.add_argument("--goals-per-scene", type=int, default=PairPlan.goals_per_scene)
    lo, hi = PairPlan.around_range
    parser.add_argument("--around-views", type=int, default=PairPlan.around,
                        help=f"views per goal {lo:g}-{hi:g} m from it on any side, half facing its way (hard "
                        "negatives past and beside the goal camera; default %(default)s)")
    add_embodiment_argument(parser, "check")
    parser.add_argument("--batch-size", type=int, default=s.batch_size)
    parser.add_argument("--lr", type=float, default=s.lr)
    parser.add_argument("--precision", type=float, default=0.9,
                        help="precision the calibrated threshold reaches on --val-seeds (default %(default)s)")
    parser.add_argument("--max-minutes", type=float, default=None,
                        help="stop training after this many minutes (the cosine schedule runs over --steps)")
    parser.add_argument("--checkpoint-every", type=int, default=250, help="steps between training states")
    add_fine_tune_arguments(parser, "goal-check", "python/mgnav/assets/goal-check/goal_check.safetensors",
                            "each image's brightness and contrast, the shipped network's",
                            "also one draw of the hard world's light on both images of three pairs in four")


def _batch(data: dict[str, np.ndarray], index: np.ndarray, size: int, rng: np.random.Generator | None,
           lighting: str = "mild"):
    view, goal = data["view"][index], data["goal"][data["goal_index"][index]]
    target, weight = (torch.from_numpy(a) for a in labels({k: data[k][index] for k in ("distance", "turn")}))
    fl = data["goal_fl"][index].copy()
    turn = data["turn"][index].copy()
    if rng is not None:  # mirrored together: the goal's left and its turn change sign
        flip = rng.random(len(index)) < 0.5
        view[flip], goal[flip] = view[flip][:, :, ::-1], goal[flip][:, :, ::-1]
        fl[flip, 1], turn[flip] = -fl[flip, 1], -turn[flip]
    x, g = to_input(view, size), to_input(goal, size)
    if rng is not None:  # the tour's light is not the episode's: each image jittered on its own
        for t in (x, g):
            gain = torch.from_numpy(rng.uniform(0.75, 1.25, (len(index), 1, 1, 1)).astype(np.float32))
            bias = torch.from_numpy(rng.uniform(-0.08, 0.08, (len(index), 1, 1, 1)).astype(np.float32))
            t.mul_(gain).add_(bias).clamp_(0.0, 1.0)
        if lighting == "strong":  # an episode's light falls on its goal image and on the agent's views alike
            x, g = relight(rng, x, g)
    pose = torch.from_numpy(np.concatenate([fl, np.sin(turn)[:, None], np.cos(turn)[:, None]], axis=1).astype(np.float32))
    d = data["distance"][index]
    posed = torch.from_numpy((np.isfinite(d) & (d < POSE_RANGE_M) & (np.abs(turn) < np.pi / 2)).astype(np.float32))
    return x, g, target, weight, pose, posed


def loss_of(out: torch.Tensor, target, weight, pose, posed) -> tuple[torch.Tensor, torch.Tensor]:
    bce = (F.binary_cross_entropy_with_logits(out[:, 0], target, reduction="none") * weight).sum() / weight.sum().clamp(min=1)
    reg = (F.smooth_l1_loss(out[:, 1:], pose, reduction="none").sum(1) * posed).sum() / posed.sum().clamp(min=1)
    return bce, reg


@torch.no_grad()
def predict(model: GoalCheck, data: dict[str, np.ndarray], batch: int = 256) -> np.ndarray:
    """(N, 5) outputs of every pair: probability, forward, left, sin and cos of the turn."""
    model.eval()
    outs = []
    for i in range(0, len(data["view"]), batch):
        x, g, *_ = _batch(data, np.arange(i, min(i + batch, len(data["view"]))), model.config.image_size, None)
        outs.append(model(x, g).numpy())
    model.train()
    out = np.concatenate(outs)
    out[:, 0] = 1.0 / (1.0 + np.exp(-out[:, 0]))
    return out


def calibrate(prob: np.ndarray, target: np.ndarray, weight: np.ndarray, precision: float) -> float:
    """The lowest threshold at which the share of true positives among the weighted views above it reaches
    `precision` (and stays there above it)."""
    keep = weight > 0
    p, t = prob[keep], target[keep]
    order = np.argsort(-p)
    hits = np.cumsum(t[order])
    prec = hits / np.arange(1, len(order) + 1)
    ok = np.minimum.accumulate(prec) >= precision  # precision at this cut and at every higher one
    if not ok.any():
        return float(min(0.99, p.max()))
    last = int(np.flatnonzero(ok).max())
    return float(np.clip(p[order][last], 0.01, 0.99))


def figures(out: np.ndarray, data: dict[str, np.ndarray], threshold: float) -> dict:
    """AUC, precision and recall at `threshold`, positives' pose errors, and the rate of 'near' calls per kind
    of view and per distance band."""
    target, weight = labels(data)
    keep = weight > 0
    p, t = out[keep, 0], target[keep]
    order = np.argsort(p)
    ranks = np.empty(len(p))
    ranks[order] = np.arange(1, len(p) + 1)
    n_pos, n_neg = t.sum(), (1 - t).sum()
    auc = float((ranks[t == 1].sum() - n_pos * (n_pos + 1) / 2) / max(1.0, n_pos * n_neg))
    called = p >= threshold
    precision = float((called & (t == 1)).sum() / max(1, called.sum()))
    recall = float((called & (t == 1)).sum() / max(1, (t == 1).sum()))
    pos = (target == 1)
    err = np.linalg.norm(out[pos, 1:3] - data["goal_fl"][pos], axis=1)
    turn_err = np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(out[pos, 3], out[pos, 4]) - data["turn"][pos])))))
    d = data["distance"]
    bands = {}
    for lo, hi in ((0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 3.0), (3.0, np.inf)):
        sel = np.isfinite(d) & (d >= lo) & (d < hi) & (np.degrees(np.abs(data["turn"])) <= 45)
        bands[f"{lo:g}-{hi:g} m"] = {"views": int(sel.sum()), "called_pct": round(100 * float((out[sel, 0] >= threshold).mean()) if sel.any() else 0.0, 1)}
    kinds = {k: round(100 * float((out[data["kind"] == i, 0] >= threshold).mean()), 1)
             for i, k in enumerate(KINDS) if (data["kind"] == i).any()}
    return {"pairs": int(len(d)), "weighted": int(keep.sum()), "positives": int(n_pos), "auc": round(auc, 4),
            "threshold": round(threshold, 4), "precision": round(precision, 4), "recall": round(recall, 4),
            "positive_pose_error_m_median": round(float(np.median(err)), 3) if len(err) else None,
            "positive_turn_error_deg_median": round(float(np.median(turn_err)), 1) if len(err) else None,
            "called_pct_by_kind": kinds, "called_pct_facing_goal_by_distance": bands}


def run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    torch.set_num_threads(max(1, args.threads))
    train_seeds, eval_seeds = parse_train_seeds(args.scene_seeds), parse_held_out_seeds(args.eval_seeds)
    val_seeds = parse_train_seeds(args.val_seeds, "--val-seeds")
    if set(val_seeds) & set(train_seeds):
        raise ConfigError(f"--val-seeds {args.val_seeds} overlap --scene-seeds {args.scene_seeds}: the threshold is "
                          "calibrated on scenes the network never saw")
    check_positive(args, "steps", "batch_size", "goals_per_scene", "checkpoint_every")
    if args.around_views < 0:
        raise ConfigError(f"--around-views {args.around_views}: expected a number of views >= 0")
    plan = PairPlan(goals_per_scene=args.goals_per_scene, around=args.around_views,
                    camera=delivered_camera(args.embodiment, MODEL_INPUT))
    config = GoalCheckConfig(image_size=plan.size)
    init = None if args.init is None else initial_model(args.init, config)  # a bad --init fails before the pairs
    if not 0.0 < args.precision < 1.0:
        raise ConfigError(f"--precision {args.precision}: expected a fraction in (0, 1)")
    device = resolve_device(args.device)
    run_dir = RunFolder.open(args, "goal-check")
    s = TrainSettings(steps=args.steps, batch_size=args.batch_size, lr=args.lr, seed=args.seed)
    train = ensure_pairs(run_dir.data, train_seeds, plan, "train pairs")
    val = ensure_pairs(run_dir.data, val_seeds, plan, "val pairs")
    held_out = ensure_pairs(run_dir.data, eval_seeds, plan, "eval pairs")
    data_s = time.perf_counter() - started
    print(f"pairs: {len(train['view'])} training ({len(train_seeds)} scenes), {len(val['view'])} validation, "
          f"{len(held_out['view'])} evaluation")

    settings = {k: v for k, v in asdict(s).items() if k != "steps"}
    signature = {"config": asdict(config), "plan": asdict(plan), "settings": settings, "train_seeds": args.scene_seeds}
    signature.update(fine_tune_signature(args))
    torch.manual_seed(s.seed)
    model = GoalCheck(config)
    if init is not None:
        model.load_state_dict(init.state_dict())
    model = model.to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=s.lr, weight_decay=s.weight_decay)
    rng = np.random.default_rng(s.seed)
    step, elapsed_before = resume(run_dir.state, signature, model, opt, rng, args.resume)
    budget = None if args.max_minutes is None else 60.0 * args.max_minutes

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - started

    log_path = run_dir.path / "log.jsonl"
    model.train()
    with tqdm(total=s.steps, initial=step, desc="train goal-check", unit="step") as bar:
        while step < s.steps and (budget is None or elapsed() < budget):
            for group in opt.param_groups:
                group["lr"] = warmup_cosine_lr(step, s.lr, s.warmup, s.steps, floor=0.05)
            batch = _batch(train, rng.integers(0, len(train["view"]), s.batch_size), config.image_size, rng,
                           args.lighting)
            x, g, *targets = (t.to(device) for t in batch)
            bce, reg = loss_of(model(x, g), *targets)
            loss = bce + POSE_WEIGHT * reg
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            bar.update(1)
            bar.set_postfix(bce=f"{bce.item():.3f}", pose=f"{reg.item():.3f}")
            if step % args.checkpoint_every == 0 or step == s.steps:
                save_checkpoint(run_dir.state, model, opt, step, elapsed(), signature, rng)
                with open(log_path, "a") as fh:
                    fh.write(json.dumps({"step": step, "elapsed_s": round(elapsed(), 1), "bce": bce.item(),
                                         "pose": reg.item()}) + "\n")
    save_checkpoint(run_dir.state, model, opt, step, elapsed(), signature, rng)

    model = model.cpu()
    target, weight = labels(val)
    threshold = calibrate(predict(model, val)[:, 0], target, weight, args.precision)
    model.config = dataclasses.replace(model.config, threshold=threshold)
    report = {"steps": step, "wall_s_total": round(elapsed(), 1), "wall_s_data_this_invocation": round(data_s, 1),
              "train_pairs": int(len(train["view"])), "train_seeds": args.scene_seeds, "val_seeds": args.val_seeds,
              "eval_seeds": args.eval_seeds, "settings": asdict(s), "plan": asdict(plan),
              "precision_target": args.precision, "lighting": args.lighting, "init": signature.get("init"),
              "embodiment": Embodiment.resolve(args.embodiment).name,
              "validation": figures(predict(model, val), val, threshold),
              "evaluation": figures(predict(model, held_out), held_out, threshold)}
    lit = under_hard_light(held_out, s.seed)
    report["evaluation_hard_light"] = figures(predict(model, lit), lit, threshold)
    save_goal_check(model, run_dir.path, name=WEIGHTS, extra={"steps": str(step)})
    run_dir.write_results(report, _card(args, report, config), {"format": "mgnav-goal-check",
                                                                 "config": asdict(model.config), "steps": step})
    e = report["evaluation"]
    print(f"evaluation pairs: AUC {e['auc']:.3f}, threshold {threshold:.3f}: precision {e['precision']:.3f}, "
          f"recall {e['recall']:.3f}; pose error of positives {e['positive_pose_error_m_median']} m (median)")
    print(f"run folder: {run_dir.path}")
    if args.export_to_assets:
        run_dir.export_to_assets({WEIGHTS: WEIGHTS_NAME, "card.md": "CARD.md"})
    return 0


def under_hard_light(data: dict[str, np.ndarray], seed: int) -> dict[str, np.ndarray]:
    """The same pairs, each goal image and its views under one draw of the hard world's episode light
    (`--world hard`; no instance buffer, so no object is repainted)."""
    draws = hard_light_draws(len(data["goal"]), seed)
    return {**data, "goal": np.stack([d.apply(im, None) for d, im in zip(draws, data["goal"])]),
            "view": np.stack([draws[g].apply(im, None) for g, im in zip(data["goal_index"], data["view"])])}


def initial_model(path: Path, config: GoalCheckConfig) -> GoalCheck:
    """The network `--init` names, refused when its configuration (all but the calibrated threshold, which this
    run sets anew) is not the one this run trains."""
    model = load_goal_check(path)  # (a missing or unreadable file is its clear error)
    if dataclasses.replace(model.config, threshold=config.threshold) != config:
        raise ConfigError(f"--init {path}: a goal-view check of configuration {asdict(model.config)}, this run trains "
                          f"{asdict(config)}")
    return model


def _card(args: argparse.Namespace, report: dict, config: GoalCheckConfig) -> str:
    v, e, h = report["validation"], report["evaluation"], report["evaluation_hard_light"]
    bands = "\n".join(f"| {k} | {b['views']} | {b['called_pct']} |" for k, b in e["called_pct_facing_goal_by_distance"].items())
    kinds = ", ".join(f"{k} {p} %" for k, p in e["called_pct_by_kind"].items())
    return f"""# Goal-view check (`load_goal_check()`)

Trained by this project on its own simulator; no pretrained weights were used{init_text(report)}.

- Command: `{command_of(args, "goal-check")}`
- Seed: {args.seed}; {report['steps']} steps of batch {args.batch_size}; wall time {report['wall_s_total'] / 60:.1f} min over
  the invocations that trained it ({platform.machine()}, {args.threads} threads, device {args.device}), of which
  {report['wall_s_data_this_invocation'] / 60:.1f} min of rendering pairs in the last invocation.
- Data: {report['train_pairs']} pairs of training scenes {report['train_seeds']}: per scene {args.goals_per_scene} goal views
  (the end of a 1-3 m expert path, its last segment's heading give or take 30 degrees) and per goal views near it
  facing its way, on the approach 0.5-3 m back, near it turned away{_around_text(report)} (`mgnav.lab.goal_check_data`);
  128 px renders of {_camera_text(report)}, stored at {config.image_size} px. Both images mirrored together and
  jittered in brightness and contrast apart{_lighting_text(report)}.
- Target: 1 within 1 m (geodesic) facing within 45 degrees of the goal's heading, 0 beyond 1.3 m or turned past
  90 degrees, the rest left out; plus the goal camera's pose (smooth L1) for views within 3 m facing within 90.
- Architecture: one trunk of four 3x3 convolutions (channels {list(config.widths)}) for both images, the two 8 x 8
  grids and their product compared by two more, a two-layer head; {sum(p.numel() for p in GoalCheck(config).parameters()) / 1e6:.2f} M parameters.
- Threshold {report['validation']['threshold']}: the lowest with precision >= {report['precision_target']} on held-out training scenes {report['val_seeds']}.

## Figures

| pairs | AUC | precision | recall | pose error of positives (median) | turn error (median) |
|---|---|---|---|---|---|
| validation, scenes {report['val_seeds']} | {v['auc']} | {v['precision']} | {v['recall']} | {v['positive_pose_error_m_median']} m | {v['positive_turn_error_deg_median']} deg |
| evaluation, scenes {report['eval_seeds']} | {e['auc']} | {e['precision']} | {e['recall']} | {e['positive_pose_error_m_median']} m | {e['positive_turn_error_deg_median']} deg |
| the same under the hard world's light (one draw per goal and its views) | {h['auc']} | {h['precision']} | {h['recall']} | {h['positive_pose_error_m_median']} m | {h['positive_turn_error_deg_median']} deg |

Evaluation views facing within 45 degrees of the goal's heading, called near by distance:

| geodesic distance | views | called near % |
|---|---|---|
{bands}

Called near by kind of view (evaluation): {kinds}.
"""


def _camera_text(report: dict) -> str:
    if not report["plan"]["camera"]:
        return "the built-in camera"
    view = json.loads(report["plan"]["camera"])
    return (f"{report['embodiment']}'s camera as the agent hands its frames to the check ({view['rgb_hfov']:.0f} "
            f"degrees at {view['sensor_height']} m)")


def _around_text(report: dict) -> str:
    n, (lo, hi) = report["plan"]["around"], report["plan"]["around_range"]
    return f", elsewhere, and {n} {lo:g}-{hi:g} m from it on any side (half facing its way)" if n else ", and elsewhere"


def _lighting_text(report: dict) -> str:
    return ("; three pairs in four under one draw of the hard world's light (exposure, gamma, colour cast: "
            "`--lighting strong`)") if report.get("lighting") == "strong" else ""


__all__ = ["HELP", "add_arguments", "run", "calibrate", "figures", "TrainSettings"]
