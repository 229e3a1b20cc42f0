import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.frames import quaternion_from_yaw
from mgnav.posed_images import load_posed_images, matrix_to_quat, quat_to_matrix, write_posed_images


def _poses(n=5, seed=0):
    rng = np.random.default_rng(seed)
    pos = np.c_[rng.uniform(-3, 3, n), np.full(n, 0.88), rng.uniform(-3, 3, n)].astype(np.float32)
    rot = np.array([quaternion_from_yaw(y) for y in rng.uniform(-np.pi, np.pi, n)], np.float32)
    return pos, rot


def _same_rotation(a, b):
    return np.allclose(quat_to_matrix(a), quat_to_matrix(b), atol=1e-5)


def test_quaternion_matrix_round_trip():
    rng = np.random.default_rng(1)
    for q in rng.normal(size=(50, 4)):
        q /= np.linalg.norm(q)
        assert _same_rotation(matrix_to_quat(quat_to_matrix(q)), q)


@pytest.mark.parametrize("pose_file", ["poses.txt", "images.txt"])
def test_tum_and_colmap_round_trip(tmp_path, pose_file):
    pos, rot = _poses()
    rgbs = [np.full((8, 8, 3), i * 40, np.uint8) for i in range(len(pos))]
    write_posed_images(tmp_path, rgbs, pos, rot)
    loaded = load_posed_images(tmp_path / "images", tmp_path / pose_file)
    assert len(loaded) == len(pos)
    np.testing.assert_allclose(loaded.positions, pos, atol=1e-4)
    assert all(_same_rotation(a, b) for a, b in zip(loaded.rotations, rot))
    assert loaded.rgb(2)[0, 0, 0] == 80


def test_mismatch_and_bad_lines_are_named(tmp_path):
    pos, rot = _poses(3)
    write_posed_images(tmp_path, [np.zeros((4, 4, 3), np.uint8)] * 3, pos, rot)
    (tmp_path / "images" / "000001.png").unlink()
    with pytest.raises(InvalidInputError, match="1 pose\\(s\\) without an image \\['000001'\\]"):
        load_posed_images(tmp_path / "images", tmp_path / "poses.txt")
    (tmp_path / "bad.txt").write_text("000000 1 2 three 0 0 0 1\n")
    with pytest.raises(InvalidInputError, match="bad.txt:1: pose fields must be numbers"):
        load_posed_images(tmp_path / "images", tmp_path / "bad.txt")
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_posed_images(tmp_path / "nope", tmp_path / "poses.txt")
