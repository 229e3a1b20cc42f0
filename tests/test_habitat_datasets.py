"""habitat-lab's dataset layouts: our files pass a schema of habitat-lab's classes and load with habitat-lab's own
dataset code where it is installed; habitat files (HM3D / MP3D paths included) map onto our episodes."""

from __future__ import annotations

import copy
import gzip
import json

import pytest

from mgnav.errors import EpisodeError
from mgnav.habitat.datasets import (
    HABITAT_SCHEMA, SEMANTIC_ID_OFFSET, check_habitat_dataset, from_habitat, load_episode_file, to_habitat,
)
from mgnav.sim import SceneConfig, World, generate_episodes, generate_scene, save_episodes

import _habitat_lab

TASKS = ("imagenav", "instance-imagenav")


@pytest.fixture(scope="module")
def episodes():
    with World(generate_scene(1001, SceneConfig(min_rooms=3, max_rooms=4)), resolution=64) as world:
        return {t: generate_episodes(t, [world], 4, seed=0, progress=False) for t in TASKS}


@pytest.fixture(scope="module")
def habitat_lab():
    lab = _habitat_lab.load()
    if lab is None:
        pytest.skip("habitat-lab is not importable here (pip install --no-deps habitat-lab==0.3.320260507 ...; docs/habitat.md)")
    return lab


@pytest.mark.parametrize("task", TASKS)
def test_written_files_pass_the_schema_and_round_trip(episodes, task):
    eps = episodes[task]
    layout, data = to_habitat(eps)
    data = json.loads(json.dumps(data))  # as a file holds it
    check_habitat_dataset(data, layout)
    assert layout == ("PointNav-v1" if task == "imagenav" else "InstanceImageNav-v1")
    for ep in data["episodes"]:
        assert "scene_seed" not in ep and ep["info"]["mgnav"]["scene_seed"] == 1001
        assert ep["scene_id"].startswith("data/scene_datasets/mgnav/")
    back = from_habitat(data)
    assert [e.to_dict() for e in back] == [e.to_dict() for e in eps]


def test_instance_layout_goals_are_top_level_and_h_w(episodes):
    eps = episodes["instance-imagenav"]
    _, data = to_habitat(eps)
    for d, ep in zip(data["episodes"], eps):
        assert d["goals"] == [] and d["goal_object_id"] == ep.goal.object_id + SEMANTIC_ID_OFFSET
        goal = data["goals"][f"mgnav_01001.scene_instance.json_{d['goal_object_id']}"]
        params = goal["image_goals"][d["goal_image_id"]]
        w, h = ep.image_goal.image_dimensions
        assert params["image_dimensions"] == [h, w]
        assert params["frame_coverage"] == ep.image_goal.object_coverage < 1.0
        assert all(set(v) == {"agent_state", "iou"} for v in goal["view_points"])
    assert data["category_to_task_category_id"]["bed"] == 0


def test_schema_rejects_what_habitat_lab_rejects(episodes, tmp_path):
    _, data = to_habitat(episodes["instance-imagenav"])
    bad = copy.deepcopy(data)
    bad["episodes"][0]["scene_seed"] = 1001
    with pytest.raises(EpisodeError, match="unknown keys scene_seed"):
        check_habitat_dataset(bad, "InstanceImageNav-v1")
    bad = copy.deepcopy(data)
    del next(iter(bad["goals"].values()))["view_points"][0]["iou"]
    with pytest.raises(EpisodeError, match="lacks iou"):
        check_habitat_dataset(bad, "InstanceImageNav-v1")
    # the project's own layout is not a habitat dataset (the complaint of issue 19)
    save_episodes(tmp_path / "ours.json", episodes["imagenav"])
    ours = json.loads((tmp_path / "ours.json").read_text())
    with pytest.raises(EpisodeError):
        check_habitat_dataset(ours, "PointNav-v1")


def test_episodes_cli_writes_habitat_layout_and_eval_reads_it(tmp_path):
    from mgnav.cli import main

    out = tmp_path / "iin.json.gz"
    assert main(["episodes", "--task", "instance-imagenav", "--scene-seeds", "1001", "--episodes", "2",
                 "--resolution", "64", "--format", "habitat", "--out", str(out)]) == 0
    data = json.loads(gzip.decompress(out.read_bytes()))
    check_habitat_dataset(data, "InstanceImageNav-v1")
    eps = load_episode_file(out)  # what `mgnav eval --episodes-file` calls
    assert len(eps) == 2 and {e.scene_id for e in eps} == {"mgnav_01001"} and eps[0].task == "instance-imagenav"


