"""The pybullet rendering side of a world: one DIRECT client, bodies built from a `Scene`, a y-up camera.

Rendering uses pybullet's CPU TinyRenderer. Boxes are meshes whose texture coordinates are in metres divided
by the material's tile size, so a floor tiles its texture instead of stretching one image over the room;
cylinders are pybullet primitives. The segmentation buffer (body ids) is mapped to instance ids through a
lookup table: object parts map to their object's id, walls and surfaces to -1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from mgnav.embodiment import DEFAULT as _ROBOT
from mgnav.errors import InvalidInputError
from mgnav.sim.portals import PortalGraph, horizontal_half_angle
from mgnav.sim.scene import Part, Scene
from mgnav.sim.textures import texture_path

MIN_RESOLUTION, MAX_RESOLUTION = 16, 1024
# The light of every rendering (TinyRenderer's arguments; the Rust rasterizer takes the same): direction
# (normalised by both), ambient and diffuse coefficients; no specular, no shadows.
LIGHT = {"direction": (0.4, 1.0, 0.3), "ambient": 0.62, "diffuse": 0.42}


@dataclass(frozen=True)
class CameraConfig:
    width: int = _ROBOT.depth_width
    height: int = _ROBOT.depth_height
    hfov: float = _ROBOT.depth_hfov  # degrees
    near: float = 0.05
    far: float = 40.0  # clipping plane of the renderer
    max_depth: float = _ROBOT.max_depth  # depth readings are clipped here, as Habitat's depth sensor

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not MIN_RESOLUTION <= v <= MAX_RESOLUTION:
                raise InvalidInputError(f"camera {name} must be an integer in [{MIN_RESOLUTION}, {MAX_RESOLUTION}], got {v!r}")
        if not 10.0 <= float(self.hfov) <= 170.0:
            raise InvalidInputError(f"hfov must be in [10, 170] degrees, got {self.hfov!r}")
        if not 0 < self.near < self.max_depth <= self.far:
            raise InvalidInputError(f"need 0 < near < max_depth <= far, got {self.near}, {self.max_depth}, {self.far}")

    @property
    def vfov(self) -> float:
        half = math.radians(self.hfov) / 2
        return math.degrees(2 * math.atan(math.tan(half) * self.height / self.width))

    def intrinsics(self) -> np.ndarray:
        """3x3 pinhole matrix (pixels) of this camera."""
        fx = self.width / 2 / math.tan(math.radians(self.hfov) / 2)
        fy = self.height / 2 / math.tan(math.radians(self.vfov) / 2)
        return np.array([[fx, 0, self.width / 2], [0, fy, self.height / 2], [0, 0, 1]], dtype=np.float64)


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by `yaw` about +y."""
    return (0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2))


def _box_mesh(h: tuple[float, float, float], tile: float, hidden: tuple[str, ...] = ()) -> tuple[list, list, list, list]:
    """Vertices, indices, uvs, normals of a box with half extents h; uvs are metres / tile on each face."""
    verts, idx, uvs, normals = [], [], [], []
    axes = np.eye(3)
    for k in range(3):
        for sign in (1.0, -1.0):
            if f"{'+' if sign > 0 else '-'}{'xyz'[k]}" in hidden:
                continue
            n = axes[k] * sign
            a, b = axes[(k + 1) % 3], axes[(k + 2) % 3]
            if sign < 0:
                a, b = b, a
            c = n * h[k]
            ha, hb = float(np.dot(np.abs(a), h)), float(np.dot(np.abs(b), h))
            base = len(verts)
            for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                verts.append((c + a * sa * ha + b * sb * hb).tolist())
                uvs.append([(sa * ha + ha) / tile, (sb * hb + hb) / tile])
                normals.append(n.tolist())
            idx += [base, base + 1, base + 2, base, base + 2, base + 3]
    return verts, idx, uvs, normals


def room_containing(scene: Scene, center: tuple[float, float, float]) -> int | None:
    """The room whose wall lines strictly contain the point (walls and surfaces sit inside their room)."""
    for room in scene.rooms:
        x0, z0, x1, z1 = room.bounds
        if x0 < center[0] < x1 and z0 < center[2] < z1:
            return room.id
    return None


def _part_corners(part: Part) -> np.ndarray:
    """The 8 corners (8, 3) of the part's oriented bounding box in world coordinates."""
    hx, hy, hz = part.half_extents
    yaw = part.yaw if part.shape == "box" else 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                lx, ly, lz = sx * hx, sy * hy, sz * hz
                out.append((part.center[0] + lx * c + lz * s, part.center[1] + ly, part.center[2] - lx * s + lz * c))
    return np.asarray(out)


