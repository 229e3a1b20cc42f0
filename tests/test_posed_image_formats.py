"""Pose files as other tools write them: COLMAP images.bin, COLMAP text with whole-number keypoints, TUM ground
truth at other timestamps than the images; and the mistakes in them that must be refused, by name."""

import struct

import cv2
import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.frames import quaternion_from_yaw
from mgnav.posed_images import load_posed_images, quat_to_matrix, read_colmap, write_posed_images


def _export(tmp_path, n=4):
    rng = np.random.default_rng(0)
    pos = np.c_[rng.uniform(-3, 3, n), np.full(n, 0.88), rng.uniform(-3, 3, n)].astype(np.float32)
    rot = np.array([quaternion_from_yaw(y) for y in rng.uniform(-np.pi, np.pi, n)], np.float32)
    write_posed_images(tmp_path, [np.full((8, 8, 3), 30 * i, np.uint8) for i in range(n)], pos, rot)
    return pos, rot


def _colmap_entries(path):
    """(id, qw qx qy qz, tx ty tz, camera, name) of a COLMAP images.txt written by write_posed_images."""
    rows = [l.split() for l in path.read_text().splitlines() if l.strip() and not l.startswith("#")]
    return [(int(r[0]), [float(v) for v in r[1:8]], int(r[8]), r[9]) for r in rows]


def _write_bin(path, entries, points=3):
    out = [struct.pack("<Q", len(entries))]
    for image_id, values, camera, name in entries:
        out.append(struct.pack("<I7dI", image_id, *values, camera) + name.encode() + b"\0")
        out.append(struct.pack("<Q", points) + b"".join(struct.pack("<ddq", 10.0 * k, 20.0, -1) for k in range(points)))
    path.write_bytes(b"".join(out))


def test_colmap_binary_reads_like_the_text(tmp_path):
    pos, _ = _export(tmp_path)
    _write_bin(tmp_path / "images.bin", _colmap_entries(tmp_path / "images.txt"))
    text = load_posed_images(tmp_path / "images", tmp_path / "images.txt")
    binary = load_posed_images(tmp_path / "images", tmp_path / "images.bin")
    np.testing.assert_allclose(binary.positions, text.positions, atol=1e-6)
    np.testing.assert_allclose(binary.positions, pos, atol=1e-4)
    data = (tmp_path / "images.bin").read_bytes()
    (tmp_path / "cut" / "images.bin").parent.mkdir()
    (tmp_path / "cut" / "images.bin").write_bytes(data[:-10])
    with pytest.raises(InvalidInputError, match="truncated at byte"):
        load_posed_images(tmp_path / "images", tmp_path / "cut" / "images.bin")
    with pytest.raises(InvalidInputError, match="not UTF-8 text.*colmap-bin"):
        load_posed_images(tmp_path / "images", tmp_path / "images.bin", fmt="tum")


def test_colmap_text_with_whole_number_keypoints_is_read_by_position(tmp_path):
    """COLMAP writes keypoints such as '12 34 -1': a POINTS2D line of 10+ integers looks like an image line."""
    _export(tmp_path)
    lines = []
    for image_id, values, camera, name in _colmap_entries(tmp_path / "images.txt"):
        lines.append(f"{image_id} " + " ".join(f"{v:.8f}" for v in values) + f" {camera} {name}")
        lines.append(" ".join(f"{3 + k} {4 + k} -1" for k in range(4)))  # 12 whole numbers
    (tmp_path / "points.txt").write_text("# COLMAP\n" + "\n".join(lines) + "\n")
    poses = read_colmap(tmp_path / "points.txt")
    assert sorted(poses) == ["000000", "000001", "000002", "000003"]


