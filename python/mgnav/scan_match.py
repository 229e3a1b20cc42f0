"""Metric localization on the tour's scan map: depth images cut to the agent's body height and flattened onto
the floor are aligned with a 2-D point map of the place built from the tour's depth frames.

Retrieval tells the agent *which* node it sees; this tells it *where* it stands, to a few centimetres, so node
positions from the tour can be used as point goals. At the start the agent turns in place and the whole
panorama is matched against the map (likelihood-field scoring of many seeds, then ICP on the best ones, as
AMCL-style global localization does); later single views refine the belief locally. The same search, limited
to the surroundings of a few nodes, places a single view, such as the goal image with predicted depth. Every
result carries its inlier fraction, and weak matches are rejected rather than trusted."""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mgnav.embodiment import DEFAULT as _ROBOT
from mgnav.embodiment import Embodiment
from mgnav.errors import InvalidInputError
from mgnav.frames import compose, focal_length, forward_vector, left_vector, world_to_robot
from mgnav.native import core_attr


CLIP_MARGIN = 0.05  # returns this close to the sensor's range are taken as clipped (m)


@dataclass(frozen=True)
class ScanConfig:
    hfov_deg: float = _ROBOT.depth_hfov  # of the depth frames scanned (a resize keeps it)
    camera_height: float = _ROBOT.sensor_height
    band: tuple[float, float] = (0.15, 1.6)  # heights above the floor kept in a scan (m)
    max_range: float = 6.0  # farther returns are sparse and often the clipped "no return" value
    points: int = 400  # points per view after subsampling
    map_cell: float = 0.05  # the scan map keeps one point per cell of this size
    inlier_m: float = 0.08
    sigma: float = 0.1  # likelihood-field width for seed scoring (m)
    yaw_seeds: int = 36  # headings tried per position seed (10 degrees apart: within ICP's basin)
    seed_grid: float = 0.15  # position seeds: a grid over the map's free area (m), plus the tour positions
    seed_clearance: float = 0.2  # grid seeds closer than this to a map point are inside walls or furniture
    coarse_points: int = 300  # panorama points used to score seeds
    refine: int = 64  # most distinct seeds refined by ICP, best scored first
    accept: float = 0.95  # inlier fraction at which the search stops early (correct matches reach ~1.0)
    iterations: int = 15
    match_radius: float = 0.5  # ICP pairs farther apart than this are not matched (m)
    min_matches: int = 20  # fewer matched pairs end the refinement
    free_space_bin_deg: float = 2.8125  # bearing width of one bin of the free-space check (32 bins per view)
    free_space_margin: float = 0.3  # a map point this much nearer than the view's return contradicts it (m)
    place_min_range: float = 1.2  # single views with a nearer median return are not placed (calibrated on
    # training scenes 900-911 with the shipped depth network: ~80 % of the placed goals within 1 m)

    def for_embodiment(self, e: Embodiment) -> ScanConfig:
        """These settings for the depth camera of robot `e`."""
        return self.for_camera(e.depth_hfov, e.sensor_height, e.max_depth)

    def for_camera(self, hfov_deg: float, camera_height: float, max_depth: float | None = None) -> ScanConfig:
        """These settings for a depth camera of `hfov_deg` at `camera_height` whose returns end at `max_depth`:
        a sensor clips farther ones to that value, which would read as a wall there, so they are dropped."""
        max_range = self.max_range if max_depth is None else min(self.max_range, max_depth - CLIP_MARGIN)
        return dataclasses.replace(self, hfov_deg=hfov_deg, camera_height=camera_height, max_range=max_range)


