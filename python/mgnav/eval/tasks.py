"""What an evaluation runs: its episodes as (scene seed, index) tasks, spread over the scenes, each with the key
its record is stored under in the results folder."""

from __future__ import annotations

from dataclasses import dataclass

from mgnav.eval.config import EvalConfig
from mgnav.scene_setup import scene_id


def episode_id(index: int) -> str:
    return str(index)


@dataclass(frozen=True)
class EpisodeTask:
    scene_seed: int
    episode_index: int

    @property
    def key(self) -> tuple[str, str]:
        return (scene_id(self.scene_seed), episode_id(self.episode_index))


def plan_tasks(config: EvalConfig) -> list[EpisodeTask]:
    """`config.episodes` episodes spread evenly over the scenes (the first scenes take the remainder)."""
    seeds = list(config.scene_seeds)
    per, extra = divmod(config.episodes, len(seeds))
    tasks = []
    for i, seed in enumerate(seeds):
        tasks += [EpisodeTask(seed, k) for k in range(per + (1 if i < extra else 0))]
    return tasks


def episodes_per_scene(config: EvalConfig, seed: int) -> int:
    """How many episodes the plan runs on scene `seed` (the count its episodes are generated and cached for)."""
    return sum(1 for t in plan_tasks(config) if t.scene_seed == seed)
