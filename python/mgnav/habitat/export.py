"""`export_habitat`: a built-in scene as a habitat-sim scene dataset.

Layout of the output folder (habitat-sim's SceneDataset conventions; paths in the configs are relative)::

    mgnav.scene_dataset_config.json           where stages, objects and scene instances are
    stages/mgnav_01000.glb                    walls, floors, ceilings (textured, y up, -z forward)
    stages/mgnav_01000.stage_config.json
    objects/mgnav_01000_obj_012.glb           one asset per object instance, in its own frame (origin on the
    objects/mgnav_01000_obj_012.object_config.json    floor at the object's footprint centre), semantic_id = id + 1
    scenes/mgnav_01000.scene_instance.json    the stage and every object placed (translation_origin asset_local)
    semantics/mgnav_01000.semantic.txt        HM3D-style map: semantic id, colour, "category", room
    semantics/mgnav_01000.semantic.json       the same as JSON, with the project's object and category ids
    episodes/imagenav.json.gz                 habitat-lab PointNav-v1 layout (mgnav.habitat.datasets)
    episodes/instance_imagenav.json.gz        habitat-lab InstanceImageNav-v1 layout

Faces the scene marks hidden (the tops of walls, the upper side of ceilings, the undersides of floors: no camera
sees them) are left out, and so are the undersides of objects standing on the floor: a navmesh built from the
stage then has no walkable roof. Geometry is the scene's own boxes and cylinders (24 sides), world coordinates
equal to habitat's (y up, floor at y = 0), so episode positions need no conversion.
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.habitat.datasets import SCENE_DATASET, SEMANTIC_ID_OFFSET, save_habitat_episodes
from mgnav.sim.categories import CATEGORIES
from mgnav.sim.scene import Material, Part, Scene

CYLINDER_SIDES = 24
_FLOOR_EPS = 0.01  # an object part whose bottom is this close to the floor has an invisible underside


@dataclass
class MeshData:
    """Triangles of one material: vertices (V, 3), faces (F, 3), uvs (V, 2), normals (V, 3)."""

    vertices: list[np.ndarray] = field(default_factory=list)
    faces: list[np.ndarray] = field(default_factory=list)
    uvs: list[np.ndarray] = field(default_factory=list)
    normals: list[np.ndarray] = field(default_factory=list)
    count: int = 0

    def add(self, v: np.ndarray, f: np.ndarray, uv: np.ndarray, n: np.ndarray) -> None:
        self.vertices.append(v)
        self.faces.append(f + self.count)
        self.uvs.append(uv)
        self.normals.append(n)
        self.count += len(v)


def _rot_y(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _box(part: Part, drop: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    from mgnav.sim.render import _box_mesh  # the renderer's own box, so both show the same faces and UVs

    v, i, uv, n = _box_mesh(part.half_extents, max(part.material.tile, 1e-3), tuple(part.hidden_faces) + drop)
    r = _rot_y(part.yaw)
    verts = np.asarray(v, dtype=np.float64).reshape(-1, 3) @ r.T + np.asarray(part.center)
    return verts, np.asarray(i, dtype=np.int64).reshape(-1, 3), np.asarray(uv, dtype=np.float64).reshape(-1, 2), np.asarray(n, dtype=np.float64).reshape(-1, 3) @ r.T


def _cylinder(part: Part, bottom: bool) -> tuple[np.ndarray, ...]:
    r, h, tile = part.radius, part.half_height, max(part.material.tile, 1e-3)
    cx, cy, cz = part.center
    a = np.linspace(0.0, 2 * math.pi, CYLINDER_SIDES + 1)
    ring = np.stack([np.cos(a), np.zeros_like(a), -np.sin(a)], 1)  # counter-clockwise seen from +y
    verts, faces, uvs, normals = [], [], [], []
    side_lo, side_hi = ring * r + [cx, cy - h, cz], ring * r + [cx, cy + h, cz]
    k = len(a)
    verts += [side_lo, side_hi]
    uvs += [np.stack([a * r / tile, np.zeros_like(a)], 1), np.stack([a * r / tile, np.full_like(a, 2 * h / tile)], 1)]
    normals += [ring, ring]
    for j in range(CYLINDER_SIDES):
        faces += [[j, j + 1, k + j + 1], [j, k + j + 1, k + j]]
    caps = [(cy + h, 1.0)] + ([(cy - h, -1.0)] if bottom else [])
    for y, sign in caps:
        base = sum(len(x) for x in verts)
        centre = np.array([[cx, y, cz]])
        rim = ring[:-1] * r + [cx, y, cz]
        verts += [centre, rim]
        uvs += [np.array([[0.5, 0.5]]), 0.5 + 0.5 * np.stack([ring[:-1, 0], ring[:-1, 2]], 1)]
        normals += [np.array([[0.0, sign, 0.0]]), np.tile([0.0, sign, 0.0], (CYLINDER_SIDES, 1))]
        for j in range(CYLINDER_SIDES):
            p, q = base + 1 + j, base + 1 + (j + 1) % CYLINDER_SIDES
            faces.append([base, p, q] if sign > 0 else [base, q, p])
    return np.concatenate(verts), np.asarray(faces, dtype=np.int64), np.concatenate(uvs), np.concatenate(normals)


def part_mesh(part: Part, on_floor_hidden: bool = False) -> tuple[np.ndarray, ...]:
    """World-frame triangles of one part; `on_floor_hidden` also drops the underside of a part on the floor."""
    on_floor = on_floor_hidden and part.center[1] - part.half_extents[1] <= _FLOOR_EPS
    if part.shape == "box":
        return _box(part, ("-y",) if on_floor else ())
    return _cylinder(part, bottom=not on_floor)


def _material_key(m: Material) -> tuple:
    return (tuple(round(c, 4) for c in m.color), m.texture)


def build_glb(parts: list[Part], origin: np.ndarray, on_floor_hidden: bool) -> bytes:
    """A binary glTF of `parts` (vertices relative to `origin`), one primitive per material, textures embedded."""
    import trimesh
    from PIL import Image

    from mgnav.sim.textures import texture_path

    groups: dict[tuple, tuple[Material, MeshData]] = {}
    for p in parts:
        key = _material_key(p.material)
        if key not in groups:
            groups[key] = (p.material, MeshData())
        v, f, uv, n = part_mesh(p, on_floor_hidden)
        if len(f):
            groups[key][1].add(v - origin, f, uv, n)
    scene = trimesh.Scene()
    for k, (mat, data) in enumerate(groups.values()):
        if not data.faces:
            continue
        image = Image.open(texture_path(mat.texture)).convert("RGB") if mat.texture else None
        material = trimesh.visual.material.PBRMaterial(
            name=f"material_{k}", baseColorFactor=[*(float(c) for c in mat.color), 1.0], baseColorTexture=image,
            metallicFactor=0.0, roughnessFactor=1.0, doubleSided=False)
        mesh = trimesh.Trimesh(
            vertices=np.concatenate(data.vertices), faces=np.concatenate(data.faces),
            vertex_normals=np.concatenate(data.normals),
            visual=trimesh.visual.TextureVisuals(uv=np.concatenate(data.uvs), material=material), process=False)
        scene.add_geometry(mesh, geom_name=f"mesh_{k}", node_name=f"mesh_{k}")
    if not scene.geometry:
        raise InvalidInputError("nothing to export: every face of these parts is hidden")
    return scene.export(file_type="glb", include_normals=True)


# ---- the dataset ----------------------------------------------------------------------------------------------


def object_name(scene: Scene, obj_id: int) -> str:
    return f"{scene.scene_id}_obj_{obj_id:03d}"


def _color(semantic_id: int) -> str:
    rng = np.random.default_rng(semantic_id)
    return "".join(f"{int(v):02X}" for v in rng.integers(0, 256, 3))


def _scene(scene: int | Scene) -> Scene:
    from mgnav.sim.generate import generate_scene

    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, bool) or not isinstance(scene, (int, np.integer)) or scene < 0:
        raise InvalidInputError(f"scene seed must be a non-negative integer, got {scene!r}")
    return generate_scene(int(scene))


def export_habitat(scene: int | Scene, out: str | os.PathLike[str], episodes: int = 10, episode_seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """Write a built-in scene (its seed, or a Scene) as a habitat-sim scene dataset into `out`; returns a summary."""
    from mgnav.io_utils import atomic_write_bytes, atomic_write_text
    from mgnav.sim.episodes import generate_episodes
    from mgnav.sim.world import World

    if episodes < 0:
        raise InvalidInputError(f"episodes must be >= 0, got {episodes}")
    scene = _scene(scene)
    out = Path(out)
    name = scene.scene_id
    for sub in ("stages", "objects", "scenes", "semantics", "episodes"):
        (out / sub).mkdir(parents=True, exist_ok=True)

    def write_json(path: Path, data: Any) -> None:
        atomic_write_text(path, json.dumps(data, indent=2) + "\n")

    atomic_write_bytes(out / "stages" / f"{name}.glb", build_glb(scene.walls + scene.surfaces, np.zeros(3), on_floor_hidden=False))
    write_json(out / "stages" / f"{name}.stage_config.json", {
        "render_asset": f"{name}.glb", "collision_asset": f"{name}.glb", "up": [0, 1, 0], "front": [0, 0, -1],
        "origin": [0, 0, 0], "semantic_id": 0, "requires_lighting": True})
    instances = []
    semantic: dict[str, Any] = {}
    lines = ["HM3D Semantic Annotations"]
    for obj in scene.objects:
        oname, sid = object_name(scene, obj.id), obj.id + SEMANTIC_ID_OFFSET
        origin = np.array(obj.position, dtype=np.float64)
        atomic_write_bytes(out / "objects" / f"{oname}.glb", build_glb(obj.parts, origin, on_floor_hidden=True))
        write_json(out / "objects" / f"{oname}.object_config.json", {
            "render_asset": f"{oname}.glb", "collision_asset": f"{oname}.glb", "up": [0, 1, 0], "front": [0, 0, -1],
            "semantic_id": sid, "mass": 0.0, "requires_lighting": True})
        instances.append({"template_name": oname, "translation": [float(v) for v in origin], "rotation": [1.0, 0.0, 0.0, 0.0],
                          "motion_type": "STATIC"})
        room_type = scene.rooms[obj.room].type if 0 <= obj.room < len(scene.rooms) else None
        semantic[str(sid)] = {"object_id": obj.id, "category": obj.category, "category_id": CATEGORIES.index(obj.category),
                              "room": obj.room, "room_type": room_type, "object": oname}
        lines.append(f'{sid},{_color(sid)},"{obj.category}",{obj.room}')  # HM3D: id, hex colour, "category", region
    write_json(out / "scenes" / f"{name}.scene_instance.json", {
        "stage_instance": {"template_name": f"stages/{name}"}, "translation_origin": "asset_local",
        "object_instances": instances, "default_lighting": ""})
    atomic_write_text(out / "semantics" / f"{name}.semantic.txt", "\n".join(lines) + "\n")
    write_json(out / "semantics" / f"{name}.semantic.json", {"scene": name, "scene_seed": scene.seed, "stage_semantic_id": 0,
                                                               "semantic_id_offset": SEMANTIC_ID_OFFSET, "objects": semantic})
    write_json(out / f"{SCENE_DATASET}.scene_dataset_config.json", {
        "stages": {"paths": {".json": ["stages"]}},
        "objects": {"paths": {".json": ["objects"]}},
        "scene_instances": {"paths": {".json": ["scenes"]}},
    })
    written = {}
    if episodes:
        with World(scene) as world:
            for task, fname in (("imagenav", "imagenav.json.gz"), ("instance-imagenav", "instance_imagenav.json.gz")):
                eps = generate_episodes(task, [world], episodes, seed=episode_seed, progress=progress)
                save_habitat_episodes(out / "episodes" / fname, eps)
                written[task] = len(eps)
    return {"scene": name, "out": str(out), "objects": len(scene.objects), "episodes": written}


# ---- checking the export against the built-in scene ------------------------------------------------------------


def _clip_slab(tri: np.ndarray, y0: float, y1: float) -> np.ndarray:
    """The polygon of triangle `tri` (3, 3) between the planes y = y0 and y = y1 (Sutherland-Hodgman)."""
    poly = [p for p in tri]
    for y, keep_above in ((y0, True), (y1, False)):
        out = []
        for i, p in enumerate(poly):
            q = poly[(i + 1) % len(poly)]
            pin = p[1] >= y if keep_above else p[1] <= y
            qin = q[1] >= y if keep_above else q[1] <= y
            if pin:
                out.append(p)
            if pin != qin:
                t = (y - p[1]) / (q[1] - p[1])
                out.append(p + t * (q - p))
        poly = out
        if not poly:
            break
    return np.asarray(poly).reshape(-1, 3)


def _sample_polygon_xz(poly: np.ndarray, step: float) -> np.ndarray:
    """Points (N, 2) covering the xz projection of a convex polygon: its edges, and its inside when not vertical."""
    xz = poly[:, [0, 2]]
    pts = []
    for i in range(len(xz)):
        a, b = xz[i], xz[(i + 1) % len(xz)]
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        pts.append(a + np.linspace(0, 1, n + 1)[:, None] * (b - a))
    for i in range(1, len(xz) - 1):  # fan: each sub-triangle sampled on a barycentric grid
        a, b, c = xz[0], xz[i], xz[i + 1]
        area = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) / 2
        if area < 1e-8:
            continue
        n = max(1, int(math.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a)) / step)))
        u, v = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
        m = (u + v) <= n
        u, v = u[m] / n, v[m] / n
        pts.append(a + u[:, None] * (b - a) + v[:, None] * (c - a))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def exported_triangles(out: str | os.PathLike[str], scene_id: str) -> np.ndarray:
    """World-frame triangles (T, 3, 3) of an exported scene, read back from its glb files and scene instance."""
    import trimesh

    out = Path(out)
    inst = json.loads((out / "scenes" / f"{scene_id}.scene_instance.json").read_text())
    items = [(out / "stages" / f"{scene_id}.glb", np.zeros(3))]
    items += [(out / "objects" / f"{o['template_name']}.glb", np.asarray(o["translation"], dtype=np.float64)) for o in inst["object_instances"]]
    tris = []
    for path, offset in items:
        mesh = trimesh.load(io.BytesIO(path.read_bytes()), file_type="glb", force="mesh", process=False)
        tris.append(np.asarray(mesh.triangles, dtype=np.float64) + offset)
    return np.concatenate(tris)


def free_space_agreement(out: str | os.PathLike[str], scene: int | Scene) -> dict[str, float]:
    """Rasterise the exported geometry between the floor and the robot's height on the scene's own grid, inflate it
    by the body radius, take the free component the scene's navigable space lies in, and compare it with the
    project's navigable space (`World.navigable`). Returns IoU and the cells only one side calls free."""
    from scipy import ndimage
    from scipy.spatial import cKDTree

    from mgnav.sim.world import World

    scene = _scene(scene)
    with World(scene, resolution=16) as world:
        grid, nav = world.grid, world.navigable.astype(bool)
        lo, hi, radius, res = world.grid_config.body_y_min, world.agent.height, world.agent.radius, grid.resolution
        points = []
        for tri in exported_triangles(out, scene.scene_id):
            if tri[:, 1].max() < lo or tri[:, 1].min() > hi:
                continue
            poly = _clip_slab(tri, lo, hi)
            if len(poly) >= 2:
                points.append(_sample_polygon_xz(poly, res / 4))
        # a cell is blocked when the body standing at its centre touches geometry, as the Rust occupancy says
        rows, cols = np.mgrid[0 : nav.shape[0], 0 : nav.shape[1]]
        centres = np.asarray(grid.to_world(np.stack([rows.ravel(), cols.ravel()], 1).astype(np.int64)), dtype=np.float64)
        gap, _ = cKDTree(np.concatenate(points)).query(centres, distance_upper_bound=radius + res)
        free = (gap > radius).reshape(nav.shape)
        labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
        counts = np.bincount(labels[nav], minlength=labels.max() + 1)
        counts[0] = 0
        ours = labels == int(np.argmax(counts))
    inter, union = int((ours & nav).sum()), int((ours | nav).sum())
    return {"iou": inter / max(union, 1), "cells": int(nav.sum()), "only_export": int((ours & ~nav).sum()),
            "only_builtin": int((nav & ~ours).sum()), "resolution": float(res)}


__all__ = ["export_habitat", "build_glb", "part_mesh", "exported_triangles", "free_space_agreement", "object_name"]