def _hm3d_dataset(scene_id: str) -> dict:
    """The layout of habitat's published InstanceImageNav HM3D files (values made up)."""
    goal_key = f"{scene_id.rsplit('/', 1)[1].split('.')[0]}_42"
    goal = {"position": [1.0, 0.5, 2.0], "radius": None, "object_id": 42, "object_name": "bed_42", "object_name_id": None,
            "object_category": "bed", "room_id": None, "room_name": None,
            "view_points": [{"agent_state": {"position": [1.5, 0.0, 2.0], "rotation": [0.0, 0.7071, 0.0, 0.7071]}, "iou": 0.31}],
            "image_goals": [{"position": [1.5, 1.31, 2.0], "rotation": [0.0, 0.7071, 0.0, 0.7071], "hfov": 42.0,
                             "image_dimensions": [640, 360], "frame_coverage": 0.42, "object_coverage": 0.87}],
            "object_surface_area": 3.2}
    ep = {"episode_id": "0", "scene_id": scene_id, "scene_dataset_config": "data/scene_datasets/hm3d/hm3d_annotated_basis.scene_dataset_config.json",
          "additional_obj_config_paths": [], "start_position": [3.0, 0.0, 1.0], "start_rotation": [0.0, 0.0, 0.0, 1.0],
          "info": {"geodesic_distance": 2.5, "euclidean_distance": 2.1}, "goals": [], "start_room": None, "shortest_paths": None,
          "goal_object_id": 42, "goal_image_id": 0, "object_category": "bed"}
    return {"episodes": [ep], "goals": {goal_key: goal}, "category_to_task_category_id": {"bed": 0}}


def test_hm3d_and_mp3d_files_name_the_missing_scene(tmp_path):
    hm3d = _hm3d_dataset("hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb")
    with pytest.raises(EpisodeError, match="TEEsavR23oF.*docs/habitat.md"):
        from_habitat(hm3d)
    path = tmp_path / "mp3d.json.gz"
    mp3d = {"episodes": [{"episode_id": "7", "scene_id": "mp3d/2azQ1b91cZZ/2azQ1b91cZZ.glb", "start_position": [0.0, 0.0, 0.0],
                          "start_rotation": [0.0, 0.0, 0.0, 1.0], "info": {"geodesic_distance": 4.0},
                          "goals": [{"position": [3.0, 0.0, 0.0], "radius": None}]}]}
    path.write_bytes(gzip.compress(json.dumps(mp3d).encode()))
    with pytest.raises(EpisodeError, match="2azQ1b91cZZ"):
        load_episode_file(path)
    # mapped onto a built-in scene, both load: dimensions (H, W) -> (W, H), semantic id -> object id
    ep = from_habitat(hm3d, scene_map={"TEEsavR23oF": 1000})[0]
    assert (ep.scene_id, ep.task, ep.goal.object_id, ep.image_goal.image_dimensions) == ("mgnav_01000", "instance-imagenav", 41, [360, 640])
    assert ep.difficulty == "easy" and ep.success_points().shape == (1, 3)
    pn = from_habitat(mp3d, scene_map={"2azQ1b91cZZ": 1002})[0]
    assert pn.task == "imagenav" and pn.difficulty == "medium" and pn.image_goal.position[1] == pytest.approx(0.88)
    assert pn.image_goal.rotation == from_habitat(mp3d, scene_map={"2azQ1b91cZZ": 1002})[0].image_goal.rotation


def test_schema_matches_habitat_lab_classes(habitat_lab):
    attr = habitat_lab.attr
    for name, cls in habitat_lab.classes.items():
        fields = [f for f in attr.fields(cls) if f.init]
        names = {f.alias if getattr(f, "alias", None) else f.name for f in fields}
        # required: no default, or a None default refused by not_none_validator
        required = {f.name for f in fields if f.default is attr.NOTHING or (f.default is None and f.validator is not None)}
        ours_req, ours_opt = HABITAT_SCHEMA[name]
        assert set(ours_req) | set(ours_opt) == names, name
        assert set(ours_req) == required, name


@pytest.mark.parametrize("task", TASKS)
def test_habitat_lab_loads_our_files(episodes, habitat_lab, task):
    _, data = to_habitat(episodes[task])
    text = json.dumps(data)
    if task == "imagenav":
        ds = habitat_lab.PointNavDatasetV1()
        ds.from_json(text, scenes_dir="/data/scenes")
        assert [e.goals[0].position for e in ds.episodes] == [e.goal.position for e in episodes[task]]
        assert ds.episodes[0].scene_id == "/data/scenes/mgnav/scenes/mgnav_01001.scene_instance.json"
    else:
        ds = habitat_lab.InstanceImageNavDatasetV1()
        ds.from_json(text)
        for hab, ours in zip(ds.episodes, episodes[task]):
            goal = hab.goals[0]
            assert int(goal.object_id) == ours.goal.object_id + SEMANTIC_ID_OFFSET
            assert len(goal.view_points) == len(ours.goal.view_points)
            assert list(goal.image_goals[hab.goal_image_id].image_dimensions) == ours.image_goal.image_dimensions[::-1]
        again = json.loads(ds.to_json())  # habitat's own writer
        assert set(again["goals"]) == set(data["goals"])


def test_episodes_of_one_object_share_its_goal(episodes):
    first = episodes["instance-imagenav"][0]
    second = copy.deepcopy(first)
    second.episode_id = "second"
    second.goal.image_goals[0].rotation = [0.0, 1.0, 0.0, 0.0]  # another camera on the same object
    _, data = to_habitat([first, second])
    assert len(data["goals"]) == 1 and len(next(iter(data["goals"].values()))["image_goals"]) == 2
    assert [e["goal_image_id"] for e in data["episodes"]] == [0, 1]
    back = from_habitat(data)
    assert back[0].image_goal == first.image_goal and back[1].image_goal == second.image_goal
