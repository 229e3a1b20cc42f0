"""`mgnav eval --simulator habitat` without habitat-sim: the mapping helpers pure, `HabitatEnv` and the whole
tour -> memory -> episodes flow on a test double of habitat-sim (tests/fake_habitat_sim, backed by the built-in
World), the one-line error where habitat-sim is missing; the real habitat-sim run where it imports."""

from __future__ import annotations

import gzip
import importlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mgnav.cli import main
from mgnav.embodiment import DEFAULT
from mgnav.errors import ConfigError, InvalidInputError
from mgnav.habitat import available
from mgnav.habitat.env import map_sensors, yaw_of_rotation, yaw_quaternion_coeffs
from mgnav.sim.env_protocol import EpisodeEnv

FAKE = Path(__file__).parent / "fake_habitat_sim"
SEED = 1000
HM3D_SCENE = "hm3d/val/00800-TEEsavR23oF/TEEsavR23oF.basis.glb"
REAL = available("habitat_sim")  # checked before any test puts the fake on sys.path


def _drop_habitat_sim() -> None:
    for name in [m for m in sys.modules if m == "habitat_sim" or m.startswith("habitat_sim.")]:
        del sys.modules[name]
    importlib.invalidate_caches()


@pytest.fixture
def fake_hs(monkeypatch):
    """The fake habitat_sim importable for one test (then removed, so no other test sees it)."""
    if REAL:
        pytest.skip("the real habitat-sim is installed here: the fake would shadow it")
    _drop_habitat_sim()
    monkeypatch.syspath_prepend(str(FAKE))
    import habitat_sim

    habitat_sim.LOG.clear()
    yield habitat_sim
    habitat_sim.SCENES.clear()
    _drop_habitat_sim()


# ---- pure mappings ----------------------------------------------------------------------------------------------


def test_sensor_mapping_units_and_ids():
    e = DEFAULT.replace(name="norm", normalized_depth=True, min_depth=0.5, max_depth=5.0)
    depth = np.array([[0.0, 0.5], [2.75, 9.0]], np.float32)
    raw = {"rgb": np.full((2, 2, 4), 7, np.uint8), "depth": depth, "instance": np.array([[0, 1], [5, 0]], np.uint32)}
    out = map_sensors(raw, e)
    assert out["rgb"].shape == (2, 2, 3) and out["rgb"].dtype == np.uint8
    assert out["depth"].shape == (2, 2, 1) and out["depth"].dtype == np.float32
    assert np.allclose(out["depth"][:, :, 0], [[0.0, 0.0], [0.5, 1.0]])  # clipped to 0.5-5 m, then normalised
    assert np.allclose(e.depth_to_metres(out["depth"])[:, :, 0], [[0.5, 0.5], [2.75, 5.0]])  # back to metres
    assert out["instance"].tolist() == [[-1, 0], [4, -1]] and out["instance"].dtype == np.int32  # semantic id - 1
    metric = map_sensors(raw, DEFAULT)
    assert np.allclose(metric["depth"][:, :, 0], [[0.0, 0.5], [2.75, 9.0]])
    with pytest.raises(InvalidInputError, match="no 'tour_rgb'"):
        map_sensors(raw, DEFAULT, "tour_")


@pytest.mark.parametrize("yaw", [0.0, 0.5, -2.0, math.pi - 0.01])
def test_yaw_round_trips_through_habitat_rotations(yaw):
    coeffs = yaw_quaternion_coeffs(yaw)
    assert yaw_of_rotation(coeffs) == pytest.approx(yaw)

    class Quat:  # numpy-quaternion's attributes
        x, y, z, w = coeffs

    assert yaw_of_rotation(Quat()) == pytest.approx(yaw)


def test_builtin_config_keeps_old_folders_and_refuses_habitat_options():
    from mgnav.eval.config import EvalConfig

    assert not {"simulator", "scene_dataset", "scene_map", "tour_points"} & set(EvalConfig().to_json())
    assert EvalConfig(simulator="habitat").to_json()["simulator"] == "habitat"
    with pytest.raises(ConfigError, match="for --simulator habitat"):
        EvalConfig(scene_dataset="x.json")
    with pytest.raises(ConfigError, match="unknown simulator 'unity'"):
        EvalConfig(simulator="unity")


