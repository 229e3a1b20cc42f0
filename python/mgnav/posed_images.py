"""Folders of posed RGB images (TUM and COLMAP pose files) as tours, so a graph can be built of one's own place.

Pose files give camera-to-world (TUM) or world-to-camera (COLMAP) transforms in the computer-vision camera
convention (x right, y down, z forward). MG-Nav's frame is Habitat's (camera looks along -z, y up), so each
camera rotation is turned by 180 degrees about its x axis, and the world is turned so that its `up` axis
becomes +y.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mgnav.errors import InvalidInputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
# Camera convention change: OpenCV (y down, z forward) -> OpenGL/Habitat (y up, -z forward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0])
_UP_TO_Y = {"y": np.eye(3), "z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]), "-y": np.diag([1.0, -1.0, -1.0])}


@dataclass
class PosedImages:
    """An image folder with one pose per image, in MG-Nav's world frame."""

    paths: list[Path]
    positions: np.ndarray  # (T, 3) float32
    rotations: np.ndarray  # (T, 4) float32, x y z w

    def __len__(self) -> int:
        return len(self.paths)

    def rgb(self, i: int) -> np.ndarray:
        image = cv2.imread(str(self.paths[i]), cv2.IMREAD_COLOR)
        if image is None:
            raise InvalidInputError(f"image {self.paths[i]} cannot be read")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """x y z w of a rotation matrix (Shepperd's method, stable for every rotation)."""
    t = np.trace(m)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _parse_error(path: Path, lineno: int, line: str, what: str) -> InvalidInputError:
    return InvalidInputError(f"{path}:{lineno}: {what}, got {line.strip()!r}")


def read_tum(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """TUM trajectory: `name|timestamp tx ty tz qx qy qz qw` per line (camera-to-world), '#' comments."""
    poses = {}
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 8:
            raise _parse_error(path, lineno, line, "expected 8 fields 'name tx ty tz qx qy qz qw'")
        try:
            values = np.array([float(v) for v in parts[1:]])
        except ValueError:
            raise _parse_error(path, lineno, line, "pose fields must be numbers") from None
        poses[parts[0]] = (values[:3], values[3:])
    return poses


def read_colmap(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """COLMAP images.txt: `ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` then a 2-D points line (world-to-camera)."""
    poses = {}
    lines = [l for l in path.read_text().splitlines() if l.strip() and not l.lstrip().startswith("#")]
    for lineno, line in enumerate(lines, 1):
        parts = line.split()
        if len(parts) < 10 or not parts[0].isdigit():
            continue  # the POINTS2D line that follows each image line
        try:
            qw, qx, qy, qz, tx, ty, tz = (float(v) for v in parts[1:8])
        except ValueError:
            raise _parse_error(path, lineno, line, "pose fields must be numbers") from None
        r_wc = quat_to_matrix(np.array([qx, qy, qz, qw])).T  # camera-to-world rotation
        centre = -r_wc @ np.array([tx, ty, tz])
        poses[Path(parts[9]).stem] = (centre, matrix_to_quat(r_wc))
    if not poses:
        raise InvalidInputError(f"{path} holds no COLMAP image line 'ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'")
    return poses


def load_posed_images(images: str | os.PathLike, poses: str | os.PathLike, fmt: str = "auto", up: str = "y") -> PosedImages:
    """Matches images to poses by file stem; every image needs a pose and every pose an image."""
    images, poses = Path(images), Path(poses)
    if not images.is_dir():
        raise InvalidInputError(f"image folder {images} does not exist")
    if not poses.is_file():
        raise InvalidInputError(f"pose file {poses} does not exist")
    if up not in _UP_TO_Y:
        raise InvalidInputError(f"up axis {up!r} is not one of {', '.join(_UP_TO_Y)}")
    if fmt == "auto":
        fmt = "colmap" if poses.name == "images.txt" else "tum"
    readers = {"tum": read_tum, "colmap": read_colmap}
    if fmt not in readers:
        raise InvalidInputError(f"pose format {fmt!r} is not one of tum, colmap")
    table = readers[fmt](poses)
    files = {p.stem: p for p in sorted(images.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES}
    if not files:
        raise InvalidInputError(f"{images} holds no .png or .jpg image")
    no_pose = sorted(set(files) - set(table))
    no_image = sorted(set(table) - set(files))
    if no_pose or no_image:
        raise InvalidInputError(
            f"images and poses do not match: {len(no_pose)} image(s) without a pose {no_pose[:3]}, "
            f"{len(no_image)} pose(s) without an image {no_image[:3]}"
        )
    names = sorted(files, key=lambda n: (len(n), n))
    world = _UP_TO_Y[up]
    pos, rot = [], []
    for name in names:
        centre, q = table[name]
        if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(q))) or np.linalg.norm(q) < 1e-6:
            raise InvalidInputError(f"pose of {name} is not finite or has a zero quaternion")
        pos.append(world @ centre)
        rot.append(matrix_to_quat(world @ quat_to_matrix(q) @ _CV_TO_GL))
    return PosedImages([files[n] for n in names], np.asarray(pos, np.float32), np.asarray(rot, np.float32))


def write_posed_images(folder: str | os.PathLike, rgbs, positions: np.ndarray, rotations: np.ndarray) -> None:
    """Exports images with TUM (`poses.txt`) and COLMAP (`images.txt`) pose files, the inverse of
    `load_posed_images` with up='y' (used to test it on the built-in world)."""
    folder = Path(folder)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    tum, colmap = ["# name tx ty tz qx qy qz qw"], ["# IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"]
    for i, (rgb, p, q) in enumerate(zip(rgbs, positions, rotations)):
        name = f"{i:06d}"
        cv2.imwrite(str(folder / "images" / f"{name}.png"), cv2.cvtColor(np.asarray(rgb), cv2.COLOR_RGB2BGR))
        r_cv = quat_to_matrix(np.asarray(q, float)) @ _CV_TO_GL  # camera-to-world, OpenCV camera
        qc = matrix_to_quat(r_cv)
        tum.append(f"{name} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {qc[0]:.8f} {qc[1]:.8f} {qc[2]:.8f} {qc[3]:.8f}")
        r_cw = r_cv.T
        t = -r_cw @ np.asarray(p, float)
        qw = matrix_to_quat(r_cw)
        colmap.append(f"{i + 1} {qw[3]:.8f} {qw[0]:.8f} {qw[1]:.8f} {qw[2]:.8f} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} 1 {name}.png")
        colmap.append("")
    (folder / "poses.txt").write_text("\n".join(tum) + "\n")
    (folder / "images.txt").write_text("\n".join(colmap) + "\n")
