"""`mgnav policy-eval` end to end on one evaluation scene with a tiny random policy (the figures come from
the shipped weights; this checks the loop, the files and the errors)."""

from __future__ import annotations

import json

import pytest
import torch

from mgnav.cli import main
from mgnav.policy import NavDPNetwork, PolicyConfig, save_checkpoint

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    cfg = PolicyConfig(image_size=32, token_dim=32, heads=2, depth=1, backbone_dim=16, patch_size=8, former_heads=2,
                       former_ff=32, queries_per_frame=4, horizon=6, adapter=False)
    torch.manual_seed(0)
    return save_checkpoint(NavDPNetwork(cfg), tmp_path_factory.mktemp("ckpt") / "tiny.safetensors")


def test_policy_eval_writes_episodes_and_summary(tiny_checkpoint, tmp_path, capsys):
    rc = main(["policy-eval", "--scene-seeds", "1000-1000", "--episodes", "1", "--variants", "no-adapter",
               "--checkpoint", str(tiny_checkpoint), "--max-steps", "2", "--samples", "2", "--out", str(tmp_path)])
    assert rc == 0
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    assert {(r["task"], r["variant"]) for r in rows} == {("pointgoal", "adapter-unused"), ("imagegoal", "no-adapter")}
    assert all(r["scene_seed"] == 1000 and r["steps"] <= 2 for r in rows)
    summary = json.loads((tmp_path / "summary.json").read_text())["summary"]
    assert set(summary) == {"pointgoal/adapter-unused", "imagegoal/no-adapter"}
    assert "| pointgoal/adapter-unused | 1 |" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scene-seeds", "10-12"], "seeds >= 1000"),
        (["--tasks", "objectnav"], "unknown task"),
        (["--variants", "vggt"], "unknown variant"),
        (["--variants", "adapter+view"], "use --tasks imagegoal"),
        (["--variants", "adapter+check"], "use --tasks imagegoal"),
        (["--validation", "--scene-seeds", "1000-1001"], "900-999"),
    ],
)
def test_policy_eval_bad_arguments_exit_with_one_line(args, message, tiny_checkpoint, capsys):
    assert main(["policy-eval", "--checkpoint", str(tiny_checkpoint), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
