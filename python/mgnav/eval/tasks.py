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
    episode_id: str | None = None  # the id an --episodes-file gives this episode (its record's key)

    @property
    def key(self) -> tuple[str, str]:
        return (scene_id(self.scene_seed), self.episode_id or episode_id(self.episode_index))


def plan_tasks(config: EvalConfig) -> list[EpisodeTask]:
    """`config.episodes` episodes spread evenly over the scenes (the first scenes take the remainder)."""
    seeds = list(config.scene_seeds)
    per, extra = divmod(config.episodes, len(seeds))
    tasks = []
    file_ids = _file_episode_ids(config)
    for i, seed in enumerate(seeds):
        ids = file_ids.get(seed, [])
        tasks += [EpisodeTask(seed, k, ids[k] if k < len(ids) else None) for k in range(per + (1 if i < extra else 0))]
    return tasks


def _file_episode_ids(config: EvalConfig) -> dict[int, list[str]]:
    """Scene seed -> the ids of its episodes in --episodes-file, in the order the worker indexes them."""
    if not config.episodes_file:
        return {}
    from mgnav.habitat.datasets import load_episode_file  # the project's layout or habitat-lab's

    by_scene: dict[str, list[str]] = {}
    for e in load_episode_file(config.episodes_file, config.scene_map or None):
        by_scene.setdefault(e.scene_id, []).append(e.episode_id)
    return {seed: by_scene.get(scene_id(seed), []) for seed in config.scene_seeds}


def episodes_per_scene(config: EvalConfig, seed: int) -> int:
    """How many episodes the plan runs on scene `seed` (the count its episodes are generated and cached for)."""
    return sum(1 for t in plan_tasks(config) if t.scene_seed == seed)
