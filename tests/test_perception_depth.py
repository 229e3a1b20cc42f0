import numpy as np
import pytest
import torch

from mgnav.errors import CheckpointError, InvalidInputError
from mgnav.perception.depth import DepthConfig, MonoDepth, load_depth, save_depth

TINY = DepthConfig(image_size=32, widths=(4, 6, 8, 8, 8))


def _model():
    torch.manual_seed(0)
    return MonoDepth(TINY).eval()


def test_predict_shapes_and_range():
    m = _model()
    rgb = np.random.default_rng(0).integers(0, 255, (2, 48, 48, 3), dtype=np.uint8)
    d = m.predict(rgb)
    assert d.shape == (2, 16, 16) and d.dtype == np.float32
    assert np.all((d >= TINY.min_depth) & (d <= TINY.max_depth))
    np.testing.assert_allclose(m.predict(rgb[0]), d[0], rtol=1e-5)


def test_save_load_round_trip(tmp_path):
    m = _model()
    path = save_depth(m, tmp_path / "d", half=False)
    again = load_depth(path.parent)
    rgb = np.full((32, 32, 3), 128, np.uint8)
    np.testing.assert_allclose(again.predict(rgb), m.predict(rgb), rtol=1e-5)
    assert again.config == TINY


def test_bad_input_and_bad_files(tmp_path):
    m = _model()
    with pytest.raises(InvalidInputError, match="uint8"):
        m.predict(np.zeros((32, 32, 3), np.float32))
    with pytest.raises(InvalidInputError, match="multiple of 32"):
        DepthConfig(image_size=40)
    with pytest.raises(CheckpointError, match="not found"):
        load_depth(tmp_path / "missing")
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot read"):
        load_depth(tmp_path / "junk.safetensors")
    from safetensors.torch import save_file

    save_file({"w": torch.zeros(1)}, str(tmp_path / "other.safetensors"), metadata={"format": "x"})
    with pytest.raises(CheckpointError, match="not an MG-Nav depth checkpoint"):
        load_depth(tmp_path / "other.safetensors")


def test_train_depth_writes_a_model_and_resumes(tmp_path, capsys):
    """A tiny training run; --resume continues it; the same folder without --resume, or another run's
    settings with it, are refused."""
    from mgnav.cli import main

    args = ["train", "depth", "--out", str(tmp_path / "run"), "--scene-seeds", "0", "--eval-seeds", "1000",
            "--views-per-scene", "6", "--batch-size", "4", "--threads", "1"]
    assert main([*args, "--steps", "4", "--checkpoint-every", "2"]) == 0
    metrics = __import__("json").loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["eval_views"] == 6 and set(metrics["model"]) == {"abs_rel", "delta1"}
    assert load_depth(tmp_path / "run").config == DepthConfig()
    capsys.readouterr()
    assert main([*args, "--steps", "4", "--checkpoint-every", "2", "--resume"]) == 0
    assert "resuming from step 4" in capsys.readouterr().out
    assert main([*args, "--steps", "4"]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert main([*args, "--steps", "6", "--batch-size", "8", "--resume"]) == 2
    assert "belongs to another run" in capsys.readouterr().err


def test_a_height_conditioned_network_reads_the_camera_height():
    from mgnav.perception.depth import predict_goal_depth

    torch.manual_seed(0)
    model = MonoDepth(DepthConfig(image_size=32, widths=(4, 4, 4, 4, 4), height_input=True))
    rgb = np.random.default_rng(0).integers(0, 255, (32, 32, 3), dtype=np.uint8)
    low, high = model.predict(rgb, camera_height=0.6), model.predict(rgb, camera_height=1.4)
    assert low.shape == (16, 16) and not np.allclose(low, high)
    assert np.array_equal(model.predict(rgb), model.predict(rgb, camera_height=0.88))  # the built-in robot's
    assert np.array_equal(predict_goal_depth(model, rgb, 1.4), high)
    with pytest.raises(InvalidInputError, match="camera_height"):
        model.predict(rgb, camera_height=-1.0)

    class OneHeight:  # a user's model without the keyword still places goals
        def predict(self, rgb):
            return np.ones((4, 4), np.float32)

    assert predict_goal_depth(OneHeight(), rgb, 1.4).shape == (4, 4)


def test_each_camera_height_gets_the_shipped_network_made_for_it():
    from mgnav.embodiment import DEFAULT, PRESETS
    from mgnav.perception.depth import shipped_depth_path

    assert shipped_depth_path() == shipped_depth_path(DEFAULT.sensor_height) and shipped_depth_path().name == "depth.safetensors"
    assert not load_depth().config.height_input  # the built-in robot's is the one trained at its height
    tall = PRESETS["habitat-imagenav"].sensor_height
    assert shipped_depth_path(tall).name == "depth-heights.safetensors"
    assert load_depth(camera_height=tall).config.height_input


def test_a_network_shipped_for_one_height_serves_that_height_only(tmp_path, monkeypatch):
    import mgnav.perception.depth as depth

    for name in ("depth.safetensors", "depth-heights.safetensors", "depth-1.25m.safetensors"):
        (tmp_path / name).write_bytes(b"")
    monkeypatch.setattr(depth, "SHIPPED_DIR", tmp_path)
    assert depth.shipped_depth_path(1.25).name == "depth-1.25m.safetensors"
    assert depth.shipped_depth_path(1.251).name == "depth-1.25m.safetensors"  # to the centimetre
    assert depth.shipped_depth_path(1.31).name == "depth-heights.safetensors"
    assert depth.shipped_depth_path(None).name == "depth.safetensors"
    assert depth.shipped_name((1.25, 1.25)) == ("depth-1.25m.safetensors", "CARD-1.25m.md")
    (tmp_path / "depth.safetensors").unlink()  # the built-in robot's is never swapped for another network
    assert depth.shipped_depth_path(None).name == "depth.safetensors"
