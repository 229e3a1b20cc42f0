"""`mgnav eval` end to end on one tiny run: resumable, never duplicating, refusing to mix configurations;
then `mgnav table` and `mgnav viz` on its folder. Few steps per episode: this checks the harness, not SR."""

import json

import pytest

from mgnav.cli import main
from mgnav.errors import ConfigError


def _eval(root, cache, *extra):
    return main(["eval", "--task", "imagenav", "--scene-seeds", "1000", "--max-steps", "16", "--encoder", "classical",
                 "--out", str(root / "res"), "--cache", str(cache), "--no-progress", *extra])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, scene_cache):
    """A results folder with 2 finished episodes, made once: each test below also runs on its own (-k). The
    cache is the session's (conftest.py), so the scene's tour and graph are built once per session."""
    root = tmp_path_factory.mktemp("eval")
    assert _eval(root, scene_cache, "--episodes", "2") == 0
    return root


def _lines(root):
    return [json.loads(l) for l in (root / "res" / "episodes.jsonl").read_text().splitlines()]


def _check_goal_node_errors(folder, records, cache):
    """Each record's goal-node error is the floor distance from its goal node to the nearest goal point."""
    import math

    from mgnav.eval.config import EvalConfig
    from mgnav.eval.worker import EpisodeWorker

    config = EvalConfig.from_json(json.loads((folder / "config.json").read_text()))
    graph = EpisodeWorker(config, cache).scene(1000).memory.graph
    for r in records:
        at = graph.positions[r["goal_node"]]
        nearest = min(math.dist((at[0], at[2]), g) for g in r["goal_points"])
        assert r["goal_node_error"] == pytest.approx(nearest, abs=2e-3)


@pytest.mark.slow
def test_eval_resumes_and_never_repeats(run_dir, scene_cache, capsys):
    first = _lines(run_dir)[:2]
    assert {r["episode_id"] for r in first} == {"0", "1"}
    assert all(r["steps"] <= 16 and set(r["time_s"]) >= {"encoder", "pose", "world"} for r in first)
    summary = json.loads((run_dir / "res" / "summary.json").read_text())
    assert summary["episodes"] >= 2 and 0.0 <= summary["sr"] <= 100.0
    _check_goal_node_errors(run_dir / "res", first, scene_cache)
    assert summary["goal_node_within_2m"] == 50.0 * sum(r["goal_node_error"] is not None and r["goal_node_error"] <= 2
                                                        for r in first)
    assert _eval(run_dir, scene_cache, "--episodes", "3") == 0
    again = _lines(run_dir)
    assert len(again) == 3 and again[:2] == first  # the finished episodes were kept, not re-run
    ran = json.loads((run_dir / "res" / "summary.json").read_text())
    assert ran["episodes_this_run"] == 1 and ran["episodes_per_hour_this_run"] > 0
    # nothing left to do: the last run's figures stay on record
    assert _eval(run_dir, scene_cache, "--episodes", "3") == 0
    kept = json.loads((run_dir / "res" / "summary.json").read_text())
    assert kept["episodes_this_run"] == 1 and kept["episodes_per_hour_this_run"] == ran["episodes_per_hour_this_run"]
    capsys.readouterr()


@pytest.mark.slow
def test_eval_refuses_another_configuration(run_dir, scene_cache, capsys):
    before = _lines(run_dir)
    assert _eval(run_dir, scene_cache, "--episodes", "3", "--variant", "keyframe-only") == 2
    err = capsys.readouterr().err
    assert "another configuration" in err and "variant" in err
    assert _lines(run_dir) == before


@pytest.mark.slow
def test_table_and_pictures_from_the_folder(run_dir, scene_cache, capsys):
    assert main(["table", str(run_dir / "res"), "--tables", "main"]) == 0
    assert "| ImageNav | MG-Nav | SMG (RGB) |" in capsys.readouterr().out
    assert main(["viz", "episodes", "--results", str(run_dir / "res"), "--cache", str(scene_cache),
                 "--limit", "1"]) == 0
    assert len(list((run_dir / "res" / "pictures").glob("*.png"))) == 1
    video = run_dir / "episode.mp4"
    assert main(["viz", "video", "--results", str(run_dir / "res"), "--cache", str(scene_cache),
                 "--out", str(video)]) == 0
    assert video.stat().st_size > 1000


