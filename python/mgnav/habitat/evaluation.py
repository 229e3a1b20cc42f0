"""`mgnav eval --simulator habitat`: a scene prepared on habitat-sim the way `mgnav.scene_setup` prepares a
built-in one (tour -> memory -> episodes, each cached), with the `HabitatEnv` its episodes run in.

Which scene: an `--episodes-file` in habitat-lab's layout names each episode's scene asset (HM3D
`hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb`, MP3D, or an exported `.../mgnav_01000.scene_instance.json`),
mapped to the run's scene seeds by `mgnav.habitat.datasets.scene_seed_of` (exported names, or `--scene-map`);
without one, scene seed 1000 is the handle `mgnav_01000` of the `--scene-dataset` (a dataset written by
`mgnav export habitat`). The tour is walked on the navmesh with the sim's own actions (`HabitatEnv.record_tour`)
and rendered with the built-in robot's camera (what the memory's encoder was trained on); the episodes run with
the run's embodiment. Episodes without a file are the built-in generator's, on the built-in scene the exported
one reproduces (the same cache entries as `--simulator builtin`, so both simulators run the same episodes).

Cache entries (beside the built-in ones): `tours/habitat-<scene>-<digest>-v<TOUR_VERSION>/`,
`memory/habitat-<scene>-<digest>/<encoder>-<segmenter>-d<d>-r<r>/`; the digest names the scene asset, its
dataset, the tour camera and the tour's waypoint count.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mgnav.embodiment import DEFAULT
from mgnav.errors import ConfigError
from mgnav.scene_setup import DEFAULT_RESOLUTION, PreparedScene, SceneSetup, scene_id


TOUR_SEED = 0  # the tour's waypoints are the scene's, not the run's: runs of any --seed share one memory


@dataclass(frozen=True)
class SceneRef:
    """What the evaluation reads of a prepared scene's `scene` (`seed`, `scene_id`)."""

    seed: int
    scene_id: str


class HabitatWorld:
    """The prepared scene's `world` for the evaluation: the sim is the world (no inserted obstacles)."""

    def __init__(self, env: Any, seed: int) -> None:
        self.env = env
        self.scene = SceneRef(seed, scene_id(seed))
        self.embodiment = env.embodiment
        self.obstacles: list = []

    @property
    def instance_categories(self):
        return self.env.instance_categories

    def clear_obstacles(self) -> None:
        pass

    def close(self) -> None:
        self.env.close()


@dataclass
class HabitatPreparedScene(PreparedScene):
    """A `PreparedScene` on habitat-sim: `make_env` hands the episode loop the scene's `HabitatEnv`."""

    env: Any = field(default=None, repr=False)

    def world_for(self, embodiment) -> Any:
        return self.world  # habitat-sim renders the robot's own sensors already

    def make_env(self, config) -> Any:
        return self.env

    @property
    def tour(self):
        from mgnav.sim import Tour

        if self._tour is None:
            self._tour = Tour.load(self.tour_dir)
        return self._tour


def check_habitat_run(scene_dataset: str | None, episodes_file: str | None) -> None:
    """What `mgnav eval --simulator habitat` checks before it makes a results folder: habitat-sim imports (else
    one line naming the install), and the scenes can be found."""
    from mgnav.habitat import require

    try:
        require("habitat_sim")
    except ImportError as exc:
        raise ConfigError(f"--simulator habitat: {exc}") from None
    if scene_dataset and not Path(scene_dataset).is_file():
        raise ConfigError(f"--scene-dataset {scene_dataset!r} is not a file (a habitat-sim scene_dataset_config.json)")
    if not scene_dataset and not episodes_file:
        raise ConfigError("--simulator habitat needs --scene-dataset (scenes by handle, e.g. a `mgnav export habitat` "
                          "folder's mgnav.scene_dataset_config.json) or an --episodes-file naming scene assets")


def habitat_scene(seed: int, config) -> tuple[str, str]:
    """(scene_id, scene dataset config) habitat-sim loads for scene seed `seed` of the run `config`."""
    dataset = config.scene_dataset or "default"
    if config.episodes_file:
        from mgnav.habitat.datasets import habitat_scene_paths

        paths = habitat_scene_paths(config.episodes_file, config.scene_map or None)
        if seed in paths:
            return resolve_scene_path(paths[seed]), dataset
    if config.scene_dataset is None:
        raise ConfigError(f"--simulator habitat: scene {scene_id(seed)} is a scene handle, and handles need --scene-dataset "
                          f"(the scene_dataset_config.json of `mgnav export habitat {seed} --out DIR`)")
    return scene_id(seed), dataset