# ---- without habitat-sim ----------------------------------------------------------------------------------------


def test_missing_habitat_sim_is_one_line(tmp_path, capsys):
    if REAL:
        pytest.skip("habitat-sim is installed here")
    _drop_habitat_sim()
    code = main(["eval", "--simulator", "habitat", "--scene-seeds", "1000", "--out", str(tmp_path / "res"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code != 0 and len(err.splitlines()) == 1
    assert "habitat-sim is not installed" in err and "conda install habitat-sim" in err and "docs/habitat.md" in err
    assert not (tmp_path / "res").exists()  # refused before the results folder is made


def test_mgnav_never_imports_habitat_sim():
    code = ("import sys, mgnav, mgnav.cli, mgnav.habitat, mgnav.habitat.env, mgnav.habitat.evaluation, mgnav.eval.worker\n"
            "assert not [m for m in sys.modules if m.startswith('habitat_sim')], 'habitat_sim imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# ---- on the fake habitat-sim ------------------------------------------------------------------------------------


def _episode(world, task="imagenav"):
    from mgnav.sim.episodes import imagenav_episode

    rng = np.random.default_rng(3)
    for k in range(20):
        ep = imagenav_episode(world, rng, f"t{k}", "easy")
        if ep is not None:
            return ep
    pytest.fail("no episode on the test scene")


def test_habitat_env_observes_and_moves_as_navenv(fake_hs):
    """Same scene, camera and episode: HabitatEnv on the fake must hand the agent what NavEnv hands it, depth
    normalised the same way, and map 0..3 onto the sim's stop / move_forward / turn_left / turn_right."""
    from mgnav.habitat.env import HabitatEnv
    from mgnav.sim import NavEnv

    e = DEFAULT.replace(name="norm", normalized_depth=True, min_depth=0.0, max_depth=10.0)
    env = HabitatEnv("mgnav_01000", embodiment=e, task="imagenav", max_steps=20)
    nav = NavEnv(task="imagenav", scene_seeds=(SEED,), embodiment=e, max_steps=20)
    try:
        assert isinstance(env, EpisodeEnv) and isinstance(nav, EpisodeEnv)
        ep = _episode(env.sim._body)
        obs, info = env.reset(seed=1, options={"episode": ep})
        ref, ref_info = nav.reset(seed=1, options={"episode": ep})
        for key in ("rgb", "instance", "imagegoal", "goal_instance", "gps", "compass"):
            assert np.array_equal(obs[key], ref[key]), key
        assert obs["depth"].shape == ref["depth"].shape and np.allclose(obs["depth"], ref["depth"], atol=1e-6)
        assert obs["depth"].max() <= 1.0 and e.depth_to_metres(obs["depth"]).max() > 1.0  # normalised, metric behind
        assert info["start_distance"] == pytest.approx(ref_info["start_distance"], abs=1e-4)
        fake_hs.LOG.clear()
        for a in (2, 1, 1, 3, 1, 0):
            obs, _, term, trunc, info = env.step(a)
            ref, _, rterm, rtrunc, ref_info = nav.step(a)
            assert np.allclose(env.state.position, nav.state.position, atol=1e-5)
            assert math.isclose(math.remainder(env.state.yaw - nav.state.yaw, 2 * math.pi), 0.0, abs_tol=1e-6)
            assert np.array_equal(obs["rgb"], ref["rgb"]) and np.allclose(obs["gps"], ref["gps"], atol=1e-5)
            for key in ("distance_to_goal", "path_length", "steps", "collisions", "called_stop", "success", "spl"):
                assert info[key] == pytest.approx(ref_info[key], abs=1e-4), key
            assert (term, trunc) == (rterm, rtrunc)
        assert [x for kind, x in fake_hs.LOG if kind == "step"] == ["turn_left", "move_forward", "move_forward", "turn_right",
                                                                     "move_forward"]  # stop never steps the sim
        with pytest.raises(InvalidInputError, match="episode is over"):
            env.step(1)
        env.reset(options={"episode": ep})
        with pytest.raises(InvalidInputError, match="not one of 0..3"):
            env.step(4)
    finally:
        env.close()
        nav.close()


def test_tour_walks_the_navmesh_with_the_sims_actions(fake_hs, tmp_path):
    from mgnav.habitat.env import HabitatEnv
    from mgnav.sim import Tour

    env = HabitatEnv("mgnav_01000", embodiment="mgnav")
    try:
        waypoints = env.tour_waypoints(2, seed=5)
        fake_hs.LOG.clear()
        tour = env.record_tour(tmp_path / "tour", points=2, seed=5)
    finally:
        env.close()
    placed = [x for kind, x in fake_hs.LOG if kind == "set_state"]
    assert len(placed) == 1 and np.allclose(placed[0], waypoints[0], atol=1e-3)  # placed once, then only actions
    steps = [x for kind, x in fake_hs.LOG if kind == "step"]
    assert set(steps) <= {"move_forward", "turn_left", "turn_right"} and len(tour) == len(steps) + 1
    again = Tour.load(tmp_path / "tour")
    pos, yaw = again.positions, again.yaws
    moved = np.linalg.norm(np.diff(pos[:, [0, 2]], axis=0), axis=1)
    turned = np.abs(np.remainder(np.diff(yaw) + math.pi, 2 * math.pi) - math.pi)
    assert moved.max() <= DEFAULT.forward_step + 1e-6 and turned.max() <= math.radians(DEFAULT.turn_angle) + 1e-6
    assert np.all((moved < 1e-9) | (turned < 1e-9))  # each frame is one action: a step or a turn
    assert np.linalg.norm((pos[-1] - waypoints[1])[[0, 2]]) <= DEFAULT.forward_step  # the walk reached the waypoint
    assert sum(again.meta["at_stop"]) == 1 + 2 * 12  # a look-around (12 x 30 degrees) at both waypoints
    depth = again.depth(len(again) - 1)
    assert depth.shape[:2] == (128, 128) and 1.0 < depth.max() <= 10.0  # metric, millimetre PNGs read back
    assert again.meta["scene_id"] == "mgnav_01000" and again.meta["scene_seed"] == SEED


def test_categories_of_an_annotated_scene_come_from_its_semantic_names(fake_hs):
    from mgnav.habitat.env import HabitatEnv
    from mgnav.sim import generate_scene

    scene = generate_scene(SEED)
    fake_hs.SCENES[HM3D_SCENE] = scene
    env = HabitatEnv(HM3D_SCENE, scene_seed=SEED)  # an HM3D name run as seed 1000: not a built-in scene
    try:
        assert env.builtin_seed is None and env.scene_seed == SEED
        assert env.instance_categories.tolist() == scene.object_categories()
    finally:
        env.close()


def _hm3d_episode_file(path: Path, n: int = 1) -> None:
    """One built-in ImageNav episode of scene 1000 in habitat-lab's layout, its scene named as an HM3D asset."""
    from mgnav.habitat.datasets import to_habitat_imagenav
    from mgnav.sim import World, generate_episodes, generate_scene

    with World(generate_scene(SEED)) as world:
        episodes = generate_episodes("imagenav", [world], n, seed=0, progress=False)
    data = to_habitat_imagenav(episodes)
    for d in data["episodes"]:
        d["scene_id"], d["scene_dataset_config"] = HM3D_SCENE, "data/scene_datasets/hm3d/hm3d_basis.scene_dataset_config.json"
        del d["info"]["mgnav"]["scene_seed"]
    with gzip.open(path, "wt") as f:
        json.dump(data, f)


RECORD_KEYS = {"scene_id": str, "episode_id": str, "task": str, "variant": str, "success": float, "spl": float,
               "soft_spl": float, "start_distance": float, "path_length": float, "steps": int, "collisions": int,
               "called_stop": bool, "memory": str, "obstacles": list, "goal_points": list, "time_s": dict,
               "trajectory": list, "estimated_trajectory": list, "node_path": list}


@pytest.mark.slow
def test_eval_runs_the_whole_flow_on_habitat(fake_hs, tmp_path, capsys):
    """`mgnav eval --simulator habitat` on an HM3D-named scene (mapped by --scene-map): the sim loads that asset,
    the tour, memory and episodes are made on it, the records have the built-in flow's fields, a rerun resumes."""
    from mgnav.habitat.datasets import load_episode_file
    from mgnav.sim import generate_scene

    episodes_file = tmp_path / "val.json.gz"
    _hm3d_episode_file(episodes_file)
    fake_hs.SCENES[HM3D_SCENE] = generate_scene(SEED)
    args = ["eval", "--simulator", "habitat", "--task", "imagenav", "--episodes", "1", "--scene-seeds", str(SEED),
            "--episodes-file", str(episodes_file), "--scene-map", f"TEEsavR23oF={SEED}", "--tour-points", "2",
            "--max-steps", "6", "--encoder", "classical", "--out", str(tmp_path / "res"), "--cache", str(tmp_path / "cache"),
            "--no-progress"]
    assert main(args) == 0, capsys.readouterr().err
    assert ("scene", HM3D_SCENE) in fake_hs.LOG  # the episode file's own scene asset, not a built-in name
    lines = (tmp_path / "res" / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 1
    rec = json.loads(lines[0])
    for key, kind in RECORD_KEYS.items():
        assert isinstance(rec[key], kind), (key, rec[key])
    (episode,) = load_episode_file(episodes_file, {"TEEsavR23oF": SEED})
    assert rec["scene_id"] == "mgnav_01000" and rec["episode_id"] == episode.episode_id
    assert rec["start_distance"] == pytest.approx(episode.geodesic_distance, abs=1e-3)  # the navmesh's geodesic
    assert 1 <= rec["steps"] <= 6 and len(rec["trajectory"]) == rec["steps"] + 1
    assert rec["success"] in (0.0, 1.0) and 0.0 <= rec["spl"] <= rec["success"]
    assert rec["memory"].startswith("memory/habitat-TEEsavR23oF-") and rec["obstacles"] == []
    assert np.allclose(rec["trajectory"][0], np.asarray(episode.start_position)[[0, 2]], atol=1e-3)
    config = json.loads((tmp_path / "res" / "config.json").read_text())
    assert config["simulator"] == "habitat" and config["scene_map"] == {"TEEsavR23oF": SEED} and config["tour_points"] == 2
    assert list((tmp_path / "cache" / "tours").glob("habitat-TEEsavR23oF-*"))
    capsys.readouterr()
    assert main(args) == 0 and len((tmp_path / "res" / "episodes.jsonl").read_text().splitlines()) == 1  # resumed


def test_habitat_flow_needs_a_dataset_for_scene_handles(fake_hs, tmp_path, capsys):
    code = main(["eval", "--simulator", "habitat", "--scene-seeds", "1000", "--encoder", "classical", "--episodes", "1",
                 "--out", str(tmp_path / "res"), "--cache", str(tmp_path / "cache"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code != 0 and len(err.splitlines()) == 1 and "needs --scene-dataset" in err
    assert main(["eval", "--scene-map", "TEEsavR23oF", "--out", str(tmp_path / "r2")]) != 0
    assert "is not NAME=SEED" in capsys.readouterr().err


# ---- on the real habitat-sim ------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.skipif(not REAL, reason="habitat-sim is not importable here (no wheel for this Python; docs/habitat.md)")
def test_eval_on_real_habitat_sim_with_an_exported_scene(tmp_path, capsys):
    from mgnav.habitat.export import export_habitat

    export_habitat(SEED, tmp_path / "mgnav", episodes=0)
    args = ["eval", "--simulator", "habitat", "--scene-dataset", str(tmp_path / "mgnav" / "mgnav.scene_dataset_config.json"),
            "--task", "imagenav", "--episodes", "1", "--scene-seeds", str(SEED), "--tour-points", "3", "--max-steps", "10",
            "--encoder", "classical", "--out", str(tmp_path / "res"), "--cache", str(tmp_path / "cache"), "--no-progress"]
    assert main(args) == 0, capsys.readouterr().err
    rec = json.loads((tmp_path / "res" / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["steps"] >= 1 and math.isfinite(rec["start_distance"])
