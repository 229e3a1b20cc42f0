"""Scene seed ranges as users type them: "1000-1009", "3", "1,4,7" or a mix ("0-2,9")."""

from __future__ import annotations

from mgnav.errors import ConfigError

TRAIN_SEEDS = range(0, 1000)
EVAL_SEED_START = 1000


def parse_seeds(text: str) -> list[int]:
    seeds: list[int] = []
    for chunk in str(text).split(","):
        chunk = chunk.strip()
        try:
            if "-" in chunk:
                lo, hi = (int(v) for v in chunk.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds += range(lo, hi + 1)
            else:
                seeds.append(int(chunk))
        except ValueError:
            raise ConfigError(f"bad scene seed range {text!r}; expected e.g. '1000-1009', '3' or '1,4,7'") from None
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"scene seeds {text!r} must be non-negative integers")
    return list(dict.fromkeys(seeds))


def split_of(seed: int) -> str:
    """'train' for seeds 0..999, 'eval' from 1000 on (the two never mix)."""
    return "train" if seed < EVAL_SEED_START else "eval"