def floor_scan(depth: np.ndarray, config: ScanConfig = ScanConfig(), seed: int = 0) -> np.ndarray:
    """(N, 2) points (forward, left) in the robot frame from a z-depth image (H, W[, 1]) in metres."""
    d = np.asarray(depth, dtype=np.float32)
    d = d[..., 0] if d.ndim == 3 else d
    if d.ndim != 2:
        raise InvalidInputError(f"depth must be (H, W) or (H, W, 1), got shape {np.shape(depth)}")
    h, w = d.shape
    f = focal_length(w, config.hfov_deg)
    v, u = np.mgrid[0:h, 0:w]
    left = -(u + 0.5 - w / 2) / f * d
    up = config.camera_height - (v + 0.5 - h / 2) / f * d
    keep = (d > 0.1) & (d < config.max_range) & (up > config.band[0]) & (up < config.band[1])
    pts = np.stack([d[keep], left[keep]], axis=1).astype(np.float64)
    if len(pts) > config.points:
        pts = pts[np.random.default_rng(seed).choice(len(pts), config.points, replace=False)]
    return pts


def to_map(points_fl: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Robot-frame (forward, left) points seen from a map pose (x, z, yaw) -> map (x, z)."""
    x, z, yaw = pose
    return np.array([x, z]) + points_fl[:, :1] * forward_vector(yaw) + points_fl[:, 1:2] * left_vector(yaw)


def scan_points(depths, poses, config: ScanConfig = ScanConfig()) -> np.ndarray:
    """Every frame's floor scan in the map frame, concatenated: (N, 2). `poses` are map poses (x, z, yaw)."""
    parts = [to_map(floor_scan(d, config, seed=i), tuple(p)) for i, (d, p) in enumerate(zip(depths, poses))]
    return np.concatenate(parts) if parts else np.zeros((0, 2))


def build_scan_map(depths, poses, config: ScanConfig = ScanConfig()) -> np.ndarray:
    """The (M, 2) float32 floor-plane point map of a tour: `scan_points`, one point kept per `map_cell`."""
    pts = scan_points(depths, poses, config)
    _, keep = np.unique(np.floor(pts / config.map_cell).astype(np.int64), axis=0, return_index=True)
    return pts[np.sort(keep)].astype(np.float32)


def turn_between(scan_a: np.ndarray, scan_b: np.ndarray, guess: float, config: ScanConfig = ScanConfig(),
                 iterations: int = 20, match_m: float = 0.3, min_matches: int = 30, shift_m: float = 0.03) -> float | None:
    """Radians that view b is turned left of view a, both robot-frame scans taken turning in place: point-to-line
    ICP of b onto a from `guess` (walls pin a rotation down in a few steps, where point-to-point pairs slide along
    them), over b's points that fall in a's field of view. The base may shift by a few centimetres in a turn
    (`shift_m`, one std, a prior that keeps a shift along a blank wall at zero). None when too few match."""
    if len(scan_a) < min_matches or len(scan_b) < min_matches:
        return None
    tree, half = cKDTree(scan_a), math.radians(config.hfov_deg) / 2
    # each point's normal: the least spread direction of its neighbours
    _, nb = tree.query(scan_a, k=min(8, len(scan_a)))
    local = scan_a[nb] - scan_a[nb].mean(1, keepdims=True)
    normals = np.linalg.eigh(np.einsum("nki,nkj->nij", local, local))[1][:, :, 0]
    turn, shift = guess, np.zeros(2)
    for _ in range(iterations):
        c, s = math.cos(turn), math.sin(turn)
        b = scan_b @ np.array([[c, s], [-s, c]]) + shift  # into a's frame
        b = b[np.abs(np.arctan2(b[:, 1], b[:, 0])) <= half]
        if len(b) < min_matches:
            return None
        dist, idx = tree.query(b, distance_upper_bound=match_m)
        ok = np.isfinite(dist)
        if ok.sum() < min_matches:
            return None
        p, n = b[ok], normals[idx[ok]]
        r = np.sum(n * (p - scan_a[idx[ok]]), 1)  # distance to the line through the matched point
        jac = np.stack([n[:, 1] * (p[:, 0] - shift[0]) - n[:, 0] * (p[:, 1] - shift[1]), n[:, 0], n[:, 1]], 1)
        prior = len(p) * (config.inlier_m / 4 / shift_m) ** 2  # a point's ~2 cm against the shift's prior
        lhs = jac.T @ jac + np.diag([0.0, prior, prior])
        step = -np.linalg.solve(lhs, jac.T @ r + np.array([0.0, prior * shift[0], prior * shift[1]]))
        turn, shift = turn + float(step[0]), shift + step[1:]
        if abs(step[0]) < 1e-5 and np.abs(step[1:]).max() < 1e-4:
            break
    return turn


def spin_odometry(views, config: ScanConfig = ScanConfig(), turn_std_deg: float = 4.0) -> list:
    """The (depth, odometry) views of a turn in place with their headings measured from each other's scans.

    A noisy base's turns are off by a few degrees each (LoCoBot: 1.2 +- 3.7 per 30 degrees), and over a spin
    that adds up to a panorama bent by 10-20 degrees, which the map matches far from the truth or not at all.
    Each view is aligned with the one before it (`turn_between`, from the odometry's turn), and the last with
    the first, from what the measured turns leave of a full turn. The headings are the least-squares fit of
    those turns, each odometry turn a prior of `turn_std_deg`; a measured turn further than three of those
    from its guess is not trusted (a blank view, a wrong alignment). The first view keeps its odometry, so the
    results stay in its frame."""
    n = len(views)
    if n < 2:
        return list(views)
    dense = dataclasses.replace(config, points=max(config.points, 1200))  # a turn is measured on two views
    scans = [floor_scan(d, dense, seed=i) for i, (d, _) in enumerate(views)]
    odo = np.array([math.remainder(views[i][1][2] - views[i - 1][1][2], 2 * math.pi) for i in range(1, n)])
    tolerance = 3 * math.radians(turn_std_deg)

    def measured(a: int, b: int, guess: float) -> float | None:
        if abs(guess) > math.radians(config.hfov_deg) * 0.75:  # too little overlap to align
            return None
        turn = turn_between(scans[a], scans[b], guess, dense)
        return turn if turn is not None and abs(turn - guess) <= tolerance else None

    steps = [measured(i - 1, i, float(odo[i - 1])) for i in range(1, n)]  # None: not measured
    # each row: which of the n - 1 turns a measured turn spans
    rows = [np.eye(n - 1)[i] for i, turn in enumerate(steps) if turn is not None]
    turns = [turn for turn in steps if turn is not None]
    chain = sum(o if turn is None else turn for turn, o in zip(steps, odo))
    closing = measured(n - 1, 0, 2 * math.pi - float(chain))  # the rest of a full turn
    if closing is not None:
        rows.append(-np.ones(n - 1))
        turns.append(closing - 2 * math.pi)
    if not rows:
        return list(views)
    prior = np.eye(n - 1) * (0.5 / turn_std_deg)  # a measured turn is good to ~0.5 degrees
    fit = np.linalg.lstsq(np.concatenate([np.array(rows), prior]), np.concatenate([turns, prior @ odo]),
                          rcond=None)[0]
    heading = views[0][1][2] + np.concatenate([[0.0], np.cumsum(fit)])
    return [views[0]] + [(d, (o[0], o[1], math.remainder(float(h), 2 * math.pi)))
                         for (d, o), h in zip(views[1:], heading[1:])]


MIN_MAP_POINTS = 50  # fewer points than this (e.g. a tour without depth) cannot localize anything


class ScanLocalizer:
    """Global localization and tracking of the agent on one scene's scan map."""

    @classmethod
    def for_memory(cls, memory) -> ScanLocalizer | None:
        """The localizer of a `SceneMemory`, or None when its scan map is too small to match against."""
        if memory is None or len(memory.scan_map) < MIN_MAP_POINTS:
            return None
        return cls(memory.scan_map, memory.scan_seeds)

    def for_embodiment(self, e: Embodiment) -> ScanLocalizer:
        """This localizer matching views of robot `e`'s depth camera (the map is a floor plan: it is kept)."""
        config = self.config.for_embodiment(e)
        if config == self.config:
            return self
        other = copy.copy(self)
        other.config = config
        return other

    def __init__(self, scan_map: np.ndarray, seed_positions: np.ndarray, config: ScanConfig = ScanConfig()) -> None:
        self.config = c = config
        self.points = np.asarray(scan_map, dtype=np.float64).reshape(-1, 2)
        if len(self.points) < MIN_MAP_POINTS:
            raise InvalidInputError(f"scan map has {len(self.points)} points; at least {MIN_MAP_POINTS} are needed")
        index = core_attr("ScanIndex")
        # buckets of about four map points; None without the extension (numpy ICP then)
        self.index = None if index is None else index(np.ascontiguousarray(self.points), 2 * c.map_cell)
        # Likelihood field: distance to the nearest map point on a raster, for fast seed scoring.
        from scipy.ndimage import distance_transform_edt

        self.origin = self.points.min(0) - 1.0
        cells = np.ceil((self.points.max(0) + 1.0 - self.origin) / c.map_cell).astype(int) + 1
        occupied = np.ones(cells, dtype=bool)
        idx = ((self.points - self.origin) / c.map_cell).astype(int)
        occupied[idx[:, 0], idx[:, 1]] = False
        self.field = distance_transform_edt(occupied) * c.map_cell
        # The seed score's likelihood of every cell, once per map rather than once per scored point (the same
        # element-wise exp, so the same numbers).
        self.likelihood = np.ascontiguousarray(np.exp(-0.5 * (self.field / c.sigma) ** 2))
        # Seeds everywhere the agent could stand, not only along the tour: episode starts can lie a few metres
        # off it, beyond the reach of ICP from the nearest tour position.
        lo, hi = self.points.min(0), self.points.max(0)
        gx, gz = np.meshgrid(np.arange(lo[0], hi[0], c.seed_grid), np.arange(lo[1], hi[1], c.seed_grid), indexing="ij")
        grid = np.stack([gx.ravel(), gz.ravel()], 1)
        gi = ((grid - self.origin) / c.map_cell).astype(int)
        grid = grid[self.field[gi[:, 0], gi[:, 1]] > c.seed_clearance]
        self.seeds = np.concatenate([grid, np.asarray(seed_positions, dtype=np.float64).reshape(-1, 2)])

    def _score(self, points_map: np.ndarray) -> np.ndarray:
        """Mean likelihood of (..., N, 2) map points."""
        idx = np.floor((points_map - self.origin) / self.config.map_cell).astype(int)
        ix = np.clip(idx[..., 0], 0, self.field.shape[0] - 1)
        iz = np.clip(idx[..., 1], 0, self.field.shape[1] - 1)
        return self.likelihood[ix, iz].mean(-1)

    def score_seeds_numpy(self, seeds: np.ndarray, rotated: np.ndarray) -> np.ndarray:
        """Scores (S * Y,) of every position seed (S, 2) x heading of the scan (Y, N, 2): the reference of
        `mgnav._core.score_scan_seeds`, a block of positions at a time."""
        return np.concatenate([self._score(seeds[a:a + 256, None, None, :] + rotated[None]).reshape(-1)
                               for a in range(0, len(seeds), 256)])

    def score_seeds(self, seeds: np.ndarray, rotated: np.ndarray) -> np.ndarray:
        """`score_seeds_numpy`'s numbers from the Rust core (GIL released), when the extension has it."""
        fn = core_attr("score_scan_seeds")
        if fn is None:
            return self.score_seeds_numpy(seeds, rotated)
        return fn(self.likelihood, (float(self.origin[0]), float(self.origin[1])), float(self.config.map_cell),
                  np.ascontiguousarray(seeds, dtype=np.float64), np.ascontiguousarray(rotated, dtype=np.float64))

    def _icp(self, scan_fl: np.ndarray, pose: tuple[float, float, float]) -> tuple[tuple[float, float, float], float]:
        """Refines a map pose of a robot-frame scan; returns (pose, inlier fraction): `_icp_numpy`'s steps in
        the Rust core (GIL released), when the extension has it."""
        if self.index is None:
            return self._icp_numpy(scan_fl, pose)
        c = self.config
        return self.index.icp(np.ascontiguousarray(scan_fl, dtype=np.float64), tuple(map(float, pose)), c.iterations,
                              c.match_radius, c.inlier_m, c.min_matches)

    @functools.cached_property
    def tree(self) -> cKDTree:
        """The map's k-d tree, built only when the numpy reference runs."""
        return cKDTree(self.points)

    def _icp_numpy(self, scan_fl: np.ndarray, pose: tuple[float, float, float]) -> tuple[tuple[float, float, float], float]:
        """The reference of `_icp`: point-to-point ICP with k-d tree matches."""
        c = self.config
        x, z, yaw = pose
        for _ in range(c.iterations):
            src = to_map(scan_fl, (x, z, yaw))
            dist, idx = self.tree.query(src, distance_upper_bound=c.match_radius)
            ok = np.isfinite(dist)
            if ok.sum() < c.min_matches:
                break
            a, b = src[ok], self.points[idx[ok]]
            ca, cb = a.mean(0), b.mean(0)
            hm = (a - ca).T @ (b - cb)
            phi = math.atan2(hm[0, 1] - hm[1, 0], hm[0, 0] + hm[1, 1])  # rotation of a onto b in (x, z)
            r = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
            new = r @ np.array([x, z]) + (cb - r @ ca)
            # A rotation by phi in (x, z) turns the heading by -phi (heading 0 looks along -z, 90 deg along -x).
            x, z, yaw = float(new[0]), float(new[1]), yaw - phi
        dist, _ = self.tree.query(to_map(scan_fl, (x, z, yaw)))
        return (x, z, math.atan2(math.sin(yaw), math.cos(yaw))), float(np.mean(dist < c.inlier_m))

    def global_pose(self, views) -> tuple[tuple[float, float, float], float] | None:
        """Map pose of the odometry origin from views taken turning in place: `views` are (depth, odometry pose
        (forward, left, yaw)) pairs. Returns (pose, inlier fraction) or None without enough points."""
        c = self.config
        parts = []
        for i, (depth, (f, l, yaw)) in enumerate(views):
            scan = floor_scan(depth, c, seed=i)
            cy, sy = math.cos(yaw), math.sin(yaw)
            parts.append(scan @ np.array([[cy, sy], [-sy, cy]]) + np.array([f, l]))  # into the odometry frame
        panorama = np.concatenate(parts) if parts else np.zeros((0, 2))
        if len(panorama) < 50:
            return None
        # Points alone let a wrong place win once obstacles placed after the tour hide part of the walls
        # (evaluation scenes 1000-1005, 10 obstacles: 11 of 200 starts off by 1.3-6.6 m); seeing through a wall
        # of the map does not happen at the right place.
        return self._search(panorama, self.seeds, fov_deg=360.0)

    def place_view(self, depth: np.ndarray, centres, radius: float, min_range: float | None = None) -> tuple[tuple[float, float, float], float] | None:
        """Map pose of the camera of one depth image (measured or predicted) found within `radius` metres of
        any of `centres` (M, 2), at any heading; (pose, inlier fraction), or None when the view has too few
        points, sees too little of the place (median return nearer than `min_range`, default
        `place_min_range`: a close-up of one object fits many places of a big map) or no seed lies in the
        search area."""
        scan = floor_scan(depth, self.config)
        centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        near = np.min(np.linalg.norm(self.seeds[:, None, :] - centres[None], axis=2), axis=1) <= radius
        min_range = self.config.place_min_range if min_range is None else min_range
        if len(scan) < 30 or not near.any() or np.median(np.hypot(scan[:, 0], scan[:, 1])) < min_range:
            return None
        return self._search(scan, self.seeds[near])

    def free_space_agreement(self, scan: np.ndarray, pose: tuple[float, float, float], fov_deg: float | None = None) -> float:
        """Share of the scan's bearings along which the map has no obstacle in front of what the scan sees.

        A few walls fit many places by their points alone; seeing open space where the map has a wall rules a
        place out (the negative information of a range scan). The check is one-sided, so it also holds where
        the scan sees things the map lacks (obstacles placed after the tour only shorten returns). `fov_deg`
        is the field of view the scan covers around its forward axis: one view (default) or 360 (a panorama)."""
        c = self.config
        half = math.radians(c.hfov_deg if fov_deg is None else fov_deg) / 2
        bins = max(1, round(math.degrees(2 * half) / c.free_space_bin_deg))

        def bearing_bin(angle: np.ndarray) -> np.ndarray:
            return np.clip(((angle + half) / (2 * half) * bins).astype(int), 0, bins - 1)

        seen = np.full(bins, c.max_range)
        np.minimum.at(seen, bearing_bin(np.arctan2(scan[:, 1], scan[:, 0])), np.hypot(scan[:, 0], scan[:, 1]))
        fwd, left = world_to_robot(pose, self.points)
        rng = np.hypot(fwd, left)
        a = np.arctan2(left, fwd)
        inside = (rng > 0.1) & (np.abs(a) <= half) & (rng < c.max_range)
        mb = bearing_bin(a[inside])
        blocked = np.zeros(bins, dtype=int)
        np.add.at(blocked, mb, rng[inside] < seen[mb] - c.free_space_margin)
        return float(np.mean(blocked < 2))  # one stray map point is noise, not a wall

    def _search(self, scan: np.ndarray, seeds: np.ndarray, fov_deg: float | None = None) -> tuple[tuple[float, float, float], float]:
        """Best pose of a robot-frame scan over position seeds x headings: every seed scored on the likelihood
        field, then the most distinct best-scored ones refined by ICP. A refined pose's inlier fraction is
        multiplied by its `free_space_agreement` over the `fov_deg` the scan covers."""
        c = self.config
        rng = np.random.default_rng(0)
        coarse = scan[rng.choice(len(scan), min(c.coarse_points, len(scan)), replace=False)]
        yaws = 2 * math.pi * np.arange(c.yaw_seeds) / c.yaw_seeds
        fv = np.stack([-np.sin(yaws), -np.cos(yaws)], 1)  # forward vectors (Y, 2)
        lv = np.stack([-np.cos(yaws), np.sin(yaws)], 1)
        rotated = coarse[None, :, :1] * fv[:, None, :] + coarse[None, :, 1:2] * lv[:, None, :]  # (Y, N, 2)
        scores = self.score_seeds(seeds, rotated)
        best, tried = None, []
        for flat in np.argsort(scores)[::-1]:
            s, y = divmod(int(flat), c.yaw_seeds)
            seed = (float(seeds[s, 0]), float(seeds[s, 1]), float(yaws[y]))
            # Neighbouring seeds of one peak converge to the same pose: refine only distinct ones.
            if any(math.dist(seed[:2], t[:2]) < 0.4 and abs(math.remainder(seed[2] - t[2], 2 * math.pi)) < 0.3
                   for t in tried):
                continue
            tried.append(seed)
            pose, inliers = self._icp(scan, seed)
            if best is None or inliers > best[1]:  # (the agreement is at most 1: else this pose cannot win)
                inliers *= self.free_space_agreement(scan, pose, fov_deg)
                if best is None or inliers > best[1]:
                    best = (pose, inliers)
            if len(tried) >= c.refine or best[1] >= c.accept:
                break
        return best

    def track(self, depth: np.ndarray, belief: tuple[float, float, float]) -> tuple[tuple[float, float, float], float] | None:
        """Refines the believed map pose of one view; None when the view has too few points."""
        scan = floor_scan(depth, self.config)
        if len(scan) < 30:
            return None
        return self._icp(scan, belief)


def odometry_origin(pose_now: tuple[float, float, float], odom: tuple[float, float, float]) -> tuple[float, float, float]:
    """The map pose of the odometry origin, given the map pose now and the odometry pose now."""
    from mgnav.frames import invert

    return compose(pose_now, invert(odom))
