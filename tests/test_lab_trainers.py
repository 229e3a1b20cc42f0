"""The `mgnav train ...` dialect: runs write only into their run folder, shipped assets change only with
--export-to-assets, --resume continues from the step a run stopped at, and a train state that would run code
is refused (docs/architecture.md, mgnav.lab.training)."""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import mgnav
from mgnav.cli import main
from mgnav.errors import CheckpointError
from mgnav.lab import train_geometry
from mgnav.lab.training import EXPORT_ENV, load_train_state
from test_geometry_data import BoxRoom

ASSETS = Path(mgnav.__file__).resolve().parent / "assets"
RUN_FILES = {"model.safetensors", "config.json", "card.md", "metrics.json", "train_state.pt"}

# The smallest runs each trainer accepts: one or two scenes, a handful of samples, one step.
TINY = {
    "depth": ["--scene-seeds", "0", "--eval-seeds", "1000", "--views-per-scene", "4", "--batch-size", "2",
              "--steps", "1", "--threads", "1"],
    "geometry": ["--scene-seeds", "0", "--eval-seeds", "1000", "--pairs-per-scene", "3", "--batch-size", "2",
                 "--steps", "1"],
    "encoder": ["--scene-seeds", "0", "--val-seeds", "990", "--places", "2", "--batch-scenes", "1",
                "--batch-places", "1", "--steps", "1", "--val-every", "1", "--threads", "1"],
    "policy": ["--scene-seeds", "0", "--calibration-seeds", "900", "--samples-per-scene", "4", "--batch-size", "2",
               "--steps", "1"],
    "goal-check": ["--scene-seeds", "0", "--val-seeds", "900", "--eval-seeds", "1000", "--goals-per-scene", "1",
                   "--batch-size", "4", "--steps", "1", "--threads", "1"],
}


def tree_digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and "__pycache__" not in p.parts}


@pytest.fixture(autouse=True)
def _small(monkeypatch):
    torch.set_num_threads(1)
    monkeypatch.delenv(EXPORT_ENV, raising=False)
    # Geometry pairs from an analytic room: the trainer's plumbing is what is tested here.
    monkeypatch.setattr(train_geometry, "world_source", lambda seed, size: BoxRoom(width=5.0 + seed % 3, size=size))


def load_run_model(model: str, folder: Path):
    if model == "depth":
        from mgnav.perception.depth import load_depth

        return load_depth(folder)
    if model == "geometry":
        from mgnav.policy.geometry import load_geometry

        return load_geometry(folder)
    if model == "encoder":
        from mgnav.perception.compact import load_compact

        return load_compact(folder)
    if model == "goal-check":
        from mgnav.perception.goal_check import load_goal_check

        return load_goal_check(folder)
    from mgnav.policy.navpolicy import load_network

    return load_network(folder)


@pytest.mark.parametrize("model", list(TINY))
def test_a_run_without_out_writes_only_its_run_folder(model, tmp_path, monkeypatch, capsys):
    before = tree_digest(ASSETS)
    monkeypatch.chdir(tmp_path)
    assert main(["train", model, *TINY[model]]) == 0, capsys.readouterr().err
    assert tree_digest(ASSETS) == before, "a trainer without --export-to-assets changed python/mgnav/assets/"
    runs = list((tmp_path / "runs").iterdir())
    assert [r.name.startswith(f"train-{model}-") for r in runs] == [True]
    assert RUN_FILES <= {p.name for p in runs[0].iterdir()}
    assert f"mgnav train {model}" in (runs[0] / "card.md").read_text()
    assert json.loads((runs[0] / "metrics.json").read_text())
    load_run_model(model, runs[0])  # the run folder is a checkpoint its model's loader reads


def test_export_to_assets_replaces_the_shipped_files_of_a_copy(tmp_path, monkeypatch, capsys):
    before = tree_digest(ASSETS)
    copy = tmp_path / "assets"
    shutil.copytree(ASSETS, copy)
    monkeypatch.setenv(EXPORT_ENV, str(copy))
    run = tmp_path / "run"
    assert main(["train", "depth", *TINY["depth"], "--out", str(run), "--export-to-assets"]) == 0
    assert tree_digest(ASSETS) == before
    assert (copy / "depth" / "depth.safetensors").read_bytes() == (run / "model.safetensors").read_bytes()
    assert (copy / "depth" / "CARD.md").read_text() == (run / "card.md").read_text()
    assert tree_digest(copy / "encoder") == tree_digest(ASSETS / "encoder")  # other models untouched
    from mgnav.perception.depth import load_depth

    load_depth(copy / "depth")
    assert str(copy / "depth") in capsys.readouterr().out


def test_out_inside_the_package_is_refused(capsys):
    assert main(["train", "depth", *TINY["depth"], "--out", str(ASSETS / "depth")]) == 2
    assert "inside the mgnav package" in capsys.readouterr().err


