"""Scene set-up: for a scene (a built-in seed or a hand-made `Scene`), its world, its tour, its memory and its
episodes, each built once and cached on disk under keys that name everything that changes it.

    from mgnav.scene_setup import prepare_scene

    with prepare_scene(1000, task="imagenav", episodes=3, encoder="classical") as prepared:
        prepared.memory.graph.num_nodes, prepared.episodes[0], prepared.world.render(...)

`mgnav eval`, `mgnav demo` and the examples set scenes up through this module, so they all read and write the
same cache (default `~/.cache/mgnav`, or `$MGNAV_CACHE`):

    tours/<scene>-v<TOUR_VERSION>/                        the recorded tour (`mgnav.sim.record_tour`)
    embeddings/                                           tour embeddings per encoder and segmenter
    memory/<scene>/<encoder>-<segmenter>-d<d>-r<r>/       graph.smg + keyframes.npz (`mgnav.memory`)
    episodes/<task>-<scene>-seed<s>-n<count>.json         generated episodes, Habitat layout

`<scene>` is `mgnav_01000` for seed 1000; a hand-made scene adds a digest of its contents to its name, so two
scenes of one name never share entries. A resolution other than the default 128 px adds `-px<N>` to the tour,
memory and episode keys (the default keys are those `mgnav eval` has always used). Tours and memories made
with the Rust rasterizer (the default renderer) add `-rust`; the unsuffixed keys hold TinyRenderer's
(`renderer="pybullet"`), which made every cache entry written before the rasterizer existed. A tour recorded by
another robot (`tour_robot`) adds `-<robot name>-<digest of its numbers>` to the tour and memory keys. Episodes
are places and goals, not images: both renderers and every robot share them. Writers publish atomically, so
many processes may prepare the same scene at once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zlib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from mgnav.embodiment import DEFAULT
from mgnav.errors import ConfigError

DEFAULT_RESOLUTION = DEFAULT.depth_width  # the built-in robot's camera


def default_cache() -> Path:
    """The cache of tours, embeddings, memories and episodes: `$MGNAV_CACHE`, else `~/.cache/mgnav`."""
    return Path(os.environ.get("MGNAV_CACHE", Path.home() / ".cache" / "mgnav"))


def scene_id(seed: int) -> str:
    """The simulator's id of a generated scene (`Scene.name`), known without generating it."""
    return f"mgnav_{seed:05d}"


@dataclass(frozen=True)
class SceneSetup:
    """Everything but the encoder that decides what a prepared scene holds."""

    task: str = "instance-imagenav"
    episodes: int = 0  # episodes generated for the scene (0: none); ignored with `episodes_file`
    episode_seed: int = 0  # seed of episode sampling
    episodes_file: str | None = None  # a Habitat-layout file: its episodes of this scene instead of generated ones
    resolution: int = DEFAULT_RESOLUTION  # camera side in pixels (tour, episodes and the world the agent sees)
    segmenter: str = "gt"  # spec of `mgnav.perception.make_segmenter`
    spacing: float = 1.0  # SMG node spacing d (m)
    radius: float = 0.5  # SMG region radius r (m)
    memory: bool = True  # False: no tour and no memory (the policy-only row needs none)
    renderer: str = "rust"  # "rust" (the rasterizer) or "pybullet" (TinyRenderer, the reference)
    # the robot whose camera records the tour (a mgnav.embodiment.Embodiment); None: the built-in robot at
    # `resolution`. Episodes are generated for the built-in robot either way.
    tour_robot: Any = None

    def __post_init__(self) -> None:
        from mgnav.sim.episodes import TASKS

        if self.task not in TASKS:
            raise ConfigError(f"unknown task {self.task!r}; expected one of {', '.join(TASKS)}")
        if not isinstance(self.episodes, int) or self.episodes < 0:
            raise ConfigError(f"episodes must be a whole number >= 0, got {self.episodes!r}")
        if not isinstance(self.resolution, int) or self.resolution < 1:
            raise ConfigError(f"resolution must be a positive number of pixels, got {self.resolution!r}")
        from mgnav.sim.raster import RENDERERS

        if self.renderer not in RENDERERS:
            raise ConfigError(f"renderer must be {' or '.join(map(repr, RENDERERS))}, got {self.renderer!r}")
        if not isinstance(self.segmenter, str) or not self.segmenter:
            raise ConfigError(f"segmenter must be a segmenter spec such as 'gt', got {self.segmenter!r}")
        if self.tour_robot is not None:
            from mgnav.embodiment import Embodiment

            if not isinstance(self.tour_robot, Embodiment):
                raise ConfigError(f"tour_robot must be a mgnav.embodiment.Embodiment or None, got {self.tour_robot!r}")
            if self.resolution != DEFAULT_RESOLUTION:
                raise ConfigError("resolution is the built-in robot's camera side; a tour_robot brings its own camera")


