"""Scene seed ranges as users type them: "1000-1009", "3", "1,4,7" or a mix ("0-2,9")."""

from __future__ import annotations

from mgnav.errors import ConfigError

TRAIN_SEEDS = range(0, 1000)
EVAL_SEED_START = 1000
MAX_SEED = 2**31 - 1  # scene generators seed numpy with it
MAX_SEEDS = 100_000  # scenes in one list: checked before the list is made, so a typo cannot fill the memory


def parse_seeds(text: str) -> list[int]:
    seeds: list[int] = []
    for chunk in str(text).split(","):
        chunk = chunk.strip()
        try:
            lo, hi = (int(v) for v in chunk.split("-", 1)) if "-" in chunk else (int(chunk),) * 2
        except ValueError:
            lo = hi = -1
        if hi < lo or lo < 0:
            raise ConfigError(f"bad scene seed range {text!r}; expected e.g. '1000-1009', '3' or '1,4,7'")
        if hi > MAX_SEED or hi - lo + 1 + len(seeds) > MAX_SEEDS:
            raise ConfigError(f"scene seeds {chunk!r} are too many or too large: seeds go up to {MAX_SEED} and one "
                              f"list holds at most {MAX_SEEDS} seeds")
        seeds += range(lo, hi + 1)
    if not seeds:
        raise ConfigError(f"scene seeds {text!r} must be non-negative integers")
    return list(dict.fromkeys(seeds))


def split_of(seed: int) -> str:
    """'train' for seeds 0..999, 'eval' from 1000 on (the two never mix)."""
    return "train" if seed < EVAL_SEED_START else "eval"
