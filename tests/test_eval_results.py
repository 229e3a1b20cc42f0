import json

import pytest

from mgnav.errors import ConfigError, ResultsError
from mgnav.eval.config import EvalConfig, parse_seeds
from mgnav.eval.results import ResultsFolder, summarize
from mgnav.eval.tables import discover, render


def record(ep, success=1.0, spl=0.5):
    return {"scene_id": "scene-1000", "episode_id": str(ep), "success": success, "spl": spl, "soft_spl": spl,
            "distance_to_goal": 0.5, "steps": 10, "collisions": 0, "path_length": 3.0, "time_s": {"policy": 0.1}}


def test_resume_skips_done_and_repairs_torn_line(tmp_path):
    cfg = {"task": "imagenav", "variant": "full"}
    folder = ResultsFolder.open(tmp_path, cfg)
    folder.append(record(0))
    folder.append(record(1))
    folder.append(record(1))  # duplicate key: ignored
    # a kill -9 in the middle of a write leaves a torn last line
    with open(tmp_path / "episodes.jsonl", "ab") as fh:
        fh.write(b'{"scene_id": "scene-1000", "episode_id": "2", "succ')
    again = ResultsFolder.open(tmp_path, cfg)
    assert again.done == {("scene-1000", "0"), ("scene-1000", "1")}
    again.append(record(2, success=0.0, spl=0.0))
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(l)["episode_id"] for l in lines] == ["0", "1", "2"]
    summary = again.write_summary()
    assert summary["episodes"] == 3 and summary["sr"] == pytest.approx(200 / 3)
    assert json.loads((tmp_path / "summary.json").read_text())["spl"] == pytest.approx(100 / 3)


def test_refuses_to_mix_configurations(tmp_path):
    ResultsFolder.open(tmp_path, {"task": "imagenav", "variant": "full"})
    with pytest.raises(ResultsError, match="variant: folder has 'full', this run has 'object-only'"):
        ResultsFolder.open(tmp_path, {"task": "imagenav", "variant": "object-only"})


def test_summary_of_nothing_is_zero():
    assert summarize([]) == {"episodes": 0, "sr": 0.0, "spl": 0.0, "soft_spl": 0.0}


def test_parse_seeds_and_config_checks():
    assert parse_seeds("1000-1002,1005") == [1000, 1001, 1002, 1005]
    for bad in ("", "a-b", "1005-1000"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)
    with pytest.raises(ConfigError, match="unknown variant 'fancy'"):
        EvalConfig(variant="fancy")
    with pytest.raises(ConfigError, match="training scenes"):
        EvalConfig(scene_seeds=(3,))
    with pytest.raises(ConfigError, match="unknown task"):
        EvalConfig(task="objectnav")


def test_tables_pick_matching_runs(tmp_path):
    base = EvalConfig(task="instance-imagenav", scene_seeds=(1000,)).to_json()
    for variant, success in (("full", 1.0), ("policy-only", 0.0)):
        folder = ResultsFolder.open(tmp_path / variant, {**base, "variant": variant})
        folder.append(record(0, success=success, spl=success * 0.8))
    text = render(discover([tmp_path]))
    assert "| InstanceImageNav | MG-Nav | SMG (RGB) | 100.0 / 80.0 |" in text
    assert "| InstanceImageNav | Foundation policy (ours, NavDP-style) | -- | 0.0 / 0.0 |" in text
    assert "| ImageNav | MG-Nav | SMG (RGB) | - / - |" in text
    with pytest.raises(ResultsError):
        discover([tmp_path / "missing"])


def test_ablation_rows_are_compared_on_common_episodes(tmp_path):
    base = EvalConfig(task="instance-imagenav", scene_seeds=(1000,)).to_json()
    full = ResultsFolder.open(tmp_path / "full", {**base, "variant": "full"})
    full.append(record(0, success=1.0, spl=1.0))
    full.append(record(1, success=0.0, spl=0.0))
    ablation = ResultsFolder.open(tmp_path / "kf", {**base, "variant": "keyframe-only"})
    ablation.append(record(0, success=0.0, spl=0.0))
    text = render(discover([tmp_path]), ["ablation"])
    # the full row is summarised on episode 0 only, the one both runs finished
    assert "| Retrieval | Global + instance | yes | Global+Object | yes | 1.0 | 0.5 | 100.0 / 100.0 | 1 |" in text
    assert "| Retrieval | Global match only | yes | Global | yes | 1.0 | 0.5 | 0.0 / 0.0 | 1 |" in text


def test_placement_table_compares_the_two_last_legs(tmp_path):
    base = EvalConfig(task="imagenav", scene_seeds=(1000,)).to_json()
    for placement, successes in (("none", (0.0, 1.0)), ("depth", (1.0, 1.0, 1.0))):
        folder = ResultsFolder.open(tmp_path / placement, {**base, "goal_placement": placement})
        for i, s in enumerate(successes):
            folder.append(record(i, success=s, spl=s))
    text = render(discover([tmp_path]), ["placement"])
    assert "| ImageNav | image-goal policy (paper) | 50.0 / 50.0 | 2 |" in text
    assert "| ImageNav | goal placement, else policy (ours) | 100.0 / 100.0 | 2 |" in text
    assert "| InstanceImageNav | image-goal policy (paper) | - / - | 0 |" in text
    with pytest.raises(ConfigError, match="unknown goal placement"):
        EvalConfig(goal_placement="magic")


def test_auto_goal_placement_resolves_per_task_and_is_stored_resolved():
    assert EvalConfig(task="imagenav").goal_placement == "view"
    assert EvalConfig(task="instance-imagenav").goal_placement == "object"
    assert EvalConfig(task="instance-imagenav", goal_placement="depth").to_json()["goal_placement"] == "depth"
    # A folder's stored config reads back to the same, resolved value.
    again = EvalConfig.from_json(EvalConfig(task="imagenav").to_json())
    assert again.goal_placement == "view"
    assert EvalConfig(goal_placement="local").uses_depth and EvalConfig(task="imagenav").uses_depth
    assert not EvalConfig(task="instance-imagenav").uses_depth  # the goal-object watch needs no depth model
    assert not EvalConfig(task="imagenav", variant="policy-only").uses_depth
    assert EvalConfig(task="imagenav", variant="policy-only").goal_placement == "none"
    with pytest.raises(ConfigError, match="no effect on the policy-only"):
        EvalConfig(task="imagenav", variant="policy-only", goal_placement="depth")