def test_bad_arguments_are_one_line_errors(tmp_path, capsys):
    assert main(["eval", "--scene-seeds", "3-4", "--out", str(tmp_path)]) == 2
    assert "training scenes" in capsys.readouterr().err
    assert main(["table", str(tmp_path / "nothing")]) == 2
    assert main(["eval", "--denoise-steps", "0", "--out", str(tmp_path)]) == 2
    assert "--denoise-steps must be 1 or more, got 0" in capsys.readouterr().err
    assert main(["eval", "--policy-every", "0", "--out", str(tmp_path)]) == 2
    assert "--policy-every must be within [1, 100] steps, got 0" in capsys.readouterr().err
    missing = str(tmp_path / "no-check")
    assert main(["eval", "--goal-check", missing, "--out", str(tmp_path)]) == 2
    assert f"--goal-check {missing!r} is neither auto, none, shipped" in capsys.readouterr().err
    from mgnav.serve.agents import ModelConfig  # mgnav serve refuses it the same way

    with pytest.raises(ConfigError, match="is neither auto, none, shipped"):
        ModelConfig(goal_check=missing)


def test_policy_speed_settings_are_part_of_the_run_only_when_set():
    from mgnav.eval.config import EvalConfig

    default = EvalConfig().to_json()
    assert "denoise_steps" not in default and "policy_every" not in default  # older folders stay the same run
    fewer = EvalConfig(denoise_steps=4, policy_every=2)
    assert fewer.to_json()["denoise_steps"] == 4 and EvalConfig.from_json(fewer.to_json()) == fewer
    assert fewer.agent_config().loop.t_local == 2


def test_the_goal_check_is_on_by_default_where_a_last_leg_uses_it_and_older_folders_ran_without():
    from mgnav.eval.config import EvalConfig

    assert EvalConfig(task="imagenav").goal_check == "shipped"
    assert EvalConfig(task="imagenav", goal_placement="none").goal_check == "none"  # the paper's last leg
    assert EvalConfig(task="instance-imagenav").goal_check == "shipped"  # the goal-object watch's fallback
    assert EvalConfig(task="instance-imagenav", goal_placement="depth").goal_check == "none"
    assert EvalConfig.from_json({"task": "instance-imagenav"}).goal_check == "none"  # written before the fallback
    assert EvalConfig(task="imagenav", goal_check="none").goal_check == "none"
    assert EvalConfig(task="imagenav").to_json()["goal_check"] == "shipped"  # the resolved value, so a resume agrees
    assert EvalConfig.from_json({"task": "imagenav"}).goal_check == "none"  # written before the check
    config = EvalConfig(task="imagenav")
    assert EvalConfig.from_json(config.to_json()) == config


def test_the_policy_sample_counts_are_recorded_and_older_folders_read_as_16_in_both_modes(tmp_path, capsys):
    from mgnav.eval.cli_eval import _sample_counts
    from mgnav.eval.config import EvalConfig

    assert EvalConfig().to_json()["policy_samples"] == [8, 16]
    assert EvalConfig.from_json({}).policy_samples == (16, 16)  # written before --policy-samples
    assert EvalConfig.from_json({"policy_samples": 8}).policy_samples == (8, 8)
    assert "policy_samples" not in EvalConfig(policy_samples=(16, 16)).to_json()  # the same run as those
    assert EvalConfig.from_json(EvalConfig().to_json()) == EvalConfig()
    assert _sample_counts("4") == (4, 4) and _sample_counts("8,16") == (8, 16)
    with pytest.raises(SystemExit):  # argparse's own exit, status 2
        main(["eval", "--policy-samples", "8,16,32", "--out", str(tmp_path / "r")])
    assert "expected K or POINT,IMAGE counts" in capsys.readouterr().err
    assert main(["eval", "--policy-samples", "0,16", "--out", str(tmp_path / "r")]) == 2
    assert "--policy-samples must be two counts (point-goal, image-goal) within [1, 256]" in capsys.readouterr().err


def test_agent_settings_by_flat_name_reach_the_agent_and_the_folder(tmp_path, capsys):
    from mgnav.eval.cli_eval import parse_agent_settings
    from mgnav.eval.config import EvalConfig

    assert "agent" not in EvalConfig().to_json()  # folders written before --agent-set stay the same run
    settings = parse_agent_settings(["object_min_similarity=0.7", "stall_steps=30", "detour=false"])
    assert settings == {"object_min_similarity": 0.7, "stall_steps": 30, "detour": False}
    config = EvalConfig(agent=settings, policy_every=2)
    agent = config.agent_config()
    assert agent.last_leg.object.min_similarity == 0.7 and agent.progress.stall_steps == 30
    assert not agent.progress.detour and agent.loop.t_local == 2 and agent.last_leg.name == config.goal_placement
    assert EvalConfig.from_json(config.to_json()) == config
    for bad, message in [("object_min_similarity=high", "expected a value of type float"),
                         ("stall_steps=2.5", "expected a value of type int"),
                         ("no_such_setting=1", "unknown agent settings ['no_such_setting']"),
                         ("variant=full", "have their own options: --variant"),
                         ("stall_steps", "expected NAME=VALUE")]:
        assert main(["eval", "--agent-set", bad, "--out", str(tmp_path / "r")]) == 2
        assert message in capsys.readouterr().err
