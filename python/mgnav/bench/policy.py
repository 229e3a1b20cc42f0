"""`mgnav bench policy`: one policy call with K trajectory samples, batched (ours) against the same network
drawing the K samples one at a time (baseline) and against the same batched call in PyTorch instead of ONNX
Runtime, plus the sample check against the depth point cloud."""

from __future__ import annotations

import argparse

import numpy as np
import torch

from mgnav.bench import Row, add_common_arguments, best_of, report
from mgnav.embodiment import DEFAULT

HELP = "policy call latency: K samples batched vs one at a time; depth-collision check"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--samples", type=int, default=16, help="K trajectories per call")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (the project's target: 2 cores)")
    parser.add_argument("--checkpoint", default=None, help="policy checkpoint (default: the shipped one)")


def _network(path: str | None):
    from mgnav.errors import CheckpointError
    from mgnav.policy import NavDPNetwork, PolicyConfig
    from mgnav.policy.navpolicy import DEFAULT_CHECKPOINT, load_network

    try:
        return load_network(path or DEFAULT_CHECKPOINT), "shipped weights"
    except CheckpointError:
        torch.manual_seed(0)
        return NavDPNetwork(PolicyConfig()), "random init (no checkpoint)"


def _geometry():
    from mgnav.errors import CheckpointError
    from mgnav.policy.geometry import GeometryModel, load_geometry

    try:
        return load_geometry().eval(), "shipped geometry"
    except CheckpointError:
        torch.manual_seed(0)
        return GeometryModel().eval(), "random-init geometry"


def run(args: argparse.Namespace) -> int:
    torch.set_num_threads(args.threads)
    k = args.samples
    from mgnav.policy.navpolicy import NavPolicy

    network, note = _network(args.checkpoint)
    geometry, geo_note = _geometry()
    note = f"{note}, {geo_note}"
    ours = NavPolicy(network, geometry=geometry, samples=k, batch_samples=True)
    base = NavPolicy(network, geometry=geometry, samples=k, batch_samples=False)
    in_torch = NavPolicy(network, geometry=geometry, samples=k, runtime="torch")
    h, w = ours.config.obs_size
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    goal_rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 5.0, (h, w, 1)).astype(np.float32)
    goal = np.array([2.0, 0.5], np.float32)
    repeat = 3 if args.quick else 10
    rows = []
    for mode, call in (
        ("pointgoal", lambda p: p.pointgoal(rgb, depth, goal)),
        ("imagegoal", lambda p: p.imagegoal(rgb, depth, goal_rgb)),
    ):
        call(ours), call(base), call(in_torch)  # warm-up (the first call builds the onnx graphs of its shapes)
        t_ours = best_of(lambda: call(ours), repeat=repeat)
        t_base = best_of(lambda: call(base), repeat=max(2, repeat // 3))
        t_torch = best_of(lambda: call(in_torch), repeat=repeat)
        size = f"K={k}, W={ours.config.horizon}, {h}x{w}"
        rows.append(Row(f"policy {mode} call", size, t_ours, f"same network, K samples one at a time", t_base,
                        target="<= 50 ms on 2 cores", note=note))
        rows.append(Row(f"policy {mode} call, ONNX Runtime", size, t_ours, "the same batched call in PyTorch "
                        "(runtime='torch')", t_torch, note="sampling loop, critic and geometry tokens"))

    from mgnav.policy.critic import check_trajectories, check_trajectories_numpy, depth_to_points, robot_to_local_xyz

    points = depth_to_points(depth)
    trajs = robot_to_local_xyz(ours.pointgoal(rgb, depth, goal).samples)
    from mgnav import _core

    has_core = hasattr(_core, "check_trajectories_points")
    rows.append(Row("depth collision check", f"{len(points)} points, {k}x{trajs.shape[1]} waypoints",
                    best_of(lambda: check_trajectories(points, trajs, DEFAULT.radius), repeat=repeat),
                    "numpy brute force", best_of(lambda: check_trajectories_numpy(points, trajs, DEFAULT.radius), repeat=repeat),
                    note="mgnav._core" if has_core else "core query absent: numpy used for both"))
    print(report(rows, as_json=args.json))
    return 0
