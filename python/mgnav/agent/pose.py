"""Where the agent is on the map. The agent reads only GPS and compass (odometry from the episode start); node
positions live in the tour's map frame, so it keeps the map pose of its odometry origin: measured by matching a
panorama (the views of an initial spin in place) against the tour's scan map, else guessed from the best
keyframe of the localized node, then refined at each global update by scan matching the current view. On
odometry that drifts (told by `PoseConfig`, or noticed: `detect_drift`) it is corrected every step, with gates
as wide as the drift since the last correction, and a tracker that matches nothing for long spins again."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from mgnav import frames
from mgnav.agent.config import DRIFTING, PoseConfig
from mgnav.agent.state import Episode
from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.errors import InvalidInputError


# A confident scan match this far from a belief kept on exact odometry means the odometry drifts: exact
# odometry's corrections stay within 2-3 cm (the built-in world's mean pose error is 1-4 cm).
DRIFT_SEEN_M = 0.15
DRIFT_SEEN_DEG = 5.0


def odometry_pose(observation: dict[str, Any]) -> tuple[float, float, float]:
    """Episode-start-frame planar pose (forward, left, yaw) from Habitat's GPS (forward, right) and compass
    (radians, counter-clockwise)."""
    gps = np.asarray(observation["gps"], dtype=np.float64).reshape(2)
    compass = float(np.asarray(observation["compass"]).reshape(-1)[0])
    if not (np.all(np.isfinite(gps)) and math.isfinite(compass)):
        raise InvalidInputError(f"gps {gps.tolist()} / compass {compass} must be finite")
    return (float(gps[0]), -float(gps[1]), compass)


class PoseTracker:
    """One episode's map pose of the odometry origin (`episode.state.map_from_odom`). `localizer` gives metric
    poses (`global_pose(views)`, `track(depth, belief)`), None without a scan map; `start_pose`, a map-frame
    (x, z, yaw), is an oracle for ablations and is never overridden. `embodiment` sets the spin: as many turns
    as sweep the built-in robot's spin (`initial_spin - 1` of its turns), of which the views about one built-in
    turn apart are matched (the panorama the matcher was tuned on, at the same cost)."""

    def __init__(self, config: PoseConfig, episode: Episode, memory, localizer, start_pose=None,
                 embodiment: Embodiment = DEFAULT) -> None:
        self.config = config
        # The built-in robot's panorama: its first view and `initial_spin - 1` turns; a finer-turning robot
        # sweeps the same angle, so it ends the spin facing where the built-in robot would.
        sweep = (config.initial_spin - 1) * DEFAULT.turn_angle
        self.spin_views = embodiment.turns_for(sweep) + 1 if config.initial_spin > 0 else 0
        self.match_every = max(1, round(DEFAULT.turn_angle / embodiment.turn_angle))
        self.episode = episode
        self.memory = memory
        self.localizer = localizer
        self.oracle = start_pose is not None
        self.measured = False  # the belief comes from a scan match, not from a keyframe guess
        self.steps_since = 0  # steps since the last scan-match correction was tried
        self.unmatched = 0  # steps since the last one was taken
        self.spin: list | None = None  # views of the initial spin while it lasts
        if start_pose is not None:
            episode.state.map_from_odom = tuple(float(v) for v in start_pose)

    def start_spin(self) -> None:
        """Turns in place for a panorama first, unless the start pose is given or nothing can match it."""
        if not self.oracle and self.spin_views > 1 and self.localizer is not None:
            self.spin = []

    def spinning(self, rgb: np.ndarray, depth, odom) -> bool:
        """Adds a view to the panorama; True while it needs more (the agent turns left meanwhile). The last view
        matches the panorama against the scan map."""
        if self.spin is None:
            return False
        self.spin.append((rgb, depth, odom))
        if len(self.spin) < self.spin_views:
            return True
        from mgnav.scan_match import ScanConfig, odometry_origin, spin_odometry

        views, self.spin = [(d, o) for _, d, o in self.spin], None
        # On odometry that drifts, its turns are off too: the views' own scans measure them (a localizer of
        # one's own keeps the odometry's).
        scans = getattr(self.localizer, "config", None)
        remeasure = self.config.drift_deg > 0 and isinstance(scans, ScanConfig)
        with self.episode.timed("pose"):
            if remeasure:
                views = spin_odometry(views, scans)
            # A panorama is matched about the place it was taken: the views of a spin far from the odometry's
            # origin would otherwise turn about that origin, where 10-degree heading seeds lie metres apart.
            first = views[0][1]
            if any(first):
                views = [(d, frames.relative(first, o)) for d, o in views]
            found = self.localizer.global_pose(views[::self.match_every])
        if found is not None and found[1] >= self.config.panorama_min_inliers:
            origin = found[0]  # the map pose of the panorama's frame
            if remeasure or any(first):  # the last view's map pose, and the odometry's origin from it
                origin = odometry_origin(frames.compose(origin, views[-1][1]), odom)
            self.episode.state.map_from_odom, self.measured, self.unmatched = origin, True, 0
        return False

    def update(self, depth, node: int, odom, cls: np.ndarray) -> None:
        """Keeps the belief up to date at a global update. Without a measured pose, the keyframe of the
        localized node most like the view (`cls`) is the guess; then the view is scan matched (`_correct`)."""
        from mgnav.scan_match import odometry_origin

        s = self.episode.state
        if self.oracle:
            return
        if s.map_from_odom is None or not self.measured:
            kf = self._best_keyframe(node, cls)
            if kf is None:
                return
            s.map_from_odom = odometry_origin(self._keyframe_pose(kf), odom)
        if self.localizer is None:
            return
        self.unmatched += 1
        self._correct(depth, odom)

    def between(self, depth, odom) -> None:
        """A drift correction between global updates, every `track_every` steps (none when 0)."""
        every = self.config.track_every
        if every and self.measured:  # measured: the localizer placed the belief (never with an oracle's pose)
            self.steps_since += 1
            self.unmatched += 1
            if self.steps_since >= every:
                self._correct(depth, odom)
            if self.config.respin_after and self.unmatched >= self.config.respin_after:
                self.unmatched = 0
                self.start_spin()  # lost: the next steps turn in place for a new panorama

    def _correct(self, depth, odom) -> None:
        """Scan matches the current view from the belief; the result is blended in when it is good and close
        to the belief (drift is small between corrections), or replaces a belief that is a keyframe guess."""
        from mgnav.scan_match import odometry_origin

        s, c = self.episode.state, self.config
        self.steps_since = 0
        belief = frames.compose(s.map_from_odom, odom)
        with self.episode.timed("pose"):
            found = self.localizer.track(depth, belief)
        if found is None or found[1] < c.first_fix_min_inliers:
            return
        origin = odometry_origin(found[0], odom)
        if not self.measured:
            s.map_from_odom, self.measured, self.unmatched = origin, True, 0
            return
        moved = math.dist(belief[:2], found[0][:2])
        turned = abs(math.degrees(frames.wrap_angle(found[0][2] - belief[2])))
        if found[1] >= c.track_min_inliers and (moved > DRIFT_SEEN_M or turned > DRIFT_SEEN_DEG):
            self._odometry_drifts()
        # Tracking only corrects drift: a correction larger than the drift since the last one could explain is
        # more likely a wrong match.
        spread = 3.0 * math.sqrt(self.unmatched)
        if found[1] < c.track_min_inliers or moved > c.max_correction + spread * c.drift_m \
                or turned > 10 + spread * c.drift_deg:
            return
        s.map_from_odom = frames.blend(s.map_from_odom, origin, c.pose_blend)
        self.unmatched = 0

    def _odometry_drifts(self) -> None:
        """Drift tracking from now on (`DRIFTING` for each of its settings that is off), when allowed."""
        c = self.config
        if c.detect_drift:
            self.config = dataclasses.replace(c, detect_drift=False, **{
                k: v for k, v in DRIFTING.items() if not getattr(c, k)})

    def _best_keyframe(self, node: int, cls: np.ndarray) -> int | None:
        graph = self.memory.graph
        idx = np.flatnonzero(graph.keyframe_node == node)
        if idx.size == 0:
            return None
        sims = graph.keyframes[idx] @ cls
        return int(idx[int(np.argmax(sims))])

    def _keyframe_pose(self, kf: int) -> tuple[float, float, float]:
        x, z, yaw = (float(v) for v in self.memory.keyframe_poses[kf])
        return (x, z, yaw)
