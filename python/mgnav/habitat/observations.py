"""habitat-lab's observations and actions mapped onto the project's, and tours recorded along a navmesh path.

Pure numpy / OpenCV: nothing here imports habitat. habitat-lab observation keys are the project's own (`rgb`,
`depth`, `imagegoal` / `instance_imagegoal`, `gps`, `compass`, both GPS conventions are Habitat's 2-D episodic
one); what differs is the units and the sizes:

- depth arrives normalised to [0, 1] by default (`normalize_depth: True`) and is converted to metres with the
  embodiment's range;
- frames are fitted to the agent's input (the shipped models take 128 x 128 at 90 degrees): a centre crop to the
  agent's aspect ratio, then an area resize. A camera narrower than the agent's keeps its own field of view, so
  `fit_frame` returns the field of view the fitted frame really has; modules that do geometry must use it
  (issue 18 threads it through; until then the agent assumes its own 90 degrees).
- actions: the project's 0..3 are habitat's `stop`, `move_forward`, `turn_left`, `turn_right`; a habitat turn
  smaller than the agent's is repeated (`ActionAdapter`), so a 30-degree agent drives a 10-degree robot.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from typing import Any

import cv2
import numpy as np

from mgnav.embodiment import PRESETS, Embodiment
from mgnav.errors import ConfigError, InvalidInputError

ACTION_NAMES: tuple[str, ...] = ("stop", "move_forward", "turn_left", "turn_right")  # the project's 0..3
GOAL_KEYS = ("imagegoal", "instance_imagegoal")


# ---- frames ---------------------------------------------------------------------------------------------------


def fit_frame(image: np.ndarray, hfov: float, width: int, height: int, nearest: bool = False) -> tuple[np.ndarray, float]:
    """Centre-crop `image` (H, W[, C]) to the aspect of `width` x `height`, resize to it; returns the frame and its
    horizontal field of view in degrees (square pixels: cropping the width narrows it, cropping the height not)."""
    a = np.asarray(image)
    if a.ndim not in (2, 3) or min(a.shape[:2]) < 1:
        raise InvalidInputError(f"an image is (H, W) or (H, W, C), got shape {a.shape}")
    h, w = a.shape[:2]
    want = width / height
    if w / h > want:  # too wide: crop columns
        cw, ch = max(1, round(h * want)), h
    else:
        cw, ch = w, max(1, round(w / want))
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    crop = a[y0 : y0 + ch, x0 : x0 + cw]
    fx = w / 2 / math.tan(math.radians(hfov) / 2)
    out_hfov = math.degrees(2 * math.atan(cw / 2 / fx))
    if (cw, ch) != (width, height):
        interp = cv2.INTER_NEAREST if nearest else (cv2.INTER_AREA if cw >= width else cv2.INTER_LINEAR)
        squeeze = crop.ndim == 3 and crop.shape[2] == 1
        crop = cv2.resize(np.ascontiguousarray(crop), (width, height), interpolation=interp)
        if squeeze:
            crop = crop[:, :, None]
    return np.ascontiguousarray(crop), out_hfov


def habitat_to_mgnav(observations: dict[str, Any], embodiment: Embodiment, agent: Embodiment = PRESETS["mgnav"]) -> dict[str, Any]:
    """A habitat-lab observation of a robot described by `embodiment`, as the agent described by `agent` reads it:
    uint8 RGB and goal image, float32 metric depth (H, W, 1), gps (2,) and compass (1,) float32. The fitted
    frames' true field of view is under `hfov`."""
    if not isinstance(observations, dict):
        raise InvalidInputError(f"habitat observations are a dict, got {type(observations).__name__}")
    for key in ("rgb", "depth"):
        if key not in observations:
            raise InvalidInputError(f"habitat observation has no {key!r} (keys: {', '.join(sorted(observations))})")
    rgb = np.asarray(observations["rgb"])
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8:
        raise InvalidInputError(f"habitat 'rgb' must be uint8 (H, W, 3|4), got {rgb.dtype} {rgb.shape}")
    depth = np.asarray(observations["depth"])
    embodiment.check_observation({"rgb": rgb[:, :, :3], "depth": depth})
    metres = np.clip(embodiment.depth_to_metres(depth), 0.0, embodiment.max_depth)
    if metres.ndim == 2:
        metres = metres[:, :, None]
    out: dict[str, Any] = {}
    out["rgb"], out["hfov"] = fit_frame(rgb[:, :, :3], embodiment.rgb_hfov, agent.rgb_width, agent.rgb_height)
    out["depth"], _ = fit_frame(metres.astype(np.float32), embodiment.depth_hfov, agent.depth_width, agent.depth_height, nearest=True)
    for key in GOAL_KEYS:
        if key in observations:
            goal = np.asarray(observations[key])
            if goal.ndim != 3 or goal.shape[2] not in (3, 4) or goal.dtype != np.uint8:
                raise InvalidInputError(f"habitat {key!r} must be uint8 (H, W, 3|4), got {goal.dtype} {goal.shape}")
            # an InstanceImageNav goal camera has its own hfov (habitat's instance_imagegoal_hfov sensor)
            ghfov = float(np.asarray(observations.get("instance_imagegoal_hfov", embodiment.rgb_hfov)).reshape(-1)[0])
            out[key], _ = fit_frame(goal[:, :, :3], ghfov, agent.rgb_width, agent.rgb_height)
    for key, n in (("gps", 2), ("compass", 1)):
        if key not in observations:
            raise InvalidInputError(f"habitat observation has no {key!r}: add habitat's {key}_sensor to the task's "
                                    f"lab_sensors (habitat.task.lab_sensors.{key}_sensor); the agent tracks itself with it")
        v = np.asarray(observations[key], dtype=np.float32).reshape(-1)
        if v.shape != (n,) or not np.isfinite(v).all():
            raise InvalidInputError(f"habitat {key!r} must be {n} finite numbers, got {observations[key]!r}")
        out[key] = v
    return out


