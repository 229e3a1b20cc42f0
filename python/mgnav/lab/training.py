"""What the `mgnav train ...` commands share: the run-folder arguments, the training / held-out scene split, the
learning-rate schedule, and writing and resuming checkpoints."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from mgnav.errors import CheckpointError, ConfigError

TRAIN_SEEDS_MAX = 999  # docs/interfaces.md: training scenes 0..999, evaluation scenes from 1000


def add_run_arguments(parser: argparse.ArgumentParser, settings: Any, *, out: str, data: str, train_seeds: str,
                      eval_seeds: str, threads: int, shipped_dir: Path) -> None:
    """The arguments of a resumable run folder: `--out` (holding `data`, the checkpoint, metrics and model), the
    scene split, `settings`' steps / batch size / learning rate / seed as defaults, threads, checkpointing,
    `--restart` and `--ship` (into `shipped_dir`)."""
    parser.add_argument("--out", default=out, help=f"run folder: {data}, checkpoint, metrics, model")
    parser.add_argument("--train-seeds", default=train_seeds,
                        help=f"training scene seeds, within 0-{TRAIN_SEEDS_MAX} (default {train_seeds})")
    parser.add_argument("--eval-seeds", default=eval_seeds, help=f"held-out evaluation scene seeds, >= {TRAIN_SEEDS_MAX + 1}")
    parser.add_argument("--steps", type=int, default=settings.steps)
    parser.add_argument("--batch-size", type=int, default=settings.batch_size)
    parser.add_argument("--lr", type=float, default=settings.lr)
    parser.add_argument("--seed", type=int, default=settings.seed)
    parser.add_argument("--threads", type=int, default=threads, help=f"torch CPU threads (default {threads}; 1 is fastest on a shared box)")
    parser.add_argument("--checkpoint-every", type=int, default=200)
    parser.add_argument("--restart", action="store_true", help="ignore an existing checkpoint in --out")
    parser.add_argument("--ship", action="store_true", help=f"also write the model and CARD.md into {shipped_dir}")


def warmup_cosine_lr(step: int, lr: float, warmup: int, steps: int, floor: float) -> float:
    """Linear warm-up over `warmup` steps, then a cosine decay to `floor` x `lr` at `steps`."""
    if step < warmup:
        return lr * (step + 1) / warmup
    t = (step - warmup) / max(1, steps - warmup)
    return lr * (floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * min(1.0, t))))


def check_seed_split(train: list[int], held_out: list[int]) -> None:
    """Training seeds must be training scenes and held-out seeds evaluation scenes."""
    if not train or max(train) > TRAIN_SEEDS_MAX:
        raise ConfigError(f"--train-seeds must lie within 0-{TRAIN_SEEDS_MAX} (training scenes); got up to {max(train, default=None)}")
    if not held_out or min(held_out) <= TRAIN_SEEDS_MAX:
        raise ConfigError(f"--eval-seeds must be >= {TRAIN_SEEDS_MAX + 1} (evaluation scenes); got from {min(held_out, default=None)}")


def load_checkpoint(path: Path, signature: dict) -> dict:
    """A training checkpoint's state, refused when it was written by a run with another `signature`."""
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a foreign or damaged file
        raise CheckpointError(f"cannot read training checkpoint {str(path)!r}: {exc}; use --restart") from exc
    if state.get("signature") != signature:
        raise CheckpointError(
            f"training checkpoint {str(path)!r} belongs to another run ({state.get('signature')}); "
            f"this run is {signature}; use another --out or --restart"
        )
    return state


def save_checkpoint(path: Path, model, optimizer, step: int, elapsed_s: float, signature: dict, rng) -> None:
    """Model, optimizer, progress and both random generators, written atomically (a kill never leaves half)."""
    import torch

    from mgnav.io_utils import atomic_write

    state = {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step, "elapsed_s": elapsed_s,
             "signature": signature, "numpy_rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state()}
    atomic_write(path, lambda p: torch.save(state, p))


def resume(path: Path, signature: dict, model, optimizer, rng, restart: bool = False) -> tuple[int, float]:
    """Loads the checkpoint at `path` into `model`, `optimizer` and `rng` unless it is missing or `restart`;
    returns (step, elapsed seconds) to continue from, (0, 0.0) for a fresh start."""
    import torch

    if restart or not path.is_file():
        return 0, 0.0
    state = load_checkpoint(path, signature)
    model.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    rng.bit_generator.state = state["numpy_rng"]
    if "torch_rng" in state:  # depth checkpoints written before this key existed lack it
        torch.set_rng_state(state["torch_rng"])
    step = int(state["step"])
    print(f"resuming from step {step}")
    return step, float(state["elapsed_s"])