@dataclass
class PreparedScene:
    """A scene ready to run episodes on. `close()` (or a `with` block) frees the world's renderer."""

    world: Any  # mgnav.sim.World
    segmenter: Any  # what perceives objects in this world's views (None for the spec "none")
    memory: Any  # mgnav.memory.SceneMemory, or None when the set-up asked for none
    episodes: list  # mgnav.sim.Episode, in file order
    setup: SceneSetup
    cache: Path
    tour_dir: Path
    memory_dir: Path | None
    _tour: Any = field(default=None, repr=False)
    _robot_worlds: dict = field(default_factory=dict, repr=False)

    def world_for(self, embodiment) -> Any:
        """The world the agent of robot `embodiment` sees: this scene rendered with its camera and moved with its
        body and actions (the tour, memory and episodes stay the set-up's). The set-up's own world for the
        built-in robot."""
        if embodiment == self.world.embodiment:
            return self.world
        if embodiment not in self._robot_worlds:
            from mgnav.sim import World

            for old in self._robot_worlds.values():  # one at a time: worlds hold a renderer each
                old.close()
            self._robot_worlds = {embodiment: World(self.scene, embodiment=embodiment, renderer=self.world.renderer_name)}
        return self._robot_worlds[embodiment]

    @property
    def scene(self):
        return self.world.scene

    @property
    def tour(self):
        """The scene's tour: read from the cache, recorded there first when missing (a cached memory does not
        need it, so it is only read when asked for)."""
        if self._tour is None:
            from mgnav.sim import Tour

            self._tour = (Tour.load(self.tour_dir) if (self.tour_dir / "meta.json").exists()
                          else _record(self.world, self.tour_dir, self.setup.tour_robot))
        return self._tour

    @cached_property
    def localizer(self):
        """The agent's scan-map localizer of this memory (built once per scene; None without a usable map)."""
        from mgnav.scan_match import ScanLocalizer

        return ScanLocalizer.for_memory(self.memory)

    @property
    def memory_key(self) -> str | None:
        """The memory folder relative to the cache (what results records name), None without a memory."""
        if self.memory is None or self.memory_dir is None:
            return None
        return str(self.memory_dir.relative_to(self.cache))

    def close(self) -> None:
        for world in self._robot_worlds.values():
            world.close()
        self._robot_worlds = {}
        self.world.close()

    def __enter__(self) -> PreparedScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def prepare_scene(
    scene,
    setup: SceneSetup | None = None,
    *,
    encoder="compact",
    cache: str | os.PathLike | None = None,
    **settings: Any,
) -> PreparedScene:
    """The world, memory and episodes of `scene` (a seed or a `mgnav.sim.Scene`), from the cache or built there.

    `setup` holds the settings (a default `SceneSetup` when None); keyword `settings` override its fields.
    `encoder` is an encoder spec (`mgnav.perception.load_encoder`) or a loaded encoder (callers that prepare
    many scenes load it once); a spec is only loaded when the set-up asks for a memory. `cache` defaults to
    `default_cache()`.
    """
    from mgnav.sim import Scene, World, generate_scene

    setup = setup or SceneSetup()
    if settings:
        unknown = sorted(set(settings) - {f.name for f in dataclasses.fields(SceneSetup)})
        if unknown:
            raise ConfigError(f"unknown scene setting(s) {', '.join(unknown)}; expected fields of SceneSetup")
        setup = dataclasses.replace(setup, **settings)
    if isinstance(scene, bool) or not isinstance(scene, (int, Scene)):
        raise ConfigError(f"scene must be a scene seed (int) or a mgnav.sim.Scene, got {scene!r}")
    if isinstance(scene, int):
        if scene < 0:
            raise ConfigError(f"scene seed must be >= 0, got {scene}")
        scene = generate_scene(scene)
    cache = Path(cache) if cache is not None else default_cache()
    if setup.memory and isinstance(encoder, str):
        from mgnav.perception import load_encoder

        encoder = load_encoder(encoder)
    key = _scene_key(scene)
    px = "" if setup.resolution == DEFAULT_RESOLUTION else f"-px{setup.resolution}"
    rs = renderer_suffix(setup.renderer) + tour_robot_suffix(setup.tour_robot)
    tours = cache / "tours" / f"{key}{px}{rs}-v{_tour_version()}"

    world = World(scene, resolution=setup.resolution, renderer=setup.renderer)
    try:
        from mgnav.perception import make_segmenter

        segmenter = make_segmenter(setup.segmenter, categories=world.instance_categories, seed=_stream_key(scene))
        memory, memory_dir, tour = None, None, None
        if setup.memory:
            name = f"{encoder.name}-{setup.segmenter}-d{setup.spacing:g}-r{setup.radius:g}".replace("/", "_")
            memory_dir = cache / "memory" / key / f"{name}{px}{rs}"
            memory, tour = _memory(world, tours, memory_dir, encoder, segmenter, setup, cache)
        episodes = _episodes(world, key + px, setup, cache)
    except BaseException:
        world.close()
        raise
    return PreparedScene(world=world, segmenter=segmenter, memory=memory, episodes=episodes, setup=setup,
                         cache=cache, tour_dir=tours, memory_dir=memory_dir, _tour=tour)