@pytest.mark.parametrize("model", ["depth", "policy"])
def test_resume_continues_from_the_step_it_stopped_at(model, tmp_path, capsys):
    base = ["train", model, *TINY[model], "--out", str(tmp_path / "run"), "--data", str(tmp_path / "data")]
    assert main([*base, "--steps", "2", "--checkpoint-every", "1"]) == 0
    assert load_train_state(tmp_path / "run" / "train_state.pt")["step"] == 2
    capsys.readouterr()
    assert main([*base, "--steps", "3", "--checkpoint-every", "1"]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert main([*base, "--steps", "3", "--checkpoint-every", "1", "--resume"]) == 0
    assert "resuming from step 2" in capsys.readouterr().out
    assert load_train_state(tmp_path / "run" / "train_state.pt")["step"] == 3
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["steps"] == 3


class _Payload:
    """Unpickling this runs `exec` on its code: what a hostile train_state.pt would carry."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (exec, (f"open({str(self.marker)!r}, 'w').write('ran')",))


def test_a_train_state_that_runs_code_is_refused_and_never_runs(tmp_path, capsys):
    marker = tmp_path / "payload-ran"
    state = tmp_path / "run" / "train_state.pt"
    state.parent.mkdir()
    torch.save({"step": 1, "model": _Payload(marker)}, state)
    with pytest.raises(CheckpointError, match="refused"):
        load_train_state(state)
    assert main(["train", "depth", *TINY["depth"], "--out", str(state.parent), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "refused to load training state" in err and err.count("\n") == 1, err
    assert not marker.exists()
    with open(tmp_path / "plain.pt", "wb") as fh:  # a bare pickle (no torch zip) is refused the same way
        pickle.dump(_Payload(marker), fh)
    with pytest.raises(CheckpointError, match="refused"):
        load_train_state(tmp_path / "plain.pt")
    assert not marker.exists()


def test_resume_needs_a_run_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["train", "policy", *TINY["policy"], "--resume"]) == 2
    assert "--resume needs --out" in capsys.readouterr().err
    assert main(["train", "encoder", *TINY["encoder"], "--out", "r", "--resume"]) == 2
    assert "holds no train_state.pt" in capsys.readouterr().err
    assert main(["train", "geometry", "--scene-seeds", "995-1005"]) == 2
    assert "training scenes are seeds 0-999" in capsys.readouterr().err
    # a policy run's robot and starting weights are checked before any data is made
    assert main(["train", "policy", *TINY["policy"], "--out", "p", "--embodiment", "a-robot"]) == 2
    assert "unknown embodiment 'a-robot'" in capsys.readouterr().err
    assert main(["train", "policy", *TINY["policy"], "--out", "p", "--init", "none.safetensors"]) == 2
    assert "no policy checkpoint at none.safetensors" in capsys.readouterr().err
    assert main(["train", "policy", *TINY["policy"], "--out", "p", "--data-workers", "0"]) == 2
    assert "--data-workers 0: expected a number of processes" in capsys.readouterr().err
    assert not (tmp_path / "p" / "data").exists()


def test_depth_views_can_come_from_many_camera_heights():
    from mgnav.errors import ConfigError
    from mgnav.lab.train_depth import parse_heights, scene_views
    from mgnav.perception.depth import DepthConfig

    assert parse_heights("0.88") == (0.88, 0.88) and parse_heights("0.5-1.5") == (0.5, 1.5)
    for bad in ("tall", "1.5-0.5", "0", "0.5-9"):
        with pytest.raises(ConfigError, match="camera-heights"):
            parse_heights(bad)
    config = DepthConfig(image_size=32)
    default = scene_views(0, 3, config)
    assert np.array_equal(scene_views(0, 3, config, (0.88, 0.88))["rgb"], default["rgb"])  # the recipe unchanged
    high = scene_views(0, 3, config, (1.4, 1.5))
    assert high["rgb"].shape == default["rgb"].shape and not np.array_equal(high["rgb"], default["rgb"])


@pytest.mark.parametrize("heights, weights, card, says", [
    ("0.8-1.4", "depth-heights.safetensors", "CARD-heights.md", "given to the network as a fourth input channel"),
    ("1.25", "depth-1.25m.safetensors", "CARD-1.25m.md", "camera 1.25 m above the floor"),
])
def test_a_depth_run_of_other_heights_exports_beside_the_built_in_robots(tmp_path, monkeypatch, heights, weights,
                                                                        card, says):
    copy = tmp_path / "assets"
    shutil.copytree(ASSETS, copy)
    monkeypatch.setenv(EXPORT_ENV, str(copy))
    run = tmp_path / "run"
    assert main(["train", "depth", *TINY["depth"], "--camera-heights", heights, "--out", str(run),
                 "--export-to-assets"]) == 0
    assert (copy / "depth" / weights).read_bytes() == (run / "model.safetensors").read_bytes()
    assert (copy / "depth" / "depth.safetensors").read_bytes() == (ASSETS / "depth" / "depth.safetensors").read_bytes()
    text = (copy / "depth" / card).read_text()
    assert says in text and f"`{weights}` when shipped" in text


def test_an_encoder_fine_tuned_from_the_shipped_weights_starts_where_they_are(tmp_path, capsys):
    from mgnav.perception.compact import SHIPPED_WEIGHTS

    assert main(["train", "encoder", *TINY["encoder"], "--init", str(SHIPPED_WEIGHTS), "--lighting", "strong",
                 "--lr", "1e-9", "--out", str(tmp_path / "ft")]) == 0, capsys.readouterr().err
    shipped = load_run_model("encoder", SHIPPED_WEIGHTS).module.state_dict()
    tuned = load_run_model("encoder", tmp_path / "ft").module.state_dict()
    # one step at a vanishing learning rate: the run starts from the shipped weights, not from scratch
    assert max(float((shipped[k].float() - tuned[k].float()).abs().max()) for k in shipped) < 1e-2


def test_a_depth_network_fine_tuned_under_the_hard_light_starts_from_the_given_weights(tmp_path, capsys):
    from mgnav.perception.depth import shipped_depth_path

    shipped = shipped_depth_path()
    assert main(["train", "depth", *TINY["depth"], "--init", str(shipped), "--lighting", "strong", "--lr", "1e-9",
                 "--out", str(tmp_path / "ft")]) == 0, capsys.readouterr().err
    before = load_run_model("depth", shipped).state_dict()
    after = load_run_model("depth", tmp_path / "ft").state_dict()
    # (batch-norm running statistics move with the one step; the weights stay where they were)
    assert max(float((before[k].float() - after[k].float()).abs().max()) for k in before if "running" not in k
               and "num_batches" not in k) < 1e-2
    card = (tmp_path / "ft" / "card.md").read_text()
    assert "fine-tuned from `depth.safetensors:" in card and "--lighting strong" in card
    assert "Under the hard world's episode light" in card
    # the height-conditioned network is another configuration: refused before any view is rendered
    heights = shipped_depth_path(1.25)
    assert main(["train", "depth", *TINY["depth"], "--init", str(heights), "--out", str(tmp_path / "bad")]) == 2
    assert "--init" in capsys.readouterr().err and not (tmp_path / "bad" / "data").exists()


def test_the_strong_lighting_changes_three_views_in_four_within_the_hard_worlds_range():
    import torch

    from mgnav.lab.training import relight

    x = torch.full((400, 3, 8, 8), 0.5)
    lit, lit_too = relight(np.random.default_rng(0), x, x.clone() * 0.5)
    changed = (lit != x).flatten(1).any(1)
    assert 0.65 < float(changed.float().mean()) < 0.85
    means = lit[changed].mean(dim=(2, 3))
    assert float(means.min()) > 0.5 * 0.6 * 0.7 ** 1.25 and float(means.max()) < 1.0
    # a pair shares its draw: the same samples change, each by its own image's light
    assert torch.equal(changed, (lit_too != x * 0.5).flatten(1).any(1))
    (alone,) = relight(np.random.default_rng(0), x)
    assert torch.equal(alone, lit)


def test_a_goal_check_fine_tuned_under_the_hard_light_starts_from_the_given_weights(tmp_path, capsys):
    from mgnav.perception.goal_check import SHIPPED_DIR, WEIGHTS_NAME

    shipped = SHIPPED_DIR / WEIGHTS_NAME
    assert main(["train", "goal-check", *TINY["goal-check"], "--init", str(shipped), "--lighting", "strong",
                 "--lr", "1e-9", "--out", str(tmp_path / "ft")]) == 0, capsys.readouterr().err
    before = load_run_model("goal-check", shipped).state_dict()
    after = load_run_model("goal-check", tmp_path / "ft").state_dict()
    assert max(float((before[k].float() - after[k].float()).abs().max()) for k in before if "running" not in k
               and "num_batches" not in k) < 1e-2
    card = (tmp_path / "ft" / "card.md").read_text()
    assert f"fine-tuned from `{WEIGHTS_NAME}:" in card and "--lighting strong" in card
    # weights of another network are refused before any pair is rendered
    from mgnav.perception.depth import shipped_depth_path

    assert main(["train", "goal-check", *TINY["goal-check"], "--init", str(shipped_depth_path()),
                 "--out", str(tmp_path / "bad")]) == 2
    assert "goal-check" in capsys.readouterr().err and not (tmp_path / "bad" / "data").exists()
