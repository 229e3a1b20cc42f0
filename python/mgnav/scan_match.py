"""Metric localization on the tour's scan map: depth images cut to the agent's body height and flattened onto
the floor are aligned with a 2-D point map of the place built from the tour's depth frames.

Retrieval tells the agent *which* node it sees; this tells it *where* it stands, to a few centimetres, so node
positions from the tour can be used as point goals. At the start the agent turns in place and the whole
panorama is matched against the map (likelihood-field scoring of many seeds, then ICP on the best ones, as
AMCL-style global localization does); later single views refine the belief locally. Every result carries its
inlier fraction, and weak matches are rejected rather than trusted."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from mgnav.errors import InvalidInputError
from mgnav.frames import compose, forward_vector, left_vector


@dataclass(frozen=True)
class ScanConfig:
    hfov_deg: float = 90.0
    camera_height: float = 0.88
    band: tuple[float, float] = (0.15, 1.6)  # heights above the floor kept in a scan (m)
    max_range: float = 6.0  # farther returns are sparse and often the clipped "no return" value
    points: int = 400  # points per view after subsampling
    map_cell: float = 0.05  # the scan map keeps one point per cell of this size
    inlier_m: float = 0.08
    sigma: float = 0.1  # likelihood-field width for seed scoring (m)
    yaw_seeds: int = 12
    seed_offset: float = 0.6  # translation seeds around each tour position (m)
    refine: int = 16  # best seeds refined by ICP
    iterations: int = 15


def floor_scan(depth: np.ndarray, config: ScanConfig = ScanConfig(), seed: int = 0) -> np.ndarray:
    """(N, 2) points (forward, left) in the robot frame from a z-depth image (H, W[, 1]) in metres."""
    d = np.asarray(depth, dtype=np.float32)
    d = d[..., 0] if d.ndim == 3 else d
    if d.ndim != 2:
        raise InvalidInputError(f"depth must be (H, W) or (H, W, 1), got shape {np.shape(depth)}")
    h, w = d.shape
    f = (w / 2) / math.tan(math.radians(config.hfov_deg) / 2)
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


def build_scan_map(depths, poses, config: ScanConfig = ScanConfig()) -> np.ndarray:
    """The (M, 2) float32 floor-plane point map of a tour: every frame's scan in the map frame, one point per
    `map_cell`. `poses` are map poses (x, z, yaw) of the frames."""
    parts = [to_map(floor_scan(d, config, seed=i), tuple(p)) for i, (d, p) in enumerate(zip(depths, poses))]
    pts = np.concatenate(parts) if parts else np.zeros((0, 2))
    _, keep = np.unique(np.floor(pts / config.map_cell).astype(np.int64), axis=0, return_index=True)
    return pts[np.sort(keep)].astype(np.float32)


class ScanLocalizer:
    """Global localization and tracking of the agent on one scene's scan map."""

    def __init__(self, scan_map: np.ndarray, seed_positions: np.ndarray, config: ScanConfig = ScanConfig()) -> None:
        self.config = c = config
        self.points = np.asarray(scan_map, dtype=np.float64).reshape(-1, 2)
        if len(self.points) < 50:
            raise InvalidInputError(f"scan map has {len(self.points)} points; at least 50 are needed")
        self.tree = cKDTree(self.points)
        # Likelihood field: distance to the nearest map point on a raster, for fast seed scoring.
        from scipy.ndimage import distance_transform_edt

        self.origin = self.points.min(0) - 1.0
        cells = np.ceil((self.points.max(0) + 1.0 - self.origin) / c.map_cell).astype(int) + 1
        occupied = np.ones(cells, dtype=bool)
        idx = ((self.points - self.origin) / c.map_cell).astype(int)
        occupied[idx[:, 0], idx[:, 1]] = False
        self.field = distance_transform_edt(occupied) * c.map_cell
        seeds = np.asarray(seed_positions, dtype=np.float64).reshape(-1, 2)
        o = c.seed_offset
        ring = [(o * math.cos(a), o * math.sin(a)) for a in np.arange(6) * math.pi / 3]
        ring2 = [(2 * o * math.cos(a), 2 * o * math.sin(a)) for a in (np.arange(8) + 0.5) * math.pi / 4]
        offsets = np.array([(0.0, 0.0), *ring, *ring2])
        self.seeds = (seeds[:, None, :] + offsets[None]).reshape(-1, 2)

    def _score(self, points_map: np.ndarray) -> np.ndarray:
        """Mean likelihood of (..., N, 2) map points."""
        idx = np.floor((points_map - self.origin) / self.config.map_cell).astype(int)
        ix = np.clip(idx[..., 0], 0, self.field.shape[0] - 1)
        iz = np.clip(idx[..., 1], 0, self.field.shape[1] - 1)
        d = self.field[ix, iz]
        return np.exp(-0.5 * (d / self.config.sigma) ** 2).mean(-1)

    def _icp(self, scan_fl: np.ndarray, pose: tuple[float, float, float]) -> tuple[tuple[float, float, float], float]:
        """Refines a map pose of a robot-frame scan; returns (pose, inlier fraction)."""
        c = self.config
        x, z, yaw = pose
        for _ in range(c.iterations):
            src = to_map(scan_fl, (x, z, yaw))
            dist, idx = self.tree.query(src, distance_upper_bound=0.5)
            ok = np.isfinite(dist)
            if ok.sum() < 20:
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
        rng = np.random.default_rng(0)
        coarse = panorama[rng.choice(len(panorama), min(300, len(panorama)), replace=False)]
        yaws = 2 * math.pi * np.arange(c.yaw_seeds) / c.yaw_seeds
        # Score every (position, heading) seed at once on the likelihood field.
        fv = np.stack([-np.sin(yaws), -np.cos(yaws)], 1)  # forward vectors (Y, 2)
        lv = np.stack([-np.cos(yaws), np.sin(yaws)], 1)
        rotated = coarse[None, :, :1] * fv[:, None, :] + coarse[None, :, 1:2] * lv[:, None, :]  # (Y, N, 2)
        pts = self.seeds[:, None, None, :] + rotated[None]  # (S, Y, N, 2)
        scores = self._score(pts).reshape(-1)
        best = None
        for flat in np.argsort(scores)[::-1][: c.refine]:
            s, y = divmod(int(flat), c.yaw_seeds)
            pose, inliers = self._icp(panorama, (self.seeds[s, 0], self.seeds[s, 1], float(yaws[y])))
            if best is None or inliers > best[1]:
                best = (pose, inliers)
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
