"""What the `mgnav train ...` commands share: the training / held-out scene split and resuming a checkpoint."""

from __future__ import annotations

from pathlib import Path

from mgnav.errors import CheckpointError, ConfigError

TRAIN_SEEDS_MAX = 999  # docs/interfaces.md: training scenes 0..999, evaluation scenes from 1000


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