def resolve_scene_path(path: str) -> str:
    """An episode file's scene path as habitat-lab resolves it: relative to `data/scene_datasets/` (its
    default scenes_dir) unless it exists as given or already starts there."""
    from mgnav.habitat.datasets import SCENES_PREFIX

    if os.path.isabs(path) or path.startswith(SCENES_PREFIX) or os.path.exists(path):
        return path
    prefixed = SCENES_PREFIX + path
    return prefixed if os.path.exists(prefixed) else path


def _digest(*parts: Any) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:10]


def prepare_habitat_scene(seed: int, setup: SceneSetup, config, *, encoder: Any, cache: str | os.PathLike) -> HabitatPreparedScene:
    """Scene `seed` on habitat-sim: its env, tour, memory and episodes (from the cache, or made there)."""
    from mgnav.habitat.env import HabitatEnv
    from mgnav.perception import make_segmenter
    from mgnav.sim.tour import TOUR_VERSION

    cache = Path(cache)
    if config.obstacles:
        raise ConfigError("--obstacles inserts objects into the built-in world; habitat-sim scenes take none (use 0)")
    sid, dataset = habitat_scene(seed, config)
    tour_robot = setup.tour_robot or DEFAULT
    env = HabitatEnv(sid, dataset, embodiment=config.robot, task=config.task, max_steps=config.max_steps,
                     tour_embodiment=tour_robot, scene_seed=seed, seed=config.seed)
    try:
        world = HabitatWorld(env, seed)
        segmenter = make_segmenter(setup.segmenter, categories=env.instance_categories, seed=seed)
        name = os.path.basename(sid).split(".", 1)[0]
        key = f"habitat-{name}-{_digest(sid, dataset, tour_robot.to_dict(), config.tour_points)}"
        tours = cache / "tours" / f"{key}-v{TOUR_VERSION}"
        memory, memory_dir, tour = None, None, None
        if setup.memory:
            if isinstance(encoder, str):
                from mgnav.perception import load_encoder

                encoder = load_encoder(encoder)
            mem_name = f"{encoder.name}-{setup.segmenter}-d{setup.spacing:g}-r{setup.radius:g}".replace("/", "_")
            memory_dir = cache / "memory" / key / mem_name
            memory, tour = _memory(env, tours, memory_dir, encoder, segmenter, setup, cache, config.tour_points)
        episodes = _episodes(seed, setup, config, cache)
    except BaseException:
        env.close()
        raise
    return HabitatPreparedScene(world=world, segmenter=segmenter, memory=memory, episodes=episodes, setup=setup,
                                cache=cache, tour_dir=tours, memory_dir=memory_dir, _tour=tour, env=env)


def _memory(env, tour_dir: Path, memory_dir: Path, encoder, segmenter, setup: SceneSetup, cache: Path, points: int):
    from mgnav.memory import GRAPH_FILE, SceneMemory, build_memory
    from mgnav.sim import Tour
    from mgnav.smg import SmgConfig

    if (memory_dir / GRAPH_FILE).exists():
        return SceneMemory.load(memory_dir), None
    tour = Tour.load(tour_dir) if (tour_dir / "meta.json").exists() else env.record_tour(tour_dir, points=points, seed=TOUR_SEED)
    memory = build_memory(tour, encoder, segmenter, SmgConfig(spacing=setup.spacing, radius=setup.radius),
                          cache_dir=cache / "embeddings", metadata={"scene_id": env.scene_id, "simulator": "habitat"})
    memory.save(memory_dir)
    return memory, tour


def _episodes(seed: int, setup: SceneSetup, config, cache: Path) -> list:
    """The episode file's episodes of this scene, else the built-in generator's (the built-in flow's cache)."""
    from mgnav.sim import generate_episodes, load_episodes, save_episodes

    sid = scene_id(seed)
    if config.episodes_file:
        from mgnav.habitat.datasets import load_episode_file

        return [e for e in load_episode_file(config.episodes_file, config.scene_map or None) if e.scene_id == sid]
    if setup.episodes == 0:
        return []
    px = "" if setup.resolution == DEFAULT_RESOLUTION else f"-px{setup.resolution}"
    path = cache / "episodes" / f"{setup.task}-{sid}{px}-seed{setup.episode_seed}-n{setup.episodes}.json"
    if path.exists():
        return load_episodes(path)
    from mgnav.sim import World, generate_scene

    with World(generate_scene(seed), resolution=setup.resolution) as world:
        episodes = generate_episodes(setup.task, [world], setup.episodes, seed=setup.episode_seed, progress=False)
    save_episodes(path, episodes)
    return episodes


__all__ = ["check_habitat_run", "HabitatPreparedScene", "HabitatWorld", "habitat_scene", "prepare_habitat_scene"]
