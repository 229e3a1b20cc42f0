"""`mgnav train geometry` end to end on analytic box rooms: artefacts, resume, run mismatch, seed rules."""

from __future__ import annotations

import json

import pytest
import torch

from mgnav.cli import main
from mgnav.errors import CheckpointError, ConfigError
from mgnav.lab import train_geometry
from mgnav.policy.vggt_loading import load_geometry
from test_geometry_data import BoxRoom

ARGS = ["--scene-seeds", "0-1", "--eval-seeds", "1000", "--pairs-per-scene", "4", "--steps", "4",
        "--batch-size", "4", "--checkpoint-every", "2"]


@pytest.fixture(autouse=True)
def _box_rooms(monkeypatch):
    torch.set_num_threads(1)
    monkeypatch.setattr(train_geometry, "world_source", lambda seed, size: BoxRoom(width=5.0 + seed % 3, size=size))


def _run(out, *extra: str) -> None:
    args = train_geometry_parser().parse_args(["--out", str(out), *ARGS, *extra])
    assert train_geometry.run(args) == 0


def train_geometry_parser():
    import argparse

    parser = argparse.ArgumentParser()
    train_geometry.add_arguments(parser)
    return parser


def test_trains_evaluates_and_resumes(tmp_path, capsys):
    _run(tmp_path)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["steps"] == 4 and metrics["train_pairs"] > 0 and metrics["eval_pairs"] > 0
    assert set(metrics["model"]) == set(metrics["mean_baseline"]) and "yaw_mean_deg" in metrics["model"]
    model = load_geometry(tmp_path)
    assert model.heads_trained and model.config.image_size == 64
    log = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [2, 4]
    capsys.readouterr()
    _run(tmp_path, "--resume")  # same run again: resumes at its last step, trains nothing more
    assert "resuming from step 4" in capsys.readouterr().out
    assert len((tmp_path / "log.jsonl").read_text().splitlines()) == 2


def test_a_different_run_in_the_same_folder_is_refused(tmp_path):
    _run(tmp_path)
    with pytest.raises(CheckpointError, match="another run"):
        _run(tmp_path, "--lr", "1e-3", "--resume")
    with pytest.raises(ConfigError, match="pass --resume"):
        _run(tmp_path, "--lr", "1e-3")


def test_training_and_evaluation_seeds_never_mix(tmp_path):
    base = ["--out", str(tmp_path), "--pairs-per-scene", "2", "--steps", "1"]
    assert main(["train", "geometry", *base, "--scene-seeds", "990-1001", "--eval-seeds", "1000"]) == 2
    with pytest.raises(ConfigError, match="eval-seeds"):
        train_geometry.run(train_geometry_parser().parse_args([*base, "--scene-seeds", "0", "--eval-seeds", "5"]))


def test_augmentations_are_what_the_geometry_says():
    """Mirroring the room (x -> W - x, yaw -> -yaw) must give the flipped depth and the flipped target;
    swapping the views must give the pose of the first camera seen from the second."""
    import math

    import numpy as np

    from mgnav.lab.geometry_data import relative_pose_target

    room = BoxRoom(width=6.0, depth=5.0, size=16)
    (pa, ya), (pb, yb) = (np.array([2.0, 0.88, 1.5]), 0.4), (np.array([3.1, 0.88, 2.7]), -0.3)
    mirror = lambda p: np.array([6.0 - p[0], p[1], p[2]])  # noqa: E731
    rgb_a, d_a = room.render(pa, ya)
    rgb_b, d_b = room.render(pb, yb)
    pose = relative_pose_target(pa, ya, pb, yb)[None]
    one, no = np.array([True]), np.array([False])
    _, _, fa, fb, flipped = train_geometry.augment(rgb_a[None], rgb_b[None], d_a[None, ..., 0], d_b[None, ..., 0], pose, no, one)
    assert np.allclose(fa[0], room.render(mirror(pa), -ya)[1][..., 0], atol=1e-4)
    assert np.allclose(fb[0], room.render(mirror(pb), -yb)[1][..., 0], atol=1e-4)
    assert np.allclose(flipped[0], relative_pose_target(mirror(pa), -ya, mirror(pb), -yb), atol=1e-5)
    _, _, sa, _, swapped = train_geometry.augment(rgb_a[None], rgb_b[None], d_a[None, ..., 0], d_b[None, ..., 0], pose, one, no)
    assert np.allclose(sa[0], d_b[..., 0]) and np.allclose(swapped[0], relative_pose_target(pb, yb, pa, ya), atol=1e-5)
    assert not math.isclose(float(swapped[0, 0]), float(pose[0, 0]))