def test_tum_ground_truth_is_associated_by_nearest_timestamp(tmp_path):
    for i, stamp in enumerate(("1305031102.175304", "1305031102.211214", "1305031102.243211")):
        cv2.imwrite(str(tmp_path / f"{stamp}.png"), np.full((8, 8, 3), 40 * i, np.uint8))
    gt = ["# timestamp tx ty tz qx qy qz qw"]
    for k in range(40):  # 100 Hz ground truth, none at an image's exact time
        t = 1305031102.1700 + 0.01 * k
        gt.append(f"{t:.4f} {t - 1305031102:.4f} 0 0 0 0 0 1")
    (tmp_path / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    loaded = load_posed_images(tmp_path, tmp_path / "groundtruth.txt")
    np.testing.assert_allclose(loaded.positions[:, 0], [0.18, 0.21, 0.24], atol=1e-4)
    with pytest.raises(InvalidInputError, match="no pose within 0.001 s"):
        load_posed_images(tmp_path, tmp_path / "groundtruth.txt", max_dt=0.001)


def test_tum_mistakes_are_named(tmp_path):
    _export(tmp_path, 2)
    (tmp_path / "twice.txt").write_text("000000 0 0 0 0 0 0 1\n000001 0 0 0 0 0 0 1\n000000 1 0 0 0 0 0 1\n")
    with pytest.raises(InvalidInputError, match="twice.txt:3: '000000' already has a pose \\(line 1\\)"):
        load_posed_images(tmp_path / "images", tmp_path / "twice.txt")
    (tmp_path / "norm.txt").write_text("000000 0 0 0 0 0 0 1\n000001 0 0 0 0 0 0 2\n")
    with pytest.raises(InvalidInputError, match="norm.txt:2: quaternion .* has norm 2"):
        load_posed_images(tmp_path / "images", tmp_path / "norm.txt")
    (tmp_path / "latin1.txt").write_bytes(b"# caf\xe9\n000000 0 0 0 0 0 0 1\n")
    with pytest.raises(InvalidInputError, match="not UTF-8"):
        load_posed_images(tmp_path / "images", tmp_path / "latin1.txt")


def test_same_names_in_two_camera_folders_stay_apart(tmp_path):
    lines = []
    for cam, x in (("cam0", 1.0), ("cam1", 5.0)):
        (tmp_path / "images" / cam).mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "images" / cam / "000001.png"), np.zeros((8, 8, 3), np.uint8))
        lines.append(f"{len(lines) // 2 + 1} 1 0 0 0 {-x} 0 0 1 {cam}/000001.png")
        lines.append("")
    (tmp_path / "images.txt").write_text("\n".join(lines) + "\n")
    loaded = load_posed_images(tmp_path / "images", tmp_path / "images.txt")
    assert len(loaded) == 2
    assert sorted(loaded.positions[:, 0].round(3).tolist()) == [1.0, 5.0]


def test_image_sizes_are_checked_from_the_headers(tmp_path):
    _export(tmp_path, 3)
    cv2.imwrite(str(tmp_path / "images" / "000001.png"), np.zeros((1, 1, 3), np.uint8))
    with pytest.raises(InvalidInputError, match="000001.png is 1 x 1 px"):
        load_posed_images(tmp_path / "images", tmp_path / "poses.txt")
    cv2.imwrite(str(tmp_path / "images" / "000001.png"), np.zeros((12, 8, 3), np.uint8))
    with pytest.raises(InvalidInputError, match="images are of 2 sizes"):
        load_posed_images(tmp_path / "images", tmp_path / "poses.txt")
    # a PNG header declaring 60000 x 60000 pixels is refused before anything is decoded
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    bomb = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 60000, 60000, 8, 2, 0, 0, 0)) + \
        chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")
    (tmp_path / "images" / "000001.png").write_bytes(bomb)
    with pytest.raises(InvalidInputError, match="declares 60000 x 60000 px"):
        load_posed_images(tmp_path / "images", tmp_path / "poses.txt")


def test_rotation_round_trip_still_holds(tmp_path):
    _, rot = _export(tmp_path)
    loaded = load_posed_images(tmp_path / "images", tmp_path / "images.txt")
    assert all(np.allclose(quat_to_matrix(a), quat_to_matrix(b), atol=1e-5) for a, b in zip(loaded.rotations, rot))


def test_a_query_image_is_checked_before_decoding(tmp_path):
    import zlib

    from mgnav.posed_images import read_image

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    (tmp_path / "bomb.png").write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 60000, 60000, 8, 2,
                                                                                          0, 0, 0)))
    with pytest.raises(InvalidInputError, match="declares 60000 x 60000 px"):
        read_image(tmp_path / "bomb.png")
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(InvalidInputError, match="not a readable PNG or JPEG"):
        read_image(tmp_path / "text.png")
    cv2.imwrite(str(tmp_path / "ok.jpg"), np.full((10, 12, 3), 128, np.uint8))
    assert read_image(tmp_path / "ok.jpg").shape == (10, 12, 3)
