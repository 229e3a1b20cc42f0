"""Episode files in habitat-lab's own dataset layouts, both ways (pure Python: habitat is never imported).

habitat-lab 0.3 reads ImageNav episodes with its PointNav-v1 dataset (`PointNavDatasetV1`: every episode a
`NavigationEpisode`, every goal a `NavigationGoal` of `position` and `radius`) and InstanceImageNav episodes
with `InstanceImageNavDatasetV1`: a top-level `goals` dict keyed ``"<scene basename without .glb/.basis>_<goal
object id>"`` of `InstanceImageGoal` (an `ObjectGoal` with `view_points` of `ObjectViewLocation` and
`image_goals` of `InstanceImageParameters`), and episodes (`InstanceImageGoalNavEpisode`) whose `goals` are
empty in the file. Both build their attrs classes with ``cls(**dict)``, so an unknown key is a TypeError:
`HABITAT_SCHEMA` lists each class's fields (required ones first) and `check_habitat_dataset` checks a file's
dicts against it.

What the project adds goes where habitat allows free content, the episode's `info` dict (under
``info["mgnav"]``): the scene seed, the difficulty bin and, for ImageNav, the goal camera. habitat renders an
ImageNav goal at the goal position with a yaw drawn from ``hash(episode_id)`` (salted per process for string
ids), so our goal camera is only ours; a habitat file without it gets a yaw drawn from a CRC of the episode id.

Differences of convention the converters handle: habitat writes `image_dimensions` (H, W), the project (W, H);
the project's `ImageGoal.object_coverage` is the fraction of the frame the object covers, which is habitat's
`frame_coverage`; object ids in habitat files are the exported scene's semantic ids (object id + 1: semantic
id 0 is the unlabelled stage); habitat `scene_id` is a scene asset path
(``data/scene_datasets/mgnav/scenes/mgnav_01000.scene_instance.json``) with its `scene_dataset_config`.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import re
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mgnav.embodiment import DEFAULT
from mgnav.errors import ConfigError, EpisodeError
from mgnav.sim.categories import CATEGORIES
from mgnav.sim.episodes import (
    Episode,
    Goal,
    ImageGoal,
    ViewPoint,
    difficulty_of,
    episodes_from_json,
    read_episode_json,
)

SCENE_DATASET = "mgnav"
SCENES_PREFIX = "data/scene_datasets/"  # habitat-lab's DEFAULT_SCENE_PATH_PREFIX, replaced by its scenes_dir
SCENE_DATASET_CONFIG = f"{SCENES_PREFIX}{SCENE_DATASET}/{SCENE_DATASET}.scene_dataset_config.json"
SEMANTIC_ID_OFFSET = 1  # semantic id = object id + 1; 0 is the stage (walls, floors), unlabelled
HABITAT_LAYOUTS = {"imagenav": "PointNav-v1", "instance-imagenav": "InstanceImageNav-v1"}

_NUM = (int, float)
_OPT = type(None)
# Fields of habitat-lab 0.3's attrs classes (habitat/core/dataset.py, tasks/nav/nav.py, tasks/nav/object_nav_task.py,
# tasks/nav/instance_image_nav_task.py, core/simulator.py): (required, optional), each name -> accepted types.
HABITAT_SCHEMA: dict[str, tuple[dict[str, tuple[type, ...]], dict[str, tuple[type, ...]]]] = {
    "NavigationEpisode": (
        {"episode_id": (str,), "scene_id": (str,), "start_position": (list,), "start_rotation": (list,), "goals": (list,)},
        {"scene_dataset_config": (str,), "additional_obj_config_paths": (list,), "info": (dict, _OPT),
         "start_room": (str, _OPT), "shortest_paths": (list, _OPT)},
    ),
    "InstanceImageGoalNavEpisode": (
        {"episode_id": (str,), "scene_id": (str,), "start_position": (list,), "start_rotation": (list,), "goals": (list,),
         "goal_object_id": (str, int), "goal_image_id": (int,)},
        {"scene_dataset_config": (str,), "additional_obj_config_paths": (list,), "info": (dict, _OPT),
         "start_room": (str, _OPT), "shortest_paths": (list, _OPT), "object_category": (str, _OPT)},
    ),
    "NavigationGoal": ({"position": (list,)}, {"radius": (*_NUM, _OPT)}),
    "InstanceImageGoal": (
        {"position": (list,), "object_id": (str, int), "image_goals": (list,)},
        {"radius": (*_NUM, _OPT), "object_name": (str, _OPT), "object_name_id": (int, _OPT), "object_category": (str, _OPT),
         "room_id": (str, _OPT), "room_name": (str, _OPT), "view_points": (list, _OPT), "object_surface_area": (*_NUM, _OPT)},
    ),
    "ObjectViewLocation": ({"agent_state": (dict,), "iou": (*_NUM, _OPT)}, {}),  # iou has no default: required
    "AgentState": ({"position": (list,)}, {"rotation": (list, _OPT)}),
    "InstanceImageParameters": (
        {"position": (list,), "rotation": (list,), "hfov": _NUM, "image_dimensions": (list,)},
        {"frame_coverage": (*_NUM, _OPT), "object_coverage": (*_NUM, _OPT)},
    ),
}
_TOP_LEVEL = {
    "PointNav-v1": ({"episodes"}, {"content_scenes_path"}),
    "InstanceImageNav-v1": ({"episodes", "goals"}, {"category_to_task_category_id", "category_to_scene_annotation_category_id"}),
}


# ---- schema -------------------------------------------------------------------------------------------------


def check_fields(d: Any, cls: str, where: str) -> None:
    """EpisodeError when `d` would not construct habitat-lab's attrs class `cls`: a missing required field, an
    unknown key, or a value of the wrong type."""
    required, optional = HABITAT_SCHEMA[cls]
    if not isinstance(d, dict):
        raise EpisodeError(f"{where}: a {cls} must be an object, got {type(d).__name__}")
    missing = sorted(set(required) - set(d))
    unknown = sorted(set(d) - set(required) - set(optional))
    if missing or unknown:
        raise EpisodeError(f"{where}: {cls} " + "; ".join(
            p for p in (f"lacks {', '.join(missing)}" if missing else "", f"has unknown keys {', '.join(unknown)}" if unknown else "") if p))
    for k, v in d.items():
        types = {**required, **optional}[k]
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise EpisodeError(f"{where}: {cls}.{k} is {type(v).__name__}, expected {' or '.join(t.__name__ for t in types)}")


def check_habitat_dataset(data: Any, layout: str, strict_top: bool = True) -> None:
    """Check a whole dataset dict (`layout` "PointNav-v1" or "InstanceImageNav-v1") against `HABITAT_SCHEMA`.
    habitat-lab ignores top-level keys it does not know; `strict_top=False` does too (reading others' files)."""
    if layout not in _TOP_LEVEL:
        raise EpisodeError(f"unknown habitat layout {layout!r}; expected one of {', '.join(_TOP_LEVEL)}")
    required, optional = _TOP_LEVEL[layout]
    if not isinstance(data, dict):
        raise EpisodeError(f"a {layout} dataset is an object, got {type(data).__name__}")
    if required - set(data) or (strict_top and set(data) - required - optional):
        raise EpisodeError(f"{layout} dataset keys {sorted(data)}; expected {sorted(required)} and optionally {sorted(optional)}")
    instance = layout == "InstanceImageNav-v1"
    for i, ep in enumerate(data["episodes"]):
        check_fields(ep, "InstanceImageGoalNavEpisode" if instance else "NavigationEpisode", f"episode {i}")
        _check_vec(ep["start_position"], 3, f"episode {i} start_position")
        _check_vec(ep["start_rotation"], 4, f"episode {i} start_rotation")
        if instance:
            if ep["goals"]:
                raise EpisodeError(f"episode {i}: InstanceImageNav episodes keep their goals in the top-level 'goals'")
            if _goal_key(ep["scene_id"], ep["goal_object_id"]) not in data["goals"]:
                raise EpisodeError(f"episode {i}: goal {_goal_key(ep['scene_id'], ep['goal_object_id'])!r} is not in 'goals'")
        else:
            for g in ep["goals"]:
                check_fields(g, "NavigationGoal", f"episode {i} goal")
                _check_vec(g["position"], 3, f"episode {i} goal position")
    if instance:
        for key, g in data["goals"].items():
            check_fields(g, "InstanceImageGoal", f"goal {key}")
            for v in g.get("view_points") or []:
                check_fields(v, "ObjectViewLocation", f"goal {key} view point")
                check_fields(v["agent_state"], "AgentState", f"goal {key} view point agent_state")
            for p in g["image_goals"]:
                check_fields(p, "InstanceImageParameters", f"goal {key} image goal")
                dims = p["image_dimensions"]
                if len(dims) != 2 or not all(isinstance(x, int) and x > 0 for x in dims):
                    raise EpisodeError(f"goal {key}: image_dimensions {dims} must be two positive integers (H, W)")


def _check_vec(v: Any, n: int, what: str) -> list[float]:
    if not isinstance(v, (list, tuple)) or len(v) != n or not all(isinstance(x, _NUM) and math.isfinite(x) for x in v):
        raise EpisodeError(f"{what} must be {n} finite numbers, got {v!r}")
    return [float(x) for x in v]


# ---- scene paths ---------------------------------------------------------------------------------------------


def scene_path(scene_id: str) -> str:
    """habitat `scene_id` of a built-in scene exported by `mgnav export habitat` (relative to habitat's data/)."""
    return f"{SCENES_PREFIX}{SCENE_DATASET}/scenes/{scene_id}.scene_instance.json"


def _goal_key(scene_id: str, object_id: Any) -> str:
    """`InstanceImageGoalNavEpisode.goal_key`: the scene's basename without .glb / .basis, then the object id."""
    sid = os.path.basename(scene_id)
    for ext in (".glb", ".basis"):
        sid = sid[: -len(ext)] if sid.endswith(ext) else sid
    return f"{sid}_{object_id}"


_BUILTIN = re.compile(r"^mgnav_(\d{5})(?:\.scene_instance\.json|\.glb)?$")


def scene_seed_of(habitat_scene_id: str, scene_map: Mapping[str, int] | None = None) -> int | None:
    """Seed of the built-in scene a habitat `scene_id` names (an exported scene's path, or a name in `scene_map`),
    or None for a scene the project does not have (HM3D, MP3D, Gibson...)."""
    base = os.path.basename(habitat_scene_id)
    if scene_map:
        for key in (habitat_scene_id, base, _scene_name(habitat_scene_id)):
            if key in scene_map:
                return int(scene_map[key])
    m = _BUILTIN.match(base)
    return int(m.group(1)) if m else None


def _scene_name(habitat_scene_id: str) -> str:
    """'TEEsavR23oF' of 'hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb' or of an MP3D '.../2azQ1b91cZZ.glb'."""
    base = os.path.basename(habitat_scene_id)
    return base.split(".", 1)[0]


# ---- ours -> habitat ------------------------------------------------------------------------------------------


def _info(ep: Episode, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    mg: dict[str, Any] = {"scene_seed": ep.scene_seed, "scene": ep.scene_id, **(extra or {})}
    return {"geodesic_distance": ep.geodesic_distance, "euclidean_distance": ep.euclidean_distance,
            "difficulty": ep.difficulty, "mgnav": mg}


def _episode_base(ep: Episode) -> dict[str, Any]:
    return {
        "episode_id": str(ep.episode_id), "scene_id": scene_path(ep.scene_id), "scene_dataset_config": SCENE_DATASET_CONFIG,
        "additional_obj_config_paths": [], "start_position": [float(v) for v in ep.start_position],
        "start_rotation": [float(v) for v in ep.start_rotation], "start_room": None, "shortest_paths": None,
    }


def to_habitat_imagenav(episodes: Sequence[Episode]) -> dict[str, Any]:
    """A PointNav-v1 dataset dict (habitat's ImageNav reads this layout) of our ImageNav episodes."""
    out = []
    for ep in episodes:
        _check_task(ep, "imagenav")
        ig = ep.image_goal
        goal_camera = {"position": ig.position, "rotation": ig.rotation, "hfov": ig.hfov,
                       "image_dimensions": [ig.image_dimensions[1], ig.image_dimensions[0]]}  # (H, W) as habitat
        out.append({**_episode_base(ep), "goals": [{"position": [float(v) for v in g.position], "radius": g.radius} for g in ep.goals],
                    "info": _info(ep, {"goal_camera": goal_camera})})
    data = {"episodes": out}
    check_habitat_dataset(data, "PointNav-v1")
    return data


def to_habitat_instance_imagenav(episodes: Sequence[Episode]) -> dict[str, Any]:
    """An InstanceImageNav-v1 dataset dict of our InstanceImageNav episodes: goals shared per (scene, object)."""
    goals: dict[str, dict[str, Any]] = {}
    out = []
    for ep in episodes:
        _check_task(ep, "instance-imagenav")
        g = ep.goal
        sid = scene_path(ep.scene_id)
        semantic_id = int(g.object_id) + SEMANTIC_ID_OFFSET  # type: ignore[arg-type]
        key = _goal_key(sid, semantic_id)
        params = [{"position": [float(v) for v in ig.position], "rotation": [float(v) for v in ig.rotation], "hfov": ig.hfov,
                   "image_dimensions": [int(ig.image_dimensions[1]), int(ig.image_dimensions[0])],
                   "frame_coverage": ig.object_coverage, "object_coverage": None} for ig in g.image_goals]
        goal = {
            "position": [float(v) for v in g.position], "radius": g.radius, "object_id": semantic_id,
            "object_name": f"{g.object_category}_{g.object_id}", "object_name_id": None, "object_category": g.object_category,
            "room_id": None, "room_name": None,
            "view_points": [{"agent_state": {"position": v.position, "rotation": v.rotation}, "iou": None} for v in g.view_points],
            "image_goals": params, "object_surface_area": None,
        }
        if key in goals and goals[key]["image_goals"] != params:
            # two episodes of one object with different goal cameras: keep one goal, index its image list
            known = goals[key]["image_goals"]
            for p in params:
                if p not in known:
                    known.append(p)
            image_id = known.index(params[ep.goal_image_id])
        else:
            goals.setdefault(key, goal)
            image_id = goals[key]["image_goals"].index(params[ep.goal_image_id])
        out.append({**_episode_base(ep), "goals": [], "info": _info(ep), "goal_object_id": semantic_id,
                    "goal_image_id": image_id, "object_category": g.object_category})
    data = {"episodes": out, "goals": goals,
            "category_to_task_category_id": {c: i for i, c in enumerate(CATEGORIES)},
            "category_to_scene_annotation_category_id": {c: i for i, c in enumerate(CATEGORIES)}}
    check_habitat_dataset(data, "InstanceImageNav-v1")
    return data


def to_habitat(episodes: Sequence[Episode]) -> tuple[str, dict[str, Any]]:
    """(layout, dataset dict) for one task's episodes."""
    tasks = {e.task for e in episodes}
    if len(tasks) != 1:
        raise EpisodeError(f"a habitat dataset holds one task's episodes, got {sorted(tasks) or 'none'}")
    task = tasks.pop()
    data = to_habitat_imagenav(episodes) if task == "imagenav" else to_habitat_instance_imagenav(episodes)
    return HABITAT_LAYOUTS[task], data


def save_habitat_episodes(path: str | os.PathLike[str], episodes: Sequence[Episode]) -> str:
    """Write habitat's layout (gzip for .gz, as habitat's .json.gz); returns the layout name."""
    from mgnav.io_utils import atomic_write_bytes

    layout, data = to_habitat(episodes)
    raw = json.dumps(data).encode()
    path = Path(path)
    atomic_write_bytes(path, gzip.compress(raw, mtime=0) if path.suffix == ".gz" else raw)
    return layout


def _check_task(ep: Episode, task: str) -> None:
    if ep.task != task:
        raise EpisodeError(f"episode {ep.episode_id} is a {ep.task} episode, not {task}")


# ---- habitat -> ours ------------------------------------------------------------------------------------------


def is_habitat_dataset(data: Any) -> bool:
    """A habitat-lab dataset (no project `version` / `task`, episodes without `scene_seed`)."""
    if not isinstance(data, dict) or "task" in data or not isinstance(data.get("episodes"), list):
        return False
    return not data["episodes"] or "scene_seed" not in data["episodes"][0]


def habitat_layout(data: dict[str, Any]) -> str:
    return "InstanceImageNav-v1" if isinstance(data.get("goals"), dict) else "PointNav-v1"


def from_habitat(data: Any, source: str = "habitat dataset", scene_map: Mapping[str, int] | None = None,
                 camera_height: float = DEFAULT.sensor_height, hfov: float = DEFAULT.rgb_hfov,
                 image_size: tuple[int, int] = (DEFAULT.rgb_width, DEFAULT.rgb_height)) -> list[Episode]:
    """Our episodes of a habitat-lab dataset dict: scenes mapped to built-in seeds (exported paths, or `scene_map`);
    EpisodeError naming every scene the project does not have. ImageNav episodes without our goal camera get
    one at the goal position, `camera_height` up, `hfov` and `image_size` (W, H): the built-in robot's."""
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise EpisodeError(f"{source} has no 'episodes' list")
    layout = habitat_layout(data)
    episodes = data["episodes"]
    seeds = {}
    missing: dict[str, str] = {}
    for ep in episodes:
        sid = ep.get("scene_id") if isinstance(ep, dict) else None
        if not isinstance(sid, str):
            raise EpisodeError(f"{source}: an episode has no scene_id string")
        seed = scene_seed_of(sid, scene_map)
        if seed is None:
            missing.setdefault(_scene_name(sid), sid)
        seeds[sid] = seed
    if missing:
        names = ", ".join(f"{k} ({v})" for k, v in list(missing.items())[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        raise EpisodeError(
            f"{source} uses {len(missing)} scene(s) the project does not have: {names}; mgnav eval runs on built-in scenes "
            f"(exported as {scene_path('mgnav_01000')}); run HM3D / MP3D episodes in habitat-sim (docs/habitat.md)")
    check_habitat_dataset(data, layout, strict_top=False)
    task = "instance-imagenav" if layout == "InstanceImageNav-v1" else "imagenav"
    out = []
    for d in episodes:
        seed = seeds[d["scene_id"]]
        assert seed is not None
        try:
            ep = (_instance_episode(d, data["goals"], seed) if task == "instance-imagenav"
                  else _imagenav_episode(d, seed, camera_height, hfov, image_size))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise EpisodeError(f"{source}: malformed episode {d.get('episode_id', '?')}: {exc!r}") from exc
        ep.validate()
        out.append(ep)
    return out


def _common(d: dict[str, Any], seed: int, task: str, goals: list[Goal], goal_points: np.ndarray) -> Episode:
    info = d.get("info") or {}
    start = np.asarray(d["start_position"], dtype=np.float64)
    euclid = float(np.min(np.linalg.norm(goal_points - start, axis=1)))
    d0 = float(info.get("geodesic_distance", euclid))
    difficulty = info.get("difficulty")
    return Episode(
        episode_id=str(d["episode_id"]), scene_id=f"mgnav_{seed:05d}", scene_seed=seed, task=task,
        start_position=[float(v) for v in d["start_position"]], start_rotation=[float(v) for v in d["start_rotation"]],
        goals=goals, geodesic_distance=d0, euclidean_distance=float(info.get("euclidean_distance", euclid)),
        difficulty=str(difficulty) if isinstance(difficulty, str) else (difficulty_of(d0) or "none"),
    )


def fallback_goal_yaw(episode_id: str) -> float:
    """A goal yaw fixed by the episode id (habitat's own uses the per-process salted `hash`)."""
    return float(np.random.RandomState(zlib.crc32(str(episode_id).encode())).uniform(0, 2 * math.pi))


def _imagenav_episode(d: dict[str, Any], seed: int, camera_height: float, hfov: float, image_size: tuple[int, int]) -> Episode:
    cam = ((d.get("info") or {}).get("mgnav") or {}).get("goal_camera")
    goal_pos = _check_vec(d["goals"][0]["position"], 3, "goal position")
    if cam:
        h, w = cam["image_dimensions"]
        ig = ImageGoal(_check_vec(cam["position"], 3, "goal camera"), _check_vec(cam["rotation"], 4, "goal rotation"),
                       float(cam["hfov"]), [int(w), int(h)], 1.0, 0.0)
    else:
        a = fallback_goal_yaw(d["episode_id"])
        ig = ImageGoal([goal_pos[0], goal_pos[1] + camera_height, goal_pos[2]], [0.0, math.sin(a / 2), 0.0, math.cos(a / 2)],
                       float(hfov), [int(image_size[0]), int(image_size[1])], 1.0, 0.0)
    goals = [Goal(position=_check_vec(g["position"], 3, "goal position"), radius=None if g.get("radius") is None else float(g["radius"]))
             for g in d["goals"]]
    goals[0].image_goals = [ig]
    return _common(d, seed, "imagenav", goals, np.array([g.position for g in goals]))


def _instance_episode(d: dict[str, Any], all_goals: dict[str, Any], seed: int) -> Episode:
    g = all_goals[_goal_key(d["scene_id"], d["goal_object_id"])]
    object_id = int(g["object_id"]) - SEMANTIC_ID_OFFSET
    vps = [ViewPoint(_check_vec(v["agent_state"]["position"], 3, "view point"), _check_vec(v["agent_state"]["rotation"], 4, "view rotation"))
           for v in g.get("view_points") or []]
    igs = [ImageGoal(_check_vec(p["position"], 3, "image goal"), _check_vec(p["rotation"], 4, "image goal rotation"), float(p["hfov"]),
                     [int(p["image_dimensions"][1]), int(p["image_dimensions"][0])], 1.0, float(p.get("frame_coverage") or 0.0))
           for p in g["image_goals"]]
    goal = Goal(position=_check_vec(g["position"], 3, "goal position"), radius=None if g.get("radius") is None else float(g["radius"]),
                object_id=object_id, object_category=d.get("object_category") or g.get("object_category"), view_points=vps, image_goals=igs)
    ep = _common(d, seed, "instance-imagenav", [goal], np.array([v.position for v in vps]) if vps else np.array([goal.position]))
    ep.goal_image_id = int(d["goal_image_id"])
    return ep


def load_habitat_episodes(path: str | os.PathLike[str], scene_map: Mapping[str, int] | None = None) -> list[Episode]:
    """Read a habitat-lab episode file (.json or .json.gz) into our episodes (see `from_habitat`)."""
    data = read_episode_json(path)
    return from_habitat(data, source=f"episode file {str(path)!r}", scene_map=scene_map)


__all__ = [
    "HABITAT_SCHEMA", "HABITAT_LAYOUTS", "SEMANTIC_ID_OFFSET", "SCENE_DATASET_CONFIG",
    "check_fields", "check_habitat_dataset", "scene_path", "scene_seed_of", "to_habitat", "to_habitat_imagenav",
    "to_habitat_instance_imagenav", "save_habitat_episodes", "is_habitat_dataset", "from_habitat", "load_habitat_episodes",
    "load_episode_file", "habitat_scene_paths", "parse_scene_map",
]


def load_episode_file(path: str | os.PathLike[str], scene_map: Mapping[str, int] | None = None) -> list[Episode]:
    """Any episode file `mgnav eval --episodes-file` takes: the project's layout or habitat-lab's (its scenes
    mapped to seeds by `scene_seed_of`, `scene_map` included)."""
    data = read_episode_json(path)
    if is_habitat_dataset(data):
        return from_habitat(data, source=f"episode file {str(path)!r}", scene_map=scene_map)
    return episodes_from_json(data, path)


def parse_scene_map(text: str) -> dict[str, int]:
    """`--scene-map TEEsavR23oF=1000,2azQ1b91cZZ=1001`: habitat scene names and the scene seeds they run as."""
    out: dict[str, int] = {}
    for item in filter(None, (t.strip() for t in str(text).split(","))):
        name, sep, seed = item.partition("=")
        if not sep or not name.strip() or not seed.strip().isdigit():
            raise ConfigError(f"--scene-map entry {item!r} is not NAME=SEED (e.g. TEEsavR23oF=1000)")
        out[name.strip()] = int(seed)
    return out


def habitat_scene_paths(path: str | os.PathLike[str], scene_map: Mapping[str, int] | None = None) -> dict[int, str]:
    """Scene seed -> the habitat `scene_id` (asset path) its episodes name in a habitat-lab episode file (empty
    for a file in the project's layout, whose scenes are built-in names)."""
    data = read_episode_json(path)
    if not is_habitat_dataset(data):
        return {}
    out: dict[int, str] = {}
    for ep in data["episodes"]:
        sid = ep.get("scene_id") if isinstance(ep, dict) else None
        seed = scene_seed_of(sid, scene_map) if isinstance(sid, str) else None
        if seed is not None:
            out.setdefault(seed, sid)
    return out
