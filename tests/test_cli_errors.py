"""Bad input to the CLI gives one error line and exit status 2, never a traceback (issue 17's cases)."""

import numpy as np
import pytest

from mgnav.cli import main
from mgnav.frames import quaternion_from_yaw
from mgnav.posed_images import write_posed_images


@pytest.fixture
def export(tmp_path):
    n = 3
    pos = np.c_[np.arange(n) * 1.0, np.full(n, 0.88), np.zeros(n)].astype(np.float32)
    rot = np.array([quaternion_from_yaw(0.1 * i) for i in range(n)], np.float32)
    write_posed_images(tmp_path / "x", [np.zeros((8 + i, 8, 3), np.uint8) for i in range(n)], pos, rot)
    return tmp_path / "x"


def _one_line(capsys, code, argv, match):
    assert main(argv) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0] and match in err[0], err
    return err[0]


def test_build_input_errors(export, tmp_path, capsys):
    images, poses = str(export / "images"), str(export / "poses.txt")
    _one_line(capsys, 2, ["build", "--images", images, "--poses", poses, "--out", str(tmp_path / "g")],
              "images are of 3 sizes")
    (tmp_path / "latin.txt").write_bytes(b"\xe9\n")
    _one_line(capsys, 2, ["build", "--images", images, "--poses", str(tmp_path / "latin.txt"), "--out",
                          str(tmp_path / "g")], "not UTF-8")
    (tmp_path / "file").write_text("x")
    _one_line(capsys, 2, ["build", "--images", images, "--poses", poses, "--out", str(tmp_path / "file")], "is a file")
    _one_line(capsys, 2, ["build", "--images", images, "--poses", poses, "--out", "/proc/mgnav/none"], "cannot create")
    assert not (tmp_path / "g").exists()


def test_eval_ranges_are_checked_before_anything_is_allocated(tmp_path, capsys):
    out = str(tmp_path / "r")
    _one_line(capsys, 2, ["eval", "--episodes", "1000000000", "--out", out], "--episodes must be within [1, 1000000]")
    _one_line(capsys, 2, ["eval", "--scene-seeds", "1000-1000000000000", "--out", out], "at most 100000 seeds")
    _one_line(capsys, 2, ["eval", "--policy", str(tmp_path / "none.pt"), "--out", out], "none.pt")
    (tmp_path / "file").write_text("x")
    _one_line(capsys, 2, ["eval", "--episodes", "1", "--scene-seeds", "1000", "--out", str(tmp_path / "file")],
              "is a file")


def test_table_and_viz_read_a_folder_being_written(tmp_path, capsys):
    import json

    from mgnav.eval.config import EvalConfig

    (tmp_path / "config.json").write_text(json.dumps(EvalConfig(scene_seeds=(1000,)).to_json()))
    rec = {"scene_id": "mgnav_01000", "episode_id": "0", "success": 1.0, "spl": 0.5, "soft_spl": 0.5,
           "trajectory": [[0, 0], [1, 0]]}
    (tmp_path / "episodes.jsonl").write_text(json.dumps(rec) + '\n{"scene_id": "mgnav_01000", "epis')
    assert main(["table", str(tmp_path), "--tables", "main"]) == 0
    assert "100.0 / 50.0" in capsys.readouterr().out
    _one_line(capsys, 2, ["viz", "video", "--results", str(tmp_path), "--episode", "mgnav_01000:7"],
              "no finished episode mgnav_01000:7")
