"""Scene generation: determinism, JSON round trip, categories, validation errors."""

from __future__ import annotations

import hashlib
import json

import pytest

from mgnav.errors import InvalidInputError, SceneError
from mgnav.sim import CATEGORIES, Scene, SceneConfig, category_id, generate_scene
from mgnav.sim.textures import texture_image


def _digest(scene: Scene) -> str:
    return hashlib.sha256(json.dumps(scene.to_dict(), sort_keys=True).encode()).hexdigest()


def test_same_seed_same_scene_and_different_seeds_differ() -> None:
    assert _digest(generate_scene(7)) == _digest(generate_scene(7))
    assert _digest(generate_scene(7)) != _digest(generate_scene(8))


def test_room_counts_categories_and_distractors_over_seeds() -> None:
    seen = set()
    duplicated = 0
    for seed in range(30):
        scene = generate_scene(seed)
        non_corridor = [r for r in scene.rooms if r.type != "corridor"]
        assert 3 <= len(non_corridor) <= 8
        assert len(scene.doors) >= len(scene.rooms) - 1  # a spanning set of doorways at least
        cats = [o.category for o in scene.objects]
        seen.update(cats)
        duplicated += any(cats.count(c) > 1 for c in set(cats))
        assert all(o.id == i for i, o in enumerate(scene.objects))
    assert len(seen) >= 20
    assert duplicated == 30  # every scene has several instances of some category


def test_json_round_trip(tmp_path) -> None:
    scene = generate_scene(3, SceneConfig(min_rooms=3, max_rooms=4))
    path = tmp_path / "scene.json"
    scene.save(path)
    again = Scene.load(path)
    assert again.to_dict() == scene.to_dict()
    assert again.object_categories() == [CATEGORIES.index(o.category) for o in scene.objects]


def test_bad_scene_files_raise_scene_error(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SceneError, match="does not parse"):
        Scene.load(bad)
    with pytest.raises(SceneError, match="does not exist"):
        Scene.load(tmp_path / "missing.json")
    data = generate_scene(1).to_dict()
    data["version"] = 99
    with pytest.raises(SceneError, match="version"):
        Scene.from_dict(data)
    data = generate_scene(1).to_dict()
    data["objects"][0]["category"] = "spaceship"
    with pytest.raises(SceneError, match="spaceship"):
        Scene.from_dict(data)
    data = generate_scene(1).to_dict()
    del data["walls"]
    with pytest.raises(SceneError, match="malformed"):
        Scene.from_dict(data)


def test_bad_seed_and_category() -> None:
    with pytest.raises(InvalidInputError):
        generate_scene(-1)
    with pytest.raises(InvalidInputError, match="unicorn"):
        category_id("unicorn")


def test_textures_are_deterministic_and_carry_pattern() -> None:
    a, b = texture_image("wood/1"), texture_image("wood/1")
    assert (a == b).all() and a.dtype.name == "uint8" and a.shape[2] == 3
    assert a.std() > 5  # not a flat colour
    assert not (texture_image("wood/2") == a).all()
    with pytest.raises(InvalidInputError):
        texture_image("lava/1")