# ---- actions --------------------------------------------------------------------------------------------------


def to_habitat_action(action: int) -> dict[str, str]:
    """The project's action index as habitat-lab's `{"action": name}`."""
    a = int(action) if isinstance(action, (int, np.integer)) and not isinstance(action, bool) else -1
    if not 0 <= a < len(ACTION_NAMES):
        raise InvalidInputError(f"action {action!r} is not one of 0..3 ({', '.join(ACTION_NAMES)})")
    return {"action": ACTION_NAMES[a]}


def from_habitat_action(action: Any) -> int:
    """habitat-lab's action (index, name, or {"action": ...}) as the project's index."""
    a = action.get("action") if isinstance(action, dict) else action
    if isinstance(a, str) and a.lower() in ACTION_NAMES:
        return ACTION_NAMES.index(a.lower())
    if isinstance(a, (int, np.integer)) and not isinstance(a, bool) and 0 <= int(a) < len(ACTION_NAMES):
        return int(a)
    raise InvalidInputError(f"habitat action {action!r} is none of {', '.join(ACTION_NAMES)} (look_up / look_down are not used)")


class ActionAdapter:
    """Expands the agent's actions into the robot's: a turn of `agent.turn_angle` is `agent / robot` robot turns
    (the ratio must be a whole number), a forward step likewise."""

    def __init__(self, agent: Embodiment, robot: Embodiment) -> None:
        self.turns = self._ratio(agent.turn_angle, robot.turn_angle, "turn_angle")
        self.steps = self._ratio(agent.forward_step, robot.forward_step, "forward_step")

    @staticmethod
    def _ratio(a: float, b: float, what: str) -> int:
        r = a / b
        if round(r) < 1 or abs(r - round(r)) > 1e-6:
            raise ConfigError(f"the agent's {what} {a} is not a whole multiple of the robot's {b}; "
                              f"choose a robot embodiment whose {what} divides the agent's")
        return int(round(r))

    def expand(self, action: int) -> list[int]:
        a = from_habitat_action(action)
        return [a] * (self.turns if a in (2, 3) else self.steps if a == 1 else 1)


# ---- tours along a navmesh path ------------------------------------------------------------------------------


