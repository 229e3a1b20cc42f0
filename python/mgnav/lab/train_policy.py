"""`mgnav train policy`: expert data on training scenes, then the diffusion policy, critic and stop head.

Both stages resume: data shards that exist under `--data` are kept, and the training state (weights, optimiser,
step, RNG) is written atomically every `--checkpoint-every` steps into the run folder (`mgnav.lab.training`);
`--resume` continues it. The weights (fp16 safetensors) are written into the run folder at the end, and replace
the shipped policy only with `--export-to-assets`.

One network covers the adapter ablation: on image-goal samples the geometry tokens are dropped with probability
`--adapter-dropout` (replaced by the adapter's learned 'absent' tokens), so `load_policy(adapter=False)` runs
the same weights without geometry, as it was trained to.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from mgnav.embodiment import Embodiment
from mgnav.errors import ConfigError
from mgnav.io_utils import atomic_write
from mgnav.lab.policy_data import IMAGE, POINT, ExpertDataConfig, generate_scene_samples, load_shards, shard_path, write_shard
from mgnav.lab.training import (
    WEIGHTS,
    RunFolder,
    add_train_arguments,
    add_embodiment_argument,
    command_of,
    delivered_camera,
    load_train_state,
    parse_train_seeds,
    resolve_device,
    save_train_state,
)
from mgnav.policy.navdp import NavDPNetwork, PolicyConfig
from mgnav.policy.navpolicy import file_digest, save_checkpoint

HELP = "generate expert data on training scenes and train the local diffusion policy (resumable)"


@dataclass
class TrainConfig:
    steps: int = 6000
    batch: int = 32
    lr: float = 5e-4
    weight_decay: float = 1e-4
    adapter_dropout: float = 0.5
    nogoal_fraction: float = 0.1  # point-goal samples trained as 'no goal' (NavDP's exploration mode)
    noise_weight: float = 0.8
    critic_weight: float = 0.2
    stop_weight: float = 0.5
    seed: int = 0
    save_every: int = 250
    minutes: float = 0.0  # wall budget for the training stage; 0 = no limit


def parse_range(text: str) -> list[int]:
    """Training scene seeds (within 0-999)."""
    return parse_train_seeds(text)


# --- data -------------------------------------------------------------------------------------------------------


def generate_data(folder: Path, seeds: list[int] | range, config: ExpertDataConfig, make_world: Any = None,
                  workers: int = 1) -> None:
    """One shard per scene seed in `folder` (those there are kept); `make_world(seed)` gives an `ExpertWorld`
    (default: the simulator's, rendering as `config.camera`). `workers` > 1 makes shards in that many processes
    (each scene's samples depend on its seed alone, so the shards are the same)."""
    import multiprocessing as mp

    from tqdm import tqdm

    todo = [s for s in seeds if not shard_path(folder, s).is_file()]
    if not todo:
        return
    if make_world is None:
        from mgnav.lab.sim_expert import WorldExpert

        camera = Embodiment.from_dict(json.loads(config.camera)) if config.camera else None
        make_world = partial(WorldExpert.from_seed, embodiment=camera)
    jobs = [(folder, seed, config, make_world) for seed in todo]
    bar = tqdm(total=len(jobs), desc="expert data (scenes)", unit="scene")
    threads = torch.get_num_threads()
    try:
        if workers > 1:
            with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
                for _ in pool.imap_unordered(_scene_shard, jobs):
                    bar.update()
        else:
            for job in jobs:
                _scene_shard(job)
                bar.update()
    finally:
        torch.set_num_threads(threads)
        bar.close()


def _scene_shard(job: tuple[Path, int, ExpertDataConfig, Any]) -> int:
    folder, seed, config, make_world = job
    torch.set_num_threads(1)  # the resizes are tiny: extra threads only spin on a shared box
    world = make_world(seed)
    try:
        data = generate_scene_samples(world, seed, config)
    finally:
        close = getattr(world, "close", None)
        if close is not None:
            close()
    write_shard(shard_path(folder, seed), data, config)
    return seed


class Batches:
    """Random minibatches from the in-memory dataset, as torch tensors."""

    def __init__(self, data: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        self.data = data
        self.n = len(data["mode"])
        self.rng = rng

    def sample(self, batch: int) -> dict[str, torch.Tensor]:
        idx = self.rng.integers(0, self.n, batch)
        d = self.data
        return {
            "rgb": torch.from_numpy(d["rgb"][idx]).permute(0, 3, 1, 2).float() / 255.0,
            "depth": torch.from_numpy(d["depth"][idx].astype(np.float32))[:, None],
            "goal_rgb": torch.from_numpy(d["goal_rgb"][idx]).permute(0, 3, 1, 2).float() / 255.0,
            "mode": torch.from_numpy(d["mode"][idx].astype(np.int64)),
            "goal_fl": torch.from_numpy(d["goal_fl"][idx]),
            "expert": torch.from_numpy(d["expert"][idx]),
            "candidates": torch.from_numpy(d["candidates"][idx]),
            "labels": torch.from_numpy(d["labels"][idx]),
            "stop": torch.from_numpy(d["stop"][idx].astype(np.float32)),
            **({"geometry": torch.from_numpy(d["geometry"][idx].astype(np.float32))} if "geometry" in d else {}),
        }


def attach_geometry(data: dict[str, np.ndarray], geometry: Any, cache: Path, batch: int = 32) -> None:
    """Pooled geometry tokens of every image-goal sample (point-goal rows stay zero), computed once with the
    frozen geometry model and cached (atomically) at `cache`; adds data["geometry"] (N, n, D') float16."""
    from tqdm import tqdm

    n = len(data["mode"])
    if cache.is_file():
        tokens = np.load(cache)
        if len(tokens) == n:
            data["geometry"] = tokens
            return
    rows = np.flatnonzero(data["mode"] == IMAGE)
    tokens = None
    with torch.no_grad():
        for i in tqdm(range(0, len(rows), batch), desc="geometry tokens", unit="batch"):
            idx = rows[i : i + batch]
            obs = torch.from_numpy(data["rgb"][idx]).permute(0, 3, 1, 2).float() / 255.0
            goal = torch.from_numpy(data["goal_rgb"][idx]).permute(0, 3, 1, 2).float() / 255.0
            out = geometry.pooled_tokens(obs, goal).numpy().astype(np.float16)
            if tokens is None:
                tokens = np.zeros((n, *out.shape[1:]), np.float16)
            tokens[idx] = out
    if tokens is None:
        return
    def write(path: Path) -> None:
        with open(path, "wb") as fh:
            np.save(fh, tokens)

    atomic_write(cache, write)
    data["geometry"] = tokens


def displacements(traj: torch.Tensor, step_scale: float) -> torch.Tensor:
    """(..., W, 2) robot-frame waypoints -> per-step displacements in units of `step_scale`."""
    prev = torch.cat([torch.zeros_like(traj[..., :1, :]), traj[..., :-1, :]], dim=-2)
    return (traj - prev) / step_scale


# --- training ---------------------------------------------------------------------------------------------------


def losses(
    net: NavDPNetwork,
    batch: dict[str, torch.Tensor],
    train: TrainConfig,
    gen: torch.Generator,
    sampler: Any,
) -> dict[str, torch.Tensor]:
    c = net.config
    b = batch["rgb"].shape[0]
    dev = batch["rgb"].device  # random draws come from the CPU generator `gen`, then move (same draws on any device)
    enc = net.rgbd_encoder
    rgb_tokens = enc.rgb_tokens(batch["rgb"])
    if c.memory_size > 1:  # training frames have no history: older slots hold the blank-frame tokens, as at reset
        blank = enc.rgb_tokens(torch.zeros_like(batch["rgb"][:1])).expand(b, -1, -1)
        queue = torch.stack([blank] * (c.memory_size - 1) + [rgb_tokens], dim=1)
    else:
        queue = rgb_tokens[:, None]
    memory = net.memory_tokens(queue, batch["depth"])
    is_image = batch["mode"] == IMAGE
    point_tok = net.point_goal_token(batch["goal_fl"])
    image_tok = net.image_goal_token(batch["goal_rgb"], batch["rgb"])
    nogoal = (~is_image) & (torch.rand(b, generator=gen).to(dev) < train.nogoal_fraction)
    goal_tok = torch.where(is_image[:, None], image_tok, point_tok)
    goal_tok = torch.where(nogoal[:, None], net.no_goal_token(b), goal_tok)
    geo, present = None, None
    if net.adapter is not None and "geometry" in batch and bool(is_image.any()):
        geo = batch["geometry"]
        present = is_image & (torch.rand(b, generator=gen).to(dev) >= train.adapter_dropout)
    cond = net.condition(memory, goal_tok, geo, present)

    x0 = displacements(batch["expert"], c.step_scale)
    if c.waypoint_dim > 2:
        x0 = F.pad(x0, (0, c.waypoint_dim - 2))
    t = torch.randint(0, sampler.steps, (b,), generator=gen).to(dev)
    noise = torch.randn(x0.shape, generator=gen).to(dev)
    eps = net.predict_noise(sampler.add_noise(x0, noise, t), t, cond)
    loss_noise = F.mse_loss(eps, noise)

    # Two candidates per sample (the expert and one other, drawn at random) keep the critic's batch small.
    pick = torch.randint(1, batch["candidates"].shape[1], (b,), generator=gen).to(dev)
    rows = torch.arange(b, device=dev)
    cands = torch.stack([batch["candidates"][:, 0], batch["candidates"][rows, pick]], dim=1)
    labels = torch.stack([batch["labels"][:, 0], batch["labels"][rows, pick]], dim=1)
    m = 2
    cx = displacements(cands, c.step_scale).flatten(0, 1)
    if c.waypoint_dim > 2:
        cx = F.pad(cx, (0, c.waypoint_dim - 2))
    critic = net.predict_critic(cx, cond.repeat_interleave(m, dim=0))
    loss_critic = F.mse_loss(critic, labels.flatten())

    out = {"noise": loss_noise, "critic": loss_critic}
    if net.stop is not None and bool(is_image.any()):
        logits = net.predict_stop(cond)[is_image]
        out["stop"] = F.binary_cross_entropy_with_logits(logits, batch["stop"][is_image])
        with torch.no_grad():
            out["stop_acc"] = ((logits > 0).float() == batch["stop"][is_image]).float().mean()
    else:
        out["stop"] = torch.zeros(())
    out["total"] = train.noise_weight * loss_noise + train.critic_weight * loss_critic + train.stop_weight * out["stop"]
    return out


def _save_state(path: Path, net: NavDPNetwork, opt: torch.optim.Optimizer, step: int, rng: np.random.Generator,
                gen: torch.Generator, log: list[dict[str, float]], wall: float) -> None:
    state = {
        "model": net.state_dict(), "optim": opt.state_dict(), "step": step, "np_rng": rng.bit_generator.state,
        "torch_gen": gen.get_state(), "log": log, "wall_s": wall, "config": net.config.to_dict(),
    }
    save_train_state(path, state)


def train(
    data: dict[str, np.ndarray],
    policy_config: PolicyConfig,
    train_config: TrainConfig,
    work: Path,
    progress: bool = True,
    device: Any = "cpu",
    init: Path | None = None,
) -> tuple[NavDPNetwork, dict[str, Any]]:
    """Trains in `work`, continuing the training state there when there is one; a new run starts from the
    weights of the policy checkpoint `init` when given (fine-tuning) rather than from random ones."""
    from tqdm import tqdm

    from mgnav.policy.diffusion import DiffusionSampler

    torch.manual_seed(train_config.seed)
    net = NavDPNetwork(policy_config)
    opt = torch.optim.AdamW(net.parameters(), lr=train_config.lr, weight_decay=train_config.weight_decay)
    rng = np.random.default_rng(train_config.seed)
    gen = torch.Generator().manual_seed(train_config.seed)
    step, log, wall_before = 0, [], 0.0
    state_path = work / "train_state.pt"
    if state_path.is_file():
        state = load_train_state(state_path)
        if state["config"] != policy_config.to_dict():
            raise ConfigError(f"{state_path} belongs to another policy configuration; use another --out")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optim"])
        step, log, wall_before = state["step"], state["log"], state["wall_s"]
        rng.bit_generator.state = state["np_rng"]
        gen.set_state(state["torch_gen"])
        print(f"resuming from step {step}")
    elif init is not None:
        net.load_state_dict(initial_network(init, policy_config).state_dict())
    net.to(device)
    sampler = DiffusionSampler(policy_config.diffusion_steps)
    batches = Batches(data, rng)
    t0 = time.perf_counter()
    net.train()
    bar = tqdm(total=train_config.steps, initial=step, desc="policy training", unit="step", disable=not progress)
    window: dict[str, float] = {}
    window_n = 0
    while step < train_config.steps:
        # Cosine decay over the run: by steps, or by the wall budget when that ends the run first.
        elapsed = wall_before + time.perf_counter() - t0
        progress = step / train_config.steps
        if train_config.minutes > 0:
            progress = max(progress, elapsed / (train_config.minutes * 60))
        lr = train_config.lr * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
        for g in opt.param_groups:
            g["lr"] = lr
        batch = {k: v.to(device) for k, v in batches.sample(train_config.batch).items()}
        out = losses(net, batch, train_config, gen, sampler)
        opt.zero_grad(set_to_none=True)
        out["total"].backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        step += 1
        for k, v in out.items():
            window[k] = window.get(k, 0.0) + float(v.detach())
        window_n += 1
        bar.update(1)
        if step % 10 == 0:
            bar.set_postfix({k: f"{v / window_n:.3f}" for k, v in window.items() if k != "total"})
        elapsed = wall_before + time.perf_counter() - t0
        out_of_time = train_config.minutes > 0 and elapsed > train_config.minutes * 60
        if step % train_config.save_every == 0 or step == train_config.steps or out_of_time:
            # Logged losses are means over the steps since the previous save.
            log.append({"step": step, "wall_s": round(elapsed, 1), **{k: round(v / window_n, 4) for k, v in window.items()}})
            window, window_n = {}, 0
            _save_state(state_path, net, opt, step, rng, gen, log, elapsed)
        if out_of_time:
            break
    bar.close()
    net.cpu().eval()
    summary = {"steps": step, "wall_s": round(wall_before + time.perf_counter() - t0, 1), "log": log,
               "samples": int(batches.n), "train": asdict(train_config)}
    return net, summary


# --- stop threshold ---------------------------------------------------------------------------------------------


@torch.no_grad()
def stop_probabilities(net: NavDPNetwork, data: dict[str, np.ndarray], use_geometry: bool, batch: int = 64) -> np.ndarray:
    """Goal-match probability of every image-goal sample of `data` (geometry tokens used when asked and present)."""
    net.eval()
    rows = np.flatnonzero(data["mode"] == IMAGE)
    out = []
    for i in range(0, len(rows), batch):
        idx = rows[i : i + batch]
        rgb = torch.from_numpy(data["rgb"][idx]).permute(0, 3, 1, 2).float() / 255.0
        goal = torch.from_numpy(data["goal_rgb"][idx]).permute(0, 3, 1, 2).float() / 255.0
        depth = torch.from_numpy(data["depth"][idx].astype(np.float32))[:, None]
        queue = net.rgbd_encoder.rgb_tokens(rgb)[:, None]
        memory = net.memory_tokens(queue, depth)
        geo = torch.from_numpy(data["geometry"][idx].astype(np.float32)) if use_geometry and "geometry" in data else None
        cond = net.condition(memory, net.image_goal_token(goal, rgb), geo)
        out.append(torch.sigmoid(net.predict_stop(cond)).numpy())
    return np.concatenate(out) if out else np.zeros(0, np.float32)


def calibrate_stop_threshold(probs: np.ndarray, labels: np.ndarray, precision: float = 0.8) -> tuple[float, dict[str, float]]:
    """Smallest threshold whose stops are right (`labels`: within the success distance) at least `precision` of
    the time on held-out samples: a wrong stop ends an episode, a missed one only costs steps. (0.9 was tried
    first on the held-out training scenes and is out of reach of the shipped model: 0.85 at best.)"""
    labels = labels.astype(bool)
    best = 0.95
    for t in np.arange(0.5, 0.96, 0.05):
        called = probs > t
        if called.sum() >= 5 and labels[called].mean() >= precision:
            best = float(t)
            break
    called = probs > best
    stats = {
        "threshold": round(best, 2),
        "precision": round(float(labels[called].mean()) if called.any() else 0.0, 3),
        "recall": round(float(called[labels].mean()) if labels.any() else 0.0, 3),
        "samples": int(len(labels)),
    }
    return best, stats


def calibrate(args: argparse.Namespace, run_dir: RunFolder, policy_config: PolicyConfig,
              data_config: ExpertDataConfig) -> dict[str, Any]:
    """Held-out training scenes (never seen in training, never evaluation scenes) -> stop thresholds per variant,
    written into the run's checkpoint metadata."""
    from mgnav.policy.navpolicy import load_network, read_checkpoint

    seeds = parse_train_seeds(args.calibration_seeds, "--calibration-seeds")
    if set(seeds) & set(parse_train_seeds(args.scene_seeds)):
        raise ConfigError(f"--calibration-seeds {args.calibration_seeds} overlap --scene-seeds {args.scene_seeds}: "
                          "the stop threshold is calibrated on scenes held out of training")
    folder = run_dir.data.parent / (run_dir.data.name + "_calibration")
    generate_data(folder, seeds, data_config, workers=args.data_workers)
    data = load_shards(folder, seeds, data_config)
    net = load_network(run_dir.weights)
    result: dict[str, Any] = {"scenes": args.calibration_seeds}
    # A stop is right when the agent is within the success distance (the facing condition of the training label
    # is stricter than the task's success test).
    correct = data["goal_distance"][data["mode"] == IMAGE] < data_config.stop_distance_m
    if net.adapter is not None:
        geometry_id = _attach_geometry_or_skip(data, policy_config, args, folder)  # tokens cached beside their data
        if geometry_id is not None:
            result["adapter"] = calibrate_stop_threshold(stop_probabilities(net, data, True), correct)[1]
    result["no-adapter"] = calibrate_stop_threshold(stop_probabilities(net, data, False), correct)[1]
    _, _, metadata = read_checkpoint(run_dir.weights)
    extra = {k: json.loads(v) for k, v in metadata.items() if k not in ("format", "version", "config")}
    extra["stop_calibration"] = result
    save_checkpoint(net, run_dir.weights, extra=extra)
    return result


# --- command ----------------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_train_arguments(parser, "policy", scene_seeds="0-199", steps=TrainConfig.steps, seed=TrainConfig.seed,
                        threads=1)
    parser.add_argument("--samples-per-scene", type=int, default=80)
    parser.add_argument("--batch-size", type=int, default=TrainConfig.batch)
    parser.add_argument("--lr", type=float, default=TrainConfig.lr)
    parser.add_argument("--adapter-dropout", type=float, default=TrainConfig.adapter_dropout)
    parser.add_argument("--no-adapter", action="store_true", help="train a network without the geometry adapter")
    parser.add_argument("--geometry", default=None, help="geometry checkpoint (default: the shipped one)")
    parser.add_argument("--minutes", type=float, default=0.0, help="wall budget of the training stage (0: none)")
    parser.add_argument("--checkpoint-every", type=int, default=TrainConfig.save_every,
                        help="steps between training states")
    parser.add_argument("--data-only", action="store_true", help="only generate the expert data")
    parser.add_argument("--calibration-seeds", default="900-915",
                        help="held-out training scenes for the stop threshold (default %(default)s)")
    parser.add_argument("--calibrate-only", action="store_true",
                        help="only calibrate the stop threshold of the model in --out")
    parser.add_argument("--data-workers", type=int, default=1, metavar="N",
                        help="processes that make the expert data, one scene each at a time (default 1)")
    add_embodiment_argument(parser, "policy")
    parser.add_argument("--init", type=Path, default=None, metavar="CHECKPOINT",
                        help="start a new run from these policy weights (fine-tuning; e.g. the shipped policy for "
                             "another robot's camera) instead of random ones")


def _attach_geometry_or_skip(data: dict[str, np.ndarray], policy_config: PolicyConfig, args: argparse.Namespace,
                             cache_dir: Path) -> str | None:
    """Geometry tokens from the frozen geometry model when one is available; without one the adapter trains on
    its 'absent' tokens only, and a later run (more --steps) continues with geometry once it ships."""
    from mgnav.errors import CheckpointError
    from mgnav.policy.geometry import load_geometry
    from mgnav.policy.vggt_loading import SHIPPED_DIR, WEIGHTS_NAME

    try:
        geometry = load_geometry(args.geometry).eval()
    except CheckpointError as exc:
        print(f"policy: no geometry model ({exc}); the adapter sees no geometry in this run")
        return None
    size = geometry.config.image_size
    tokens = geometry.pooled_tokens(torch.zeros(1, 3, size, size), torch.zeros(1, 3, size, size))
    if tuple(tokens.shape[1:]) != (policy_config.geometry_tokens, policy_config.geometry_dim):
        raise ConfigError(f"geometry pooled tokens {tuple(tokens.shape[1:])} do not fit the adapter "
                          f"({policy_config.geometry_tokens}, {policy_config.geometry_dim})")
    if size != policy_config.image_size:
        raise ConfigError(f"geometry image_size {size} != policy image_size {policy_config.image_size}: "
                          "the expert data is stored at the policy's size")
    weights = Path(args.geometry) if args.geometry else SHIPPED_DIR / WEIGHTS_NAME
    if weights.is_dir():
        weights = weights / WEIGHTS_NAME
    digest = file_digest(weights)
    cache_dir.mkdir(parents=True, exist_ok=True)
    attach_geometry(data, geometry, cache_dir / f"geometry_tokens_{digest}_{len(data['mode'])}.npy")
    return f"{weights.name}:{digest}"


def initial_network(path: Path, policy_config: PolicyConfig) -> NavDPNetwork:
    """The policy checkpoint a run starts from (`--init`), refused when it is of another configuration."""
    from mgnav.policy.navpolicy import load_network

    start = load_network(path)
    if start.config.to_dict() != policy_config.to_dict():
        raise ConfigError(f"--init {path} is a policy of another configuration; expected {policy_config}")
    return start


def run(args: argparse.Namespace) -> int:
    seeds = parse_train_seeds(args.scene_seeds)
    device = resolve_device(args.device)
    if args.data_workers < 1:
        raise ConfigError(f"--data-workers {args.data_workers}: expected a number of processes, at least 1")
    if args.calibrate_only and args.out is None:
        raise ConfigError("--calibrate-only needs --out RUN_DIR: the run whose model to calibrate")
    torch.set_num_threads(max(1, args.threads))
    run_dir = RunFolder.open(args, "policy", training=not (args.data_only or args.calibrate_only))
    policy_config = PolicyConfig(adapter=not args.no_adapter)
    data_config = ExpertDataConfig(
        horizon=policy_config.horizon, step_m=policy_config.step_scale, image_size=policy_config.image_size,
        samples_per_scene=args.samples_per_scene, camera=delivered_camera(args.embodiment, policy_config.obs_size),
    )
    if args.calibrate_only:
        print(json.dumps(calibrate(args, run_dir, policy_config, data_config)))
        if args.export_to_assets:
            names = {WEIGHTS: "policy.safetensors", "metrics.json": "policy.json", "card.md": "CARD.md"}
            run_dir.export_to_assets({k: v for k, v in names.items() if (run_dir.path / k).is_file()})
        return 0
    if args.init is not None:
        initial_network(args.init, policy_config)  # a bad --init fails now, not after the data
    t0 = time.perf_counter()
    generate_data(run_dir.data, seeds, data_config, workers=args.data_workers)
    data_wall = time.perf_counter() - t0
    if args.data_only:
        return 0
    data = load_shards(run_dir.data, seeds, data_config)
    geometry_id = None
    if policy_config.adapter:
        geometry_id = _attach_geometry_or_skip(data, policy_config, args, run_dir.data)
    train_config = TrainConfig(steps=args.steps, batch=args.batch_size, lr=args.lr, adapter_dropout=args.adapter_dropout,
                               seed=args.seed, minutes=args.minutes, save_every=args.checkpoint_every)
    net, summary = train(data, policy_config, train_config, run_dir.path, device=device, init=args.init)
    summary["geometry"] = geometry_id
    summary["embodiment"] = Embodiment.resolve(args.embodiment).name
    summary["init"] = None if args.init is None else f"{args.init.name}:{file_digest(args.init)}"
    summary.update({"scenes": args.scene_seeds, "samples_per_scene": args.samples_per_scene,
                    "data_wall_s": round(data_wall, 1), "image_goal_samples": int((data["mode"] == IMAGE).sum()),
                    "point_goal_samples": int((data["mode"] == POINT).sum()),
                    "stop_positives": int(data["stop"].sum())})
    save_checkpoint(net, run_dir.weights, extra={"train": {k: v for k, v in summary.items() if k != "log"}})
    print(f"policy: {summary['steps']} steps in {summary['wall_s']} s on {summary['samples']} samples -> {run_dir.weights}")
    summary["stop_calibration"] = calibrate(args, run_dir, policy_config, data_config)
    print(f"stop calibration: {json.dumps(summary['stop_calibration'])}")
    run_dir.write_results(summary, _card(args, summary), {"format": "mgnav-policy", "config": policy_config.to_dict()})
    print(f"run folder: {run_dir.path}")
    if args.export_to_assets:
        run_dir.export_to_assets({WEIGHTS: "policy.safetensors", "metrics.json": "policy.json", "card.md": "CARD.md"})
    return 0


def _card(args: argparse.Namespace, summary: dict[str, Any]) -> str:
    last = summary["log"][-1] if summary["log"] else {}
    losses_text = ", ".join(f"{k} {v}" for k, v in last.items() if k not in ("step", "wall_s")) or "none logged"
    start = "no pretrained weights were used" if summary["init"] is None else \
        f"fine-tuned from this project's policy {summary['init']}"
    return f"""# Local diffusion policy (NavDP-style, with critic, stop head and geometry adapter)

Trained by this project on its own simulator's expert (`mgnav train policy`); {start}.

- Command: `{command_of(args, "policy")}`
- Camera and body: {summary['embodiment']}'s, its frames as the agent hands them to the policy (cut to the
  policy's 90-degree field of view where wider, at the policy's input size).
- Seed: {args.seed}; {summary['steps']} steps of batch {args.batch_size}; {summary['wall_s'] / 60:.1f} min of
  training wall time, {summary['data_wall_s'] / 60:.1f} min of expert data in the last invocation.
- Data: {summary['samples']} expert samples of training scenes {args.scene_seeds} ({summary['point_goal_samples']}
  point-goal, {summary['image_goal_samples']} image-goal, {summary['stop_positives']} stop positives); geometry
  tokens from {summary['geometry']}.
- Metrics: losses over the last logged window: {losses_text}. Stop thresholds calibrated on held-out training
  scenes {args.calibration_seeds}: {json.dumps(summary.get('stop_calibration', {}))}. Navigation figures come
  from `mgnav policy-eval` and `mgnav eval`.
- File: `model.safetensors` in the run folder (`policy.safetensors` when shipped); load with
  `mgnav.policy.load_policy(path)`.
"""