def renderer_suffix(renderer: str) -> str:
    """The part of tour and memory keys that names the renderer (none for TinyRenderer's, the older entries)."""
    return "" if renderer == "pybullet" else f"-{renderer}"


def tour_robot_suffix(robot) -> str:
    """The part of tour and memory keys that names the robot recording the tour (none for the built-in one)."""
    if robot is None or robot == DEFAULT:
        return ""
    name = "".join(c if c.isalnum() or c in "-_." else "_" for c in robot.name)
    return f"-{name}-{_digest(robot.to_dict(), 8)}"


def tour_dir(cache: str | os.PathLike, seed: int, renderer: str = "rust") -> Path:
    """Where the tour of built-in scene `seed` (at the default resolution, made with `renderer`) is cached."""
    return Path(cache) / "tours" / f"{scene_id(seed)}{renderer_suffix(renderer)}-v{_tour_version()}"


def _tour_version() -> int:
    from mgnav.sim.tour import TOUR_VERSION

    return TOUR_VERSION


def _scene_key(scene) -> str:
    """A generated scene is named by its seed; a hand-made one also by its contents (names are not unique)."""
    if scene.seed >= 0 and scene.scene_id == scene_id(scene.seed):
        return scene.scene_id
    return f"{scene.scene_id}-{_digest(scene.to_dict(), 12)}".replace("/", "_")


def _digest(data: dict, length: int) -> str:
    """The first `length` hex digits of the SHA-256 of `data` as sorted JSON: a cache key of its contents."""
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:length]


def _stream_key(scene) -> int:
    # hand-made scenes have seed -1: their name seeds the segmenter's noise, as it seeds their episodes
    return scene.seed if scene.seed >= 0 else zlib.crc32(scene.scene_id.encode())


def _memory(world, tour_dir: Path, memory_dir: Path, encoder, segmenter, setup: SceneSetup, cache: Path):
    """(memory, tour or None): the cached memory, else one built from the cached (or a new) tour and saved."""
    from mgnav.memory import GRAPH_FILE, SceneMemory, build_memory
    from mgnav.sim import Tour
    from mgnav.smg import SmgConfig

    if (memory_dir / GRAPH_FILE).exists():
        return SceneMemory.load(memory_dir), None
    tour = Tour.load(tour_dir) if (tour_dir / "meta.json").exists() else _record(world, tour_dir, setup.tour_robot)
    memory = build_memory(tour, encoder, segmenter, SmgConfig(spacing=setup.spacing, radius=setup.radius),
                          cache_dir=cache / "embeddings", metadata={"scene_id": world.scene.scene_id})
    memory.save(memory_dir)
    return memory, tour


def _record(world, tour_dir: Path, robot):
    """The tour recorded into `tour_dir` by `robot` (None: by `world`'s own robot) walking `world`'s scene."""
    from mgnav.sim import World, record_tour

    if robot is None or robot == world.embodiment:
        return record_tour(world, tour_dir, progress=False)
    with World(world.scene, embodiment=robot, renderer=world.renderer_name) as recorder:
        return record_tour(recorder, tour_dir, progress=False)


def _episodes(world, key: str, setup: SceneSetup, cache: Path) -> list:
    """The scene's episodes: those of `episodes_file`, else `episodes` generated from fixed seeds and cached."""
    from mgnav.sim import generate_episodes, load_episodes, save_episodes

    if setup.episodes_file:
        from mgnav.habitat.datasets import load_episode_file  # the project's layout or habitat-lab's

        return [e for e in load_episode_file(setup.episodes_file) if e.scene_id == world.scene.scene_id]
    if setup.episodes == 0:
        return []
    path = cache / "episodes" / f"{setup.task}-{key}-seed{setup.episode_seed}-n{setup.episodes}.json"
    if path.exists():
        return load_episodes(path)
    episodes = generate_episodes(setup.task, [world], setup.episodes, seed=setup.episode_seed, progress=False)
    save_episodes(path, episodes)
    return episodes