def tour_poses_from_path(points: Sequence[Sequence[float]] | np.ndarray, step: float = 0.25, turn_step: float = 30.0,
                         look_around: int = 12, stops: Sequence[int] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses of a tour walking a navmesh path (habitat-sim's `ShortestPath.points`, (P, 3), y up): turn on the spot
    in steps of at most `turn_step` degrees to face each segment, walk it in steps of at most `step` metres,
    and look around (`look_around` views) at the first point, the last, and each index in `stops`.
    Returns positions (T, 3), yaws (T,) (0 looks along -z) and a stop flag (T,)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1 or not np.isfinite(p).all():
        raise InvalidInputError(f"a navmesh path is (P, 3) finite points, got shape {p.shape}")
    if step <= 0 or turn_step <= 0 or look_around < 0:
        raise InvalidInputError(f"step and turn_step must be > 0 and look_around >= 0, got {step}, {turn_step}, {look_around}")
    turn = math.radians(turn_step)
    positions: list[np.ndarray] = []
    yaws: list[float] = []
    flags: list[bool] = []

    def emit(q: np.ndarray, yaw: float, stop: bool) -> None:
        positions.append(q.copy())
        yaws.append((yaw + math.pi) % (2 * math.pi) - math.pi)
        flags.append(stop)

    def look(q: np.ndarray) -> None:
        base = yaws[-1] if yaws else 0.0
        for k in range(look_around):
            emit(q, base + 2 * math.pi * k / look_around, True)

    look(p[0])
    if not positions:
        emit(p[0], 0.0, False)
    stop_at = set(int(s) for s in stops)
    for i in range(len(p) - 1):
        seg = p[i + 1] - p[i]
        length = float(np.linalg.norm(seg[[0, 2]]))
        if length < 1e-6:
            continue
        heading = math.atan2(-seg[0], -seg[2])
        delta = (heading - yaws[-1] + math.pi) % (2 * math.pi) - math.pi
        n = int(math.ceil(abs(delta) / turn - 1e-9))
        cur = yaws[-1]
        for k in range(1, n + 1):
            emit(p[i], cur + delta * k / n, False)
        n = max(1, int(math.ceil(length / step - 1e-9)))
        for k in range(1, n + 1):
            emit(p[i] + seg * k / n, heading, False)
        if i + 1 in stop_at and i + 1 < len(p) - 1:
            look(p[i + 1])
    if len(p) > 1:
        look(p[-1])
    return np.array(positions), np.array(yaws), np.array(flags, dtype=bool)


def write_tour(out: str | os.PathLike[str], positions: np.ndarray, yaws: np.ndarray, render: Callable[[np.ndarray, float], dict[str, np.ndarray]],
               embodiment: Embodiment = PRESETS["mgnav"], scene_id: str = "habitat", scene_seed: int = -1,
               at_stop: np.ndarray | None = None, progress: bool = False):
    """Render every pose with `render(position, yaw) -> {"rgb", "depth" (metres), optional "instance"}` and write a
    tour folder in the project's layout (`mgnav.sim.tour`), atomically; returns the loaded `Tour`. The frames must
    have the embodiment's size; `mgnav build --tour` and the agent read it as any recorded tour."""
    from mgnav.sim.tour import write_tour_folder

    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    yaws = np.asarray(yaws, dtype=np.float64).reshape(-1)
    if len(positions) != len(yaws) or not len(yaws):
        raise InvalidInputError(f"positions ({len(positions)}) and yaws ({len(yaws)}) must be non-empty and of one length")
    e = embodiment
    shape, depth_shape = (e.rgb_height, e.rgb_width), (e.depth_height, e.depth_width)
    metric = e.replace(normalized_depth=False)

    def frame(i: int):
        got = render(positions[i], float(yaws[i]))
        rgb, depth = np.asarray(got["rgb"]), np.asarray(got["depth"], dtype=np.float32)
        if rgb.shape[:2] != shape or depth.shape[:2] != depth_shape:
            raise InvalidInputError(f"frame {i}: rgb {rgb.shape} / depth {depth.shape}, expected {shape} / "
                                    f"{depth_shape} (the embodiment's)")
        metric.check_depth(depth, f"frame {i} depth")
        instance = np.asarray(got.get("instance", np.full(shape, -1)), dtype=np.int32).reshape(shape)
        return rgb, depth.reshape(depth_shape), instance

    # the depth camera's, as `mgnav.sim.record_tour` writes it, and the RGB camera's own when the two differ
    camera = {"width": e.depth_width, "height": e.depth_height, "hfov": e.depth_hfov, "camera_height": e.sensor_height,
              "intrinsics": e.intrinsics("depth").matrix().tolist(), "max_depth": e.max_depth}
    if (e.rgb_width, e.rgb_height, e.rgb_hfov) != (e.depth_width, e.depth_height, e.depth_hfov):
        camera["rgb"] = {"width": e.rgb_width, "height": e.rgb_height, "hfov": e.rgb_hfov,
                         "intrinsics": e.intrinsics("rgb").matrix().tolist()}
    stops = at_stop if at_stop is not None else np.zeros(len(yaws), bool)
    return write_tour_folder(out, positions, yaws, frame, camera, [-1] * len(yaws), stops, scene_id, scene_seed,
                             progress)


__all__ = ["ACTION_NAMES", "ActionAdapter", "fit_frame", "from_habitat_action", "habitat_to_mgnav", "to_habitat_action",
           "tour_poses_from_path", "write_tour"]
