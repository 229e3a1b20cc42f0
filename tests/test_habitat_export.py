"""`mgnav export habitat`: valid glTF (checked with pygltflib), no walkable roofs, semantic ids that match the
episode files, and the same free space as the built-in scene on its 5 cm grid."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from mgnav.habitat.datasets import check_habitat_dataset, from_habitat
from mgnav.habitat.export import export_habitat, free_space_agreement
from mgnav.sim import SceneConfig, generate_scene

pygltflib = pytest.importorskip("pygltflib")

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


@pytest.fixture(scope="module")
def scene():
    return generate_scene(1001, SceneConfig(min_rooms=3, max_rooms=4))


@pytest.fixture(scope="module")
def exported(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("habitat_export")
    summary = export_habitat(scene, out, episodes=3)
    return out, summary


def read_glb(path):
    """Parse a .glb with pygltflib and check it as a validator would; returns {attribute: [arrays]} per primitive."""
    gltf = pygltflib.GLTF2.load_from_bytes(path.read_bytes())
    assert gltf.asset.version == "2.0"
    blob = gltf.binary_blob()
    assert blob is not None and len(gltf.buffers) == 1 and gltf.buffers[0].byteLength <= len(blob)

    def accessor(i):
        acc = gltf.accessors[i]
        view = gltf.bufferViews[acc.bufferView]
        assert view.byteOffset + view.byteLength <= gltf.buffers[view.buffer].byteLength
        dtype, width = _COMPONENTS[acc.componentType], _WIDTH[acc.type]
        start = view.byteOffset + (acc.byteOffset or 0)
        assert (acc.byteOffset or 0) + acc.count * width * np.dtype(dtype).itemsize <= view.byteLength
        data = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start).reshape(acc.count, width)
        if acc.min is not None:
            assert np.allclose(data.min(0), acc.min, atol=1e-5) and np.allclose(data.max(0), acc.max, atol=1e-5)
        return data

    prims = []
    for mesh in gltf.meshes:
        for prim in mesh.primitives:
            pos = accessor(prim.attributes.POSITION)
            assert gltf.accessors[prim.attributes.POSITION].min is not None  # required for POSITION
            idx = accessor(prim.indices).ravel()
            assert idx.max() < len(pos) and len(idx) % 3 == 0
            normals = accessor(prim.attributes.NORMAL)
            assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-3)
            uv = accessor(prim.attributes.TEXCOORD_0)
            assert len(uv) == len(pos)
            assert prim.material is not None and prim.material < len(gltf.materials)
            prims.append({"position": pos, "indices": idx.reshape(-1, 3), "normal": normals})
    for tex in gltf.textures:
        image = gltf.images[tex.source]
        assert image.mimeType in ("image/png", "image/jpeg") and image.bufferView is not None
    return gltf, prims


def test_glb_files_are_valid_gltf_y_up_without_roofs(exported, scene):
    out, _ = exported
    gltf, prims = read_glb(out / "stages" / f"{scene.scene_id}.glb")
    assert gltf.textures, "the stage is textured"
    pts = np.concatenate([p["position"] for p in prims])
    assert pts[:, 1].min() == pytest.approx(0.0, abs=1e-4) and pts[:, 1].max() == pytest.approx(scene.wall_height, abs=1e-3)
    for p in prims:  # every face looking up is floor: nothing walkable above it
        tri = p["position"][p["indices"]]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        up = n[:, 1] > 0.9 * np.linalg.norm(n, axis=1)
        assert np.allclose(tri[up][..., 1], 0.0, atol=1e-4)
        # winding agrees with the stored normals (front faces point where the renderer looks from)
        assert (np.einsum("ij,ij->i", n, p["normal"][p["indices"][:, 0]]) > 0).all()
    for path in sorted((out / "objects").glob("*.glb")):
        _, prims = read_glb(path)
        pts = np.concatenate([p["position"] for p in prims])
        assert pts[:, 1].min() >= -1e-4  # object frames stand on the floor


def test_semantic_ids_match_episode_files(exported, scene):
    out, summary = exported
    assert summary["episodes"] == {"imagenav": 3, "instance-imagenav": 3}
    semantic = json.loads((out / "semantics" / f"{scene.scene_id}.semantic.json").read_text())["objects"]
    configs = {json.loads(p.read_text())["semantic_id"]: p for p in (out / "objects").glob("*.object_config.json")}
    assert set(configs) == {int(k) for k in semantic} and len(configs) == len(scene.objects)
    lines = (out / "semantics" / f"{scene.scene_id}.semantic.txt").read_text().splitlines()
    assert lines[0] == "HM3D Semantic Annotations" and len(lines) == len(scene.objects) + 1
    data = json.loads(gzip.decompress((out / "episodes" / "instance_imagenav.json.gz").read_bytes()))
    check_habitat_dataset(data, "InstanceImageNav-v1")
    for ep in data["episodes"]:
        sid = ep["goal_object_id"]
        assert sid in configs and semantic[str(sid)]["category"] == ep["object_category"]
        assert scene.objects[semantic[str(sid)]["object_id"]].category == ep["object_category"]
    ours = from_habitat(data)
    assert all(scene.objects[e.goal.object_id].category == e.goal.object_category for e in ours)
    instance = json.loads((out / "scenes" / f"{scene.scene_id}.scene_instance.json").read_text())
    assert len(instance["object_instances"]) == len(scene.objects) and instance["translation_origin"] == "asset_local"
    assert data["episodes"][0]["scene_id"].endswith(f"scenes/{scene.scene_id}.scene_instance.json")
    config = json.loads((out / "mgnav.scene_dataset_config.json").read_text())
    assert set(config) == {"stages", "objects", "scene_instances"}


def test_exported_geometry_has_the_builtin_free_space(exported, scene):
    out, _ = exported
    agreement = free_space_agreement(out, scene)
    assert agreement["iou"] >= 0.995, agreement
    assert agreement["only_export"] + agreement["only_builtin"] <= 0.005 * agreement["cells"]


def test_export_command_refuses_a_bad_seed(tmp_path):
    import argparse

    from mgnav.errors import InvalidInputError
    from mgnav.habitat import cli_export

    parser = argparse.ArgumentParser()
    cli_export.add_arguments(parser)
    args = parser.parse_args(["habitat", "-1", "--out", str(tmp_path / "x")])
    with pytest.raises(InvalidInputError, match="scene seed must be a non-negative integer, got -1"):
        cli_export.run(args)
