"""The Ray backend feeds the same resumable results folder as the local pool."""

import json

import pytest

from mgnav.cli import main

pytest.importorskip("ray")


def _eval(root, *extra):
    return main(["eval", "--task", "imagenav", "--scene-seeds", "1000", "--max-steps", "14", "--encoder", "classical",
                 "--out", str(root / "res"), "--cache", str(root / "cache"), "--no-progress", *extra])


def test_ray_resumes_a_local_folder(tmp_path, capsys):
    assert _eval(tmp_path, "--episodes", "1") == 0
    assert _eval(tmp_path, "--episodes", "3", "--backend", "ray", "--workers", "2") == 0
    records = [json.loads(l) for l in (tmp_path / "res" / "episodes.jsonl").read_text().splitlines()]
    assert sorted(r["episode_id"] for r in records) == ["0", "1", "2"]
    summary = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert summary["episodes"] == 3 and summary["backend"] == "ray"
    capsys.readouterr()


def test_an_address_that_does_not_answer_is_a_clear_error(tmp_path, capsys):
    assert _eval(tmp_path, "--episodes", "1", "--backend", "ray", "--ray-address", "127.0.0.1:9") == 2
    assert "does not answer" in capsys.readouterr().err
