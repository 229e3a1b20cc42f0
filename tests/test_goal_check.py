"""The goal-view check: its network, files, pairs, labels, threshold calibration and trainer."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
import torch

from mgnav.errors import CheckpointError, ConfigError, InvalidInputError
from mgnav.lab.goal_check_data import KINDS, PairPlan, labels, scene_pairs
from mgnav.lab.train_goal_check import calibrate
from mgnav.perception.goal_check import GoalCheck, GoalCheckConfig, load_goal_check, save_goal_check

TINY = GoalCheckConfig(image_size=32, widths=(4, 8, 8, 8), hidden=8)


def _images(n: int, size: int = 48, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (n, size, size, 3), dtype=np.uint8)


def test_a_check_answers_a_probability_and_the_goal_cameras_pose_for_any_image_size():
    torch.manual_seed(0)
    model = GoalCheck(TINY)
    views = _images(3)
    out = model.check_batch(views, _images(1, 80)[0])  # one goal image of another size for every view
    assert len(out) == 3 and all(0.0 < r.probability < 1.0 and -math.pi <= r.goal_turn <= math.pi for r in out)
    single = model.check(views[1], _images(1, 80)[0])
    assert math.isclose(single.probability, out[1].probability, rel_tol=1e-5)  # batch-invariant (eval mode)
    with pytest.raises(InvalidInputError, match="uint8"):
        model.check(views[0].astype(np.float32), views[0])
    with pytest.raises(InvalidInputError, match="goal images"):
        model.check_batch(views, _images(2))
    with pytest.raises(InvalidInputError, match="threshold"):
        GoalCheckConfig(threshold=1.0)


def test_a_saved_check_loads_with_its_config_and_a_foreign_file_is_refused(tmp_path):
    torch.manual_seed(1)
    model = GoalCheck(TINY.__class__(**{**TINY.__dict__, "threshold": 0.7}))
    path = save_goal_check(model, tmp_path)
    back = load_goal_check(tmp_path)  # a folder holding the shipped name
    assert back.config == model.config and back.config.threshold == 0.7
    v, g = _images(2), _images(2, seed=1)
    a, b = model.check_batch(v, g), back.check_batch(v, g)
    assert all(abs(x.probability - y.probability) < 2e-2 for x, y in zip(a, b))  # fp16 weights
    (tmp_path / "bad.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot read"):
        load_goal_check(tmp_path / "bad.safetensors")
    with pytest.raises(CheckpointError, match="not found"):
        load_goal_check(tmp_path / "missing.safetensors")
    assert path.is_file()


def test_pairs_of_a_scene_are_fixed_by_its_seed_and_labelled_by_distance_and_heading():
    plan = PairPlan(goals_per_scene=2, near=2, approach=2, turned=1, elsewhere=2, size=32)
    a, b = scene_pairs(1, plan), scene_pairs(1, plan)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert a["goal"].shape == (2, 32, 32, 3) and len(a["view"]) == len(a["kind"]) == 2 * plan.per_goal
    near = a["kind"] == KINDS.index("near")
    assert np.all(a["distance"][near] < 1.0)  # within the near radius, so within 1 m on the floor
    target, weight = labels(a)
    # a near view facing the goal's way is a positive; a turned one never is
    assert np.all(target[near & (np.degrees(np.abs(a["turn"])) <= 45)] == 1)
    assert np.all(target[a["kind"] == KINDS.index("turned")] == 0)
    assert np.all(weight[target == 1] == 1)
    fake = {"distance": np.array([0.5, 1.1, 2.0, 0.5, np.inf]), "turn": np.radians([10.0, 0.0, 0.0, 120.0, 0.0])}
    t, w = labels(fake)
    assert t.tolist() == [1, 0, 0, 0, 0] and w.tolist() == [1, 0, 1, 1, 1]  # 1.1 m: neither


def test_around_views_stand_past_and_beside_the_goal_and_are_negatives():
    plan = PairPlan(goals_per_scene=2, near=1, approach=1, turned=1, elsewhere=1, around=3, size=32)
    a = scene_pairs(1, plan)
    around = a["kind"] == KINDS.index("around")
    assert around.sum() == 2 * 3 and len(a["view"]) == 2 * plan.per_goal
    dist = np.linalg.norm(a["goal_fl"][around], axis=1)  # the goal camera's distance on the floor
    assert np.all((dist >= 1.2 - 1e-4) & (dist <= 2.5 + 1e-4)) and np.all(a["distance"][around] >= dist - 1e-4)
    target, weight = labels(a)
    assert np.all(target[around] == 0) and np.all(weight[around] == 1)  # past 1.3 m: a stop there is wrong
    # without them, the pairs are the ones drawn before the kind existed
    plain = scene_pairs(1, PairPlan(goals_per_scene=1, near=1, approach=1, turned=1, elsewhere=1, size=32))
    assert not (plain["kind"] == KINDS.index("around")).any()
    assert np.array_equal(plain["view"], a["view"][:4])  # (the first goal's other views come first)


def test_another_robots_pairs_are_its_delivered_camera_and_cached_apart(tmp_path):
    from mgnav.lab.goal_check_data import ensure_pairs
    from mgnav.lab.training import delivered_camera

    camera = delivered_camera("habitat-hm3d-iin", (32, 32))
    plain = PairPlan(goals_per_scene=1, near=1, approach=1, turned=1, elsewhere=1, size=32)
    tall = PairPlan(goals_per_scene=1, near=1, approach=1, turned=1, elsewhere=1, size=32, camera=camera)
    a, b = ensure_pairs(tmp_path, [1], plain, "plain"), ensure_pairs(tmp_path, [1], tall, "tall")
    assert len(list(tmp_path.glob("pairs_*.npz"))) == 2  # one shard each: a camera never reads another's pairs
    assert a["view"].shape == b["view"].shape == (4, 32, 32, 3)
    # the goals seen from a 1.31 m camera at 42 degrees
    assert not np.array_equal(a["goal"], b["goal"])


def test_the_calibrated_threshold_is_the_lowest_that_keeps_the_precision():
    prob = np.array([0.95, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4])
    target = np.array([1, 1, 1, 0, 1, 0, 0], dtype=np.float32)
    weight = np.ones(7, np.float32)
    assert calibrate(prob, target, weight, 0.99) == pytest.approx(0.8)  # below 0.8 a negative gets in
    assert calibrate(prob, target, weight, 0.75) == pytest.approx(0.6)  # 4 of 5 at 0.6
    weight[3] = 0  # a view left out of the loss does not count against it
    assert calibrate(prob, target, weight, 0.99) == pytest.approx(0.6)


def test_the_trainer_refuses_a_threshold_calibrated_on_its_own_training_scenes(tmp_path):
    from mgnav.lab import train_goal_check as trainer

    parser = argparse.ArgumentParser()
    trainer.add_arguments(parser)
    with pytest.raises(ConfigError, match="overlap"):
        trainer.run(parser.parse_args(["--scene-seeds", "0-950", "--out", str(tmp_path / "run")]))
    with pytest.raises(ConfigError, match="precision"):
        trainer.run(parser.parse_args(["--precision", "1.5", "--out", str(tmp_path / "run")]))


def test_a_goal_is_called_near_only_after_patience_views_in_a_row():
    from mgnav.perception.goal_check import GoalCheckStop, GoalCheckResult

    class Scripted:
        config = GoalCheckConfig(threshold=0.6)

        def __init__(self, probs):
            self.probs = iter(probs)

        def check(self, rgb, goal):
            return GoalCheckResult(next(self.probs), (1.0, 0.0), 0.0)

    stop = GoalCheckStop(Scripted([0.7, 0.2, 0.7, 0.65, 0.9]), _images(1)[0], patience=2)
    assert [stop.update(None) for _ in range(4)] == [False, False, False, True]  # a dip starts the count again
    assert stop.threshold == 0.6 and stop.last.probability == 0.65
    assert GoalCheckStop(Scripted([0.5]), _images(1)[0], patience=1, threshold=0.4).update(None)
    with pytest.raises(InvalidInputError, match="patience"):
        GoalCheckStop(Scripted([]), _images(1)[0], patience=0)
