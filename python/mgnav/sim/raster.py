"""The Rust rasterizer of a world (`mgnav._core.Rasterizer`): the default renderer, TinyRenderer's look.

`RasterRenderer` has `SceneRenderer`'s interface (render, add_part, remove_body, set_culling, close) and its
images: the same box meshes and pybullet's cylinder hull, the same light, the same sample grid, the same
instance ids (object parts carry their object's id, structure -1). Rooms no doorway lets the camera see are
hidden with the same portal graph; the rest is frustum-culled per part in Rust. `render_into` writes one frame
into caller-owned buffers with a camera given per call (an RGB and a depth camera with different intrinsics are
two calls); `render` keeps a set of buffers per camera and returns fresh copies, as SceneRenderer does.

`RENDERERS` names the choices ("rust", the default, and "pybullet", the TinyRenderer reference) and
`make_renderer` builds either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from mgnav._core import Rasterizer
from mgnav.errors import InvalidInputError
from mgnav.sim.portals import PortalGraph, horizontal_half_angle
from mgnav.sim.render import LIGHT, CameraConfig, SceneRenderer, room_containing
from mgnav.sim.scene import Part, Scene
from mgnav.sim.textures import texture_image

RENDERERS: tuple[str, ...] = ("rust", "pybullet")
DEFAULT_RENDERER = "rust"


def check_renderer(name: object) -> str:
    if name not in RENDERERS:
        raise InvalidInputError(f"renderer must be one of {', '.join(RENDERERS)}, got {name!r}")
    return str(name)


@lru_cache(maxsize=256)
def _texture(name: str) -> np.ndarray:
    image = texture_image(name)
    image.flags.writeable = False
    return image


@dataclass
class Frame:
    """Caller-owned output of one camera: rgb (H, W, 3) uint8, depth (H, W, 1) float32, instance (H, W) int32."""

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray

    @classmethod
    def empty(cls, camera: CameraConfig) -> Frame:
        h, w = camera.height, camera.width
        return cls(np.empty((h, w, 3), np.uint8), np.empty((h, w, 1), np.float32), np.empty((h, w), np.int32))


class RasterRenderer:
    """A scene in the Rust rasterizer; renders RGB, depth and instance ids in one pass."""

    def __init__(self, scene: Scene, camera: CameraConfig | None = None) -> None:
        self.camera = camera or CameraConfig()
        self._raster: Rasterizer | None = Rasterizer(LIGHT["direction"], LIGHT["ambient"], LIGHT["diffuse"])
        self._textures: dict[str, int] = {}
        self._portals = PortalGraph(scene)
        self._frames: dict[CameraConfig, Frame] = {}
        self.culling = True
        # SceneRenderer's creation order, so equal depths resolve the same way (the first part drawn wins)
        for obj in scene.objects:
            for part in obj.parts:
                self.add_part(part, instance=obj.id, room=obj.room)
        for part in scene.walls + scene.surfaces:
            self.add_part(part, instance=-1, room=room_containing(scene, part.center))

    @property
    def raster(self) -> Rasterizer:
        if self._raster is None:
            raise InvalidInputError("this renderer is closed")
        return self._raster

    def _texture_id(self, name: str | None) -> int:
        if name is None:
            return -1
        if name not in self._textures:
            self._textures[name] = self.raster.add_texture(_texture(name))
        return self._textures[name]

    def add_part(self, part: Part, instance: int, room: int | None = None) -> int:
        """Add `part`; returns its handle. `instance` -1 marks structure; `room` None keeps it drawn from every room."""
        mat = part.material
        tex = self._texture_id(mat.texture)
        r = -1 if room is None else int(room)
        if part.shape == "box":
            return self.raster.add_box(part.center, part.half_extents, part.yaw, mat.color, tex, max(mat.tile, 1e-3),
                                       list(part.hidden_faces), instance, r)
        return self.raster.add_cylinder(part.center, part.radius, part.half_height, mat.color, tex, instance, r)

    def remove_body(self, body: int) -> None:
        self.raster.remove(body)

    def set_culling(self, enabled: bool) -> None:
        """Culling only saves time: images are the same either way (tested)."""
        self.culling = bool(enabled)

    def _visible_rooms(self, camera: CameraConfig, eye: np.ndarray, yaw: float, pitch: float) -> list[int] | None:
        if not self.culling:
            return None
        half = horizontal_half_angle(camera.hfov, camera.vfov, pitch)
        if half is None:
            return None
        rooms = self._portals.visible_rooms(np.array([eye[0], eye[2]]), yaw, half)
        return None if rooms is None else sorted(rooms)

    def render_into(self, frame: Frame, eye: np.ndarray, yaw: float, pitch: float = 0.0, camera: CameraConfig | None = None) -> Frame:
        """Render into `frame` (its shapes must match `camera`, default this renderer's) and return it."""
        cam = camera or self.camera
        e = (float(eye[0]), float(eye[1]), float(eye[2]))
        rooms = self._visible_rooms(cam, np.asarray(e), float(yaw), float(pitch))
        self.raster.render(e, float(yaw), float(pitch), cam.width, cam.height, float(cam.hfov), cam.near, cam.far, cam.max_depth,
                           frame.rgb, frame.depth, frame.instance, rooms, self.culling)
        return frame

    def render(self, eye: np.ndarray, yaw: float, pitch: float = 0.0, camera: CameraConfig | None = None) -> dict[str, np.ndarray]:
        """SceneRenderer.render: rgb uint8 (H, W, 3), depth float32 (H, W, 1), instance int32 (H, W), fresh arrays."""
        cam = camera or self.camera
        frame = self._frames.get(cam)
        if frame is None:
            frame = self._frames[cam] = Frame.empty(cam)
        self.render_into(frame, eye, yaw, pitch, cam)
        return {"rgb": frame.rgb.copy(), "depth": frame.depth.copy(), "instance": frame.instance.copy()}

    def close(self) -> None:
        self._raster = None
        self._frames.clear()


def make_renderer(name: str, scene: Scene, camera: CameraConfig | None = None) -> Any:
    """The renderer called `name` ("rust" or "pybullet") over `scene`."""
    if check_renderer(name) == "pybullet":
        return SceneRenderer(scene, camera)
    return RasterRenderer(scene, camera)


def reference_views(scene: Scene, per_room: int = 3) -> list[tuple[np.ndarray, float, float]]:
    """(eye, yaw, pitch) of the fixed views the two renderers are held together on (tests/test_sim_raster.py,
    scripts/renderer_agreement.py): each room's centre at the built-in camera's height, turned evenly, pitches
    -0.3 / 0 / 0.25 in turn."""
    from mgnav.embodiment import DEFAULT

    views = []
    for room in scene.rooms:
        cx, cz = room.center
        for k in range(per_room):
            yaw = -math.pi + 2 * math.pi * (k + 0.37 * room.id) / per_room
            views.append((np.array([cx, DEFAULT.sensor_height, cz]), yaw, (-0.3, 0.0, 0.25)[k % 3]))
    return views