class SceneRenderer:
    """Owns a pybullet DIRECT client holding the scene's bodies; renders RGB, depth and instance ids."""

    def __init__(self, scene: Scene, camera: CameraConfig | None = None) -> None:
        self.camera = camera or CameraConfig()
        self.client = pb.connect(pb.DIRECT)
        self._textures: dict[str, int] = {}
        self._instance_of_body: dict[int, int] = {}
        self._lut = np.full(1, -1, dtype=np.int32)
        self._lut_dirty = False
        # frustum culling state: bodies outside the view get alpha 0, which TinyRenderer skips entirely
        self._rgba: dict[int, list[float]] = {}
        self._corners: dict[int, np.ndarray] = {}
        self._hidden: set[int] = set()
        self._corner_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._room_of_body: dict[int, int] = {}
        self._portals = PortalGraph(scene)
        self.culling = True
        self._projection = pb.computeProjectionMatrixFOV(
            fov=self.camera.vfov, aspect=self.camera.width / self.camera.height,
            nearVal=self.camera.near, farVal=self.camera.far, physicsClientId=self.client,
        )
        # front-to-back-ish creation order: TinyRenderer draws bodies in order and rejects hidden pixels by depth
        # before shading them, so objects (usually in front) go first, then walls, then floors and ceilings
        for obj in scene.objects:
            for part in obj.parts:
                self.add_part(part, instance=obj.id, room=obj.room)
        for part in scene.walls + scene.surfaces:
            self.add_part(part, instance=-1, room=room_containing(scene, part.center))

    # ---- bodies ---------------------------------------------------------------------------------------------

    def _texture(self, name: str) -> int:
        if name not in self._textures:
            self._textures[name] = pb.loadTexture(str(texture_path(name)), physicsClientId=self.client)
        return self._textures[name]

    def add_part(self, part: Part, instance: int, room: int | None = None) -> int:
        """Create a visual-only body for `part`; returns its body id. `instance` -1 marks structure; `room` (the
        room the part stands in) lets portal culling hide it, None keeps it a candidate from everywhere."""
        rgba = [*part.material.color, 1.0]
        if part.shape == "box":
            v, i, uv, n = _box_mesh(part.half_extents, max(part.material.tile, 1e-3), part.hidden_faces)
            shape = pb.createVisualShape(pb.GEOM_MESH, vertices=v, indices=i, uvs=uv, normals=n, rgbaColor=rgba, physicsClientId=self.client)
            orientation = yaw_quaternion(part.yaw)
        else:
            shape = pb.createVisualShape(pb.GEOM_CYLINDER, radius=part.radius, length=2 * part.half_height, rgbaColor=rgba, physicsClientId=self.client)
            orientation = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # pybullet cylinders run along z
        body = pb.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, basePosition=part.center, baseOrientation=orientation, physicsClientId=self.client)
        if part.material.texture is not None:
            pb.changeVisualShape(body, -1, textureUniqueId=self._texture(part.material.texture), physicsClientId=self.client)
        self._instance_of_body[body] = instance
        self._rgba[body] = rgba
        self._corners[body] = _part_corners(part)
        if room is not None:
            self._room_of_body[body] = room
        self._corner_cache = None
        self._lut_dirty = True
        return body

    def remove_body(self, body: int) -> None:
        pb.removeBody(body, physicsClientId=self.client)
        self._instance_of_body.pop(body, None)
        self._rgba.pop(body, None)
        self._corners.pop(body, None)
        self._room_of_body.pop(body, None)
        self._hidden.discard(body)
        self._corner_cache = None
        self._lut_dirty = True

    def _rebuild_lut(self) -> None:
        # index 0 is the background (-1 + 1); body b sits at b + 1
        size = max(self._instance_of_body, default=0) + 2
        lut = np.full(size, -1, dtype=np.int32)
        for body, inst in self._instance_of_body.items():
            lut[body + 1] = inst
        self._lut = lut
        self._lut_dirty = False

    # ---- camera ---------------------------------------------------------------------------------------------

    def render(self, eye: np.ndarray, yaw: float, pitch: float = 0.0) -> dict[str, np.ndarray]:
        """Render from camera position `eye` (3,), heading `yaw` and `pitch` (radians, up positive)."""
        cam = self.camera
        fwd = (-math.sin(yaw) * math.cos(pitch), math.sin(pitch), -math.cos(yaw) * math.cos(pitch))
        eye_t = (float(eye[0]), float(eye[1]), float(eye[2]))
        target = (eye_t[0] + fwd[0], eye_t[1] + fwd[1], eye_t[2] + fwd[2])
        up = (math.sin(yaw) * math.sin(pitch), math.cos(pitch), math.cos(yaw) * math.sin(pitch))
        view = pb.computeViewMatrix(eye_t, target, up, physicsClientId=self.client)
        if self.culling:
            self._cull(np.asarray(eye_t), np.asarray(fwd), np.asarray(up), yaw, pitch)
        _, _, rgba, zbuf, seg = pb.getCameraImage(
            cam.width, cam.height, view, self._projection, renderer=pb.ER_TINY_RENDERER, shadow=0,
            lightDirection=LIGHT["direction"], lightAmbientCoeff=LIGHT["ambient"], lightDiffuseCoeff=LIGHT["diffuse"], lightSpecularCoeff=0.0,
            physicsClientId=self.client,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(cam.height, cam.width)
        depth = cam.far * cam.near / (cam.far - (cam.far - cam.near) * zbuf)
        np.minimum(depth, cam.max_depth, out=depth)
        if self._lut_dirty:
            self._rebuild_lut()
        seg = np.asarray(seg, dtype=np.int64).reshape(cam.height, cam.width)
        instance = self._lut[np.clip(seg + 1, 0, len(self._lut) - 1)]
        return {"rgb": np.ascontiguousarray(rgba[:, :, :3]), "depth": depth[:, :, None], "instance": instance}

    def set_culling(self, enabled: bool) -> None:
        """Turn culling on or off; off shows every body again (the plain pybullet rendering)."""
        self.culling = bool(enabled)
        if not self.culling:
            for body in list(self._hidden):
                pb.changeVisualShape(body, -1, rgbaColor=self._rgba[body], physicsClientId=self.client)
            self._hidden.clear()

    def _cull(self, eye: np.ndarray, fwd: np.ndarray, up: np.ndarray, yaw: float, pitch: float) -> None:
        """Hide bodies in rooms no doorway lets the camera see (portals.py) or whose box lies wholly outside one
        frustum plane; show the others. Conservative: a body that may cover a pixel is always drawn, so images
        are identical with and without culling (tested)."""
        if self._corner_cache is None:
            ids = np.fromiter(self._corners, dtype=np.int64, count=len(self._corners))
            corners = np.stack([self._corners[int(b)] for b in ids]) if len(ids) else np.zeros((0, 8, 3))
            rooms = np.array([self._room_of_body.get(int(b), -1) for b in ids], dtype=np.int64)
            self._corner_cache = (ids, corners, rooms)
        ids, corners, rooms = self._corner_cache
        if not len(ids):
            return
        right = np.cross(fwd, up)
        rel = corners - eye
        z = rel @ fwd
        x = rel @ right
        y = rel @ up
        tx = math.tan(math.radians(self.camera.hfov) / 2) * 1.02  # a hair wider: rounding never drops a pixel
        ty = math.tan(math.radians(self.camera.vfov) / 2) * 1.02
        outside = (
            (z < self.camera.near * 0.5).all(1)
            | (x > tx * z).all(1)
            | (x < -tx * z).all(1)
            | (y > ty * z).all(1)
            | (y < -ty * z).all(1)
        )
        half = horizontal_half_angle(self.camera.hfov, self.camera.vfov, pitch)
        visible = None if half is None else self._portals.visible_rooms(eye[[0, 2]], yaw, half)
        if visible is not None:
            outside |= (rooms >= 0) & ~np.isin(rooms, np.fromiter(visible, dtype=np.int64))
        was_hidden = np.fromiter((int(b) in self._hidden for b in ids), dtype=bool, count=len(ids)) if self._hidden else np.zeros(len(ids), bool)
        for k in np.flatnonzero(outside != was_hidden).tolist():  # only bodies whose state changes cost a call
            body = int(ids[k])
            if outside[k]:
                pb.changeVisualShape(body, -1, rgbaColor=[*self._rgba[body][:3], 0.0], physicsClientId=self.client)
                self._hidden.add(body)
            else:
                pb.changeVisualShape(body, -1, rgbaColor=self._rgba[body], physicsClientId=self.client)
                self._hidden.discard(body)

    def close(self) -> None:
        if self.client >= 0:
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:
                pass
            self.client = -1
