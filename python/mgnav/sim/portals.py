"""Which rooms the camera can possibly see: conservative portal culling through doorways, seen from above.

Walls run floor to ceiling and a doorway is the only opening, so any ray from the eye that reaches another room
crosses the doorway's centre-line segment. Starting from the room(s) holding the eye with the camera's horizontal
view wedge, each doorway narrows the wedge to the angles it subtends and the traversal continues into the next
room while the wedge is not empty. Every room a visible pixel can belong to is returned (it may return more);
the renderer hides the rest, which TinyRenderer then skips.
"""

from __future__ import annotations

import math

import numpy as np

from mgnav.sim.layout import WALL_THICKNESS
from mgnav.sim.scene import Scene

NEAR_DOOR = 0.35  # an eye this close to a doorway sees through it at any angle
_MAX_DEPTH = 10


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class PortalGraph:
    def __init__(self, scene: Scene) -> None:
        self.rooms = [r.bounds for r in scene.rooms]
        self.doors = []  # (room a, room b, endpoint 1 (2,), endpoint 2 (2,))
        for d in scene.doors:
            x, z = d.center
            h = d.width / 2
            p, q = ((x - h, z), (x + h, z)) if d.axis == "x" else ((x, z - h), (x, z + h))
            self.doors.append((d.a, d.b, np.array(p), np.array(q)))
        self.by_room: dict[int, list[int]] = {}
        for k, (a, b, _, _) in enumerate(self.doors):
            self.by_room.setdefault(a, []).append(k)
            self.by_room.setdefault(b, []).append(k)

    def rooms_of(self, x: float, z: float) -> list[int]:
        m = WALL_THICKNESS
        return [i for i, (x0, z0, x1, z1) in enumerate(self.rooms) if x0 - m <= x <= x1 + m and z0 - m <= z <= z1 + m]

    def visible_rooms(self, eye_xz: np.ndarray, yaw: float, half_angle: float) -> set[int] | None:
        """Rooms possibly visible from `eye_xz` looking along `yaw` with horizontal half-angle `half_angle`
        (radians, < pi/2); None when the eye is in no room (callers then draw everything)."""
        start = self.rooms_of(float(eye_xz[0]), float(eye_xz[1]))
        if not start:
            return None
        seen: set[int] = set(start)
        stack = [(r, -half_angle, half_angle, (r,)) for r in start]
        while stack:
            room, lo, hi, path = stack.pop()
            if len(path) > _MAX_DEPTH:
                continue
            for k in self.by_room.get(room, []):
                a, b, p, q = self.doors[k]
                nxt = b if a == room else a
                if nxt in path:
                    continue
                window = self._through(eye_xz, yaw, p, q, lo, hi)
                if window is None:
                    continue
                seen.add(nxt)
                stack.append((nxt, window[0], window[1], path + (nxt,)))
        return seen

    @staticmethod
    def _through(eye: np.ndarray, yaw: float, p: np.ndarray, q: np.ndarray, lo: float, hi: float) -> tuple[float, float] | None:
        """The part of the wedge [lo, hi] (angles left of the view direction) that passes the segment p-q."""
        seg = q - p
        t = float(np.clip(np.dot(eye - p, seg) / float(np.dot(seg, seg)), 0.0, 1.0))
        if float(np.linalg.norm(eye - (p + t * seg))) < NEAR_DOOR:
            return (lo, hi)
        angles = []
        for e in (p, q):
            d = e - eye
            # heading of direction d: yaw looks along (-sin, -cos); angle measured counter-clockwise seen from above
            heading = math.atan2(-d[0], -d[1])
            angles.append(_wrap(heading - yaw))
        a1, a2 = sorted(angles)
        if a2 - a1 > math.pi:  # the segment passes behind the eye: be conservative
            return (lo, hi)
        new_lo, new_hi = max(lo, a1), min(hi, a2)
        if new_lo >= new_hi:
            return None
        return (new_lo, new_hi)


def horizontal_half_angle(hfov_deg: float, vfov_deg: float, pitch: float) -> float | None:
    """Half-angle of the view frustum projected on the floor plane; None when pitch makes it unbounded."""
    th = math.tan(math.radians(hfov_deg) / 2)
    tv = math.tan(math.radians(vfov_deg) / 2)
    denom = math.cos(abs(pitch)) - math.sin(abs(pitch)) * tv
    if denom <= 1e-3:
        return None
    return min(math.atan(th / denom) * 1.02 + 1e-3, math.pi / 2 - 1e-3)
