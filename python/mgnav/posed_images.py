"""Folders of posed RGB images (TUM and COLMAP pose files) as tours, so a graph can be built of one's own place.

Pose files give camera-to-world (TUM) or world-to-camera (COLMAP) transforms in the computer-vision camera
convention (x right, y down, z forward). MG-Nav's frame is Habitat's (camera looks along -z, y up), so each
camera rotation is turned by 180 degrees about its x axis, and the world is turned so that its `up` axis
becomes +y.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import cv2
import numpy as np

from mgnav.errors import InvalidInputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
QUAT_NORM_TOLERANCE = 0.01  # pose files print 4-8 decimals; a larger error is a wrong value, not rounding
MAX_COORDINATE = 1e6  # metres; beyond it float32 positions lose centimetres (and overflow far beyond)
MIN_SIDE = 8  # pixels; the encoders resize to 64-224 and a 1 x 1 view holds no place
MAX_PIXELS = 40_000_000  # per image, checked in the header before decoding (a 60000 x 60000 PNG is 10 GB)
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
            raise InvalidInputError(f"image {self.paths[i]} cannot be read (damaged or not an image)")
        if i and self.paths and image.shape[:2] != self._size():
            raise InvalidInputError(f"image {self.paths[i]} is {image.shape[1]} x {image.shape[0]} px; the first "
                                    f"image is {self._size()[1]} x {self._size()[0]}")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def _size(self) -> tuple[int, int]:
        w, h = image_size(self.paths[0])
        return h, w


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
    return InvalidInputError(f"{path}:{lineno}: {what}, got {line.strip()[:120]!r}")


def _text_lines(path: Path) -> list[str]:
    try:
        return path.read_bytes().decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        hint = " (COLMAP's binary images.bin? use --pose-format colmap-bin)" if b"\0" in path.read_bytes()[:4096] else ""
        raise InvalidInputError(f"pose file {path} is not UTF-8 text (byte {exc.start}){hint}") from None
    except OSError as exc:
        raise InvalidInputError(f"cannot read pose file {path}: {exc.strerror}") from None


def _unit_quaternion(path: Path, where: str, q: np.ndarray) -> np.ndarray:
    """A pose file's quaternion, refused unless it is of unit length (printed digits aside): a norm-2 one is a
    wrong column, not a rounding error, and normalising it would hide that."""
    norm = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else float("nan")
    if not abs(norm - 1.0) <= QUAT_NORM_TOLERANCE:
        raise InvalidInputError(f"{path}:{where}: quaternion {q.tolist()} has norm {norm:.4g}, expected 1 "
                                f"(within {QUAT_NORM_TOLERANCE})")
    return q / norm


def _image_key(name: str) -> str:
    """An image's key: its path relative to the image folder, without an image suffix ('cam0/000001')."""
    p = PurePosixPath(name.replace("\\", "/"))
    return str(p.with_suffix("")) if p.suffix.lower() in IMAGE_SUFFIXES else str(p)


def read_tum(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """TUM trajectory: `name|timestamp tx ty tz qx qy qz qw` per line (camera-to-world), '#' comments."""
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    first_line: dict[str, int] = {}
    for lineno, line in enumerate(_text_lines(path), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 8:
            raise _parse_error(path, lineno, line, "expected 8 fields 'name tx ty tz qx qy qz qw'")
        try:
            values = np.array([float(v) for v in parts[1:]])
        except ValueError:
            raise _parse_error(path, lineno, line, "pose fields must be numbers") from None
        key = _image_key(parts[0])
        if key in poses:
            raise InvalidInputError(f"{path}:{lineno}: {parts[0]!r} already has a pose (line {first_line[key]})")
        first_line[key] = lineno
        poses[key] = (values[:3], _unit_quaternion(path, str(lineno), values[3:]))
    if not poses:
        raise InvalidInputError(f"{path} holds no pose line 'name tx ty tz qx qy qz qw'")
    return poses


def _colmap_pose(path: Path, where: str, q_wxyz, t, name: str, poses: dict) -> None:
    q = _unit_quaternion(path, where, np.array([q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]], float))
    key = _image_key(name)
    if not key or key in poses:
        raise InvalidInputError(f"{path}:{where}: image name {name!r} is empty or listed twice")
    r_wc = quat_to_matrix(q).T  # camera-to-world rotation
    poses[key] = (-r_wc @ np.asarray(t, float), matrix_to_quat(r_wc))


def read_colmap(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """COLMAP images.txt: per image an `ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` line followed by its POINTS2D
    line (world-to-camera). Read by position, as COLMAP writes it: the line after an image line is always its
    points (possibly empty), whatever numbers it holds."""
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    expect_points = False
    for lineno, line in enumerate(_text_lines(path), 1):
        if line.lstrip().startswith("#"):
            continue
        if expect_points:
            expect_points = False
            continue
        if not line.strip():
            continue  # blank lines between (or after) image entries
        parts = line.split()
        if len(parts) < 10:
            raise _parse_error(path, lineno, line, "expected an image line 'ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'")
        try:
            int(parts[0]), int(parts[8])
            values = [float(v) for v in parts[1:8]]
        except ValueError:
            raise _parse_error(path, lineno, line, "image id, pose fields and camera id must be numbers") from None
        if not np.all(np.isfinite(values)):
            raise _parse_error(path, lineno, line, "pose fields must be finite")
        _colmap_pose(path, str(lineno), values[:4], values[4:7], " ".join(parts[9:]), poses)
        expect_points = True
    if not poses:
        raise InvalidInputError(f"{path} holds no COLMAP image line 'ID QW QX QY QZ TX TY TZ CAMERA_ID NAME'")
    return poses


def read_colmap_bin(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """COLMAP images.bin (little endian): uint64 image count; per image uint32 id, 4 doubles QW..QZ, 3 doubles
    TX..TZ, uint32 camera id, a NUL-terminated name, uint64 point count and 24 bytes per point. Every count is
    checked against the bytes that are there before it is used."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InvalidInputError(f"cannot read pose file {path}: {exc.strerror}") from None
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def need(offset: int, size: int, what: str) -> None:
        if offset + size > len(data):
            raise InvalidInputError(f"{path}: truncated at byte {offset} ({what} needs {size} bytes, "
                                    f"{len(data) - offset} left); not a COLMAP images.bin?")

    need(0, 8, "the image count")
    (count,) = struct.unpack_from("<Q", data, 0)
    off = 8
    if count > (len(data) - 8) // 73:  # the smallest entry: 64 fixed bytes, a 1-byte name + NUL, 8-byte count
        raise InvalidInputError(f"{path}: declares {count} images, more than its {len(data)} bytes can hold")
    for i in range(count):
        need(off, 64, f"image {i}")
        _, qw, qx, qy, qz, tx, ty, tz, _ = struct.unpack_from("<I7dI", data, off)
        off += 64
        end = data.find(b"\0", off, off + 4096)
        if end < 0:
            raise InvalidInputError(f"{path}: image {i} has no NUL-terminated name at byte {off}")
        try:
            name = data[off:end].decode("utf-8")
        except UnicodeDecodeError:
            raise InvalidInputError(f"{path}: image {i} name at byte {off} is not UTF-8") from None
        off = end + 1
        need(off, 8, f"image {i}'s point count")
        (points,) = struct.unpack_from("<Q", data, off)
        off += 8
        need(off, points * 24, f"image {i}'s {points} points")
        off += points * 24
        values = [qw, qx, qy, qz, tx, ty, tz]
        if not np.all(np.isfinite(values)):
            raise InvalidInputError(f"{path}: image {i} ({name!r}) has a non-finite pose")
        _colmap_pose(path, f"image {i}", values[:4], values[4:], name, poses)
    if off != len(data):
        raise InvalidInputError(f"{path}: {len(data) - off} bytes after the last of {count} images")
    if not poses:
        raise InvalidInputError(f"{path} holds no image")
    return poses


READERS = {"tum": read_tum, "colmap": read_colmap, "colmap-bin": read_colmap_bin}


def _guess_format(poses: Path) -> str:
    return {"images.txt": "colmap", "images.bin": "colmap-bin"}.get(poses.name, "tum")


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG or JPEG header, without decoding the pixels."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(64 * 1024)
    except OSError as exc:
        raise InvalidInputError(f"image {path} cannot be read: {exc.strerror}") from None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and len(head) >= 24:
        return struct.unpack(">II", head[16:24])
    if head[:2] == b"\xff\xd8":
        off = 2
        while off + 9 <= len(head):
            if head[off] != 0xFF:
                break
            marker = head[off + 1]
            (length,) = struct.unpack(">H", head[off + 2:off + 4])
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # a start-of-frame segment
                h, w = struct.unpack(">HH", head[off + 5:off + 9])
                return w, h
            off += 2 + length
    raise InvalidInputError(f"image {path} is not a readable PNG or JPEG (no size in its header)")


def read_image(path: str | os.PathLike, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """An RGB image, its size checked in the header before any pixel is decoded."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"image {path} does not exist")
    w, h = image_size(path)
    if w * h > max_pixels or w < 1 or h < 1:
        raise InvalidInputError(f"image {path} declares {w} x {h} px; expected 1 to {max_pixels} pixels")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InvalidInputError(f"image {path} cannot be read (damaged or not an image)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _match_timestamps(files: dict[str, Path], table: dict[str, tuple], max_dt: float) -> dict[str, str] | None:
    """Image key -> pose key by nearest timestamp within `max_dt` seconds, each pose used once, closest pairs
    first (the way TUM's association tool pairs two streams); None when the names are not timestamps."""
    stems = [PurePosixPath(k).name for k in (*files, *table)]
    if not all("." in n for n in stems):  # TUM timestamps are seconds with decimals; '000001' is a frame number
        return None
    try:
        image_t = {k: float(PurePosixPath(k).name) for k in files}
        pose_t = {k: float(PurePosixPath(k).name) for k in table}
    except ValueError:
        return None
    times = np.array(sorted(pose_t.values()))
    by_time = {t: k for k, t in pose_t.items()}
    candidates = []
    for key, t in image_t.items():
        j = int(np.searchsorted(times, t))
        for c in (j - 2, j - 1, j, j + 1):
            if 0 <= c < len(times) and abs(times[c] - t) <= max_dt:
                candidates.append((abs(times[c] - t), key, by_time[times[c]]))
    match, used = {}, set()
    for _, image, pose in sorted(candidates):
        if image not in match and pose not in used:
            match[image] = pose
            used.add(pose)
    return match


def _image_files(images: Path, recursive: bool) -> dict[str, Path]:
    found = sorted(images.rglob("*") if recursive else images.iterdir())
    files: dict[str, Path] = {}
    for p in found:
        if p.suffix.lower() not in IMAGE_SUFFIXES or not p.is_file():
            continue
        key = _image_key(p.relative_to(images).as_posix())
        if key in files:
            raise InvalidInputError(f"images {files[key].name} and {p.name} in {p.parent} have one name; "
                                    "keep one of them")
        files[key] = p
    return files


def _check_sizes(paths: list[Path], max_pixels: int) -> None:
    """Every image of one size, not tiny and not a decompression bomb (read from the headers only)."""
    sizes = {}
    for p in paths:
        w, h = image_size(p)
        if w < MIN_SIDE or h < MIN_SIDE:
            raise InvalidInputError(f"image {p} is {w} x {h} px; expected at least {MIN_SIDE} x {MIN_SIDE}")
        if w * h > max_pixels:
            raise InvalidInputError(f"image {p} declares {w} x {h} px, more than the {max_pixels} pixel limit")
        sizes.setdefault((w, h), p)
    if len(sizes) > 1:
        shown = ", ".join(f"{w} x {h} ({p.name})" for (w, h), p in list(sizes.items())[:3])
        raise InvalidInputError(f"images are of {len(sizes)} sizes ({shown}); a tour needs one camera size")


def load_posed_images(images: str | os.PathLike, poses: str | os.PathLike, fmt: str = "auto", up: str = "y",
                      max_dt: float = 0.02, max_pixels: int = MAX_PIXELS) -> PosedImages:
    """Matches images to poses by name (their path under `images` without the suffix); every image needs a
    pose and every pose an image. TUM files whose names are timestamps are instead associated by nearest
    timestamp within `max_dt` seconds (ground truth is usually sampled at other times than the images)."""
    images, poses = Path(images), Path(poses)
    if not images.is_dir():
        raise InvalidInputError(f"image folder {images} does not exist")
    if not poses.is_file():
        raise InvalidInputError(f"pose file {poses} does not exist")
    if up not in _UP_TO_Y:
        raise InvalidInputError(f"up axis {up!r} is not one of {', '.join(_UP_TO_Y)}")
    if fmt == "auto":
        fmt = _guess_format(poses)
    if fmt not in READERS:
        raise InvalidInputError(f"pose format {fmt!r} is not one of {', '.join(READERS)}")
    if not (0.0 <= max_dt <= 10.0):
        raise InvalidInputError(f"timestamp tolerance {max_dt} s must be within [0, 10]")
    table = READERS[fmt](poses)
    files = _image_files(images, recursive=any("/" in k for k in table))
    if not files:
        raise InvalidInputError(f"{images} holds no .png or .jpg image")
    pose_of = {k: k for k in files if k in table}
    associated = False  # by timestamp: ground truth may hold many more poses than there are images
    if fmt == "tum" and len(pose_of) < len(files):
        matched = _match_timestamps(files, table, max_dt)
        if matched is not None:
            missing = sorted(set(files) - set(matched))
            if missing:
                raise InvalidInputError(f"{len(missing)} image(s) have no pose within {max_dt} s of their timestamp "
                                        f"{missing[:3]}")
            pose_of, associated = matched, True
    if len(pose_of) < len(files) or (not associated and len(table) > len(files)):
        no_pose = sorted(set(files) - set(pose_of))
        no_image = sorted(set(table) - set(pose_of.values()))
        raise InvalidInputError(
            f"images and poses do not match: {len(no_pose)} image(s) without a pose {no_pose[:3]}, "
            f"{len(no_image)} pose(s) without an image {no_image[:3]}"
        )
    names = sorted(files, key=lambda n: (len(n), n))
    _check_sizes([files[n] for n in names], max_pixels)
    world = _UP_TO_Y[up]
    pos, rot = [], []
    for name in names:
        centre, q = table[pose_of[name]]
        if not np.all(np.isfinite(centre)):
            raise InvalidInputError(f"pose of {name} is not finite")
        pos.append(world @ centre)
        rot.append(matrix_to_quat(world @ quat_to_matrix(q) @ _CV_TO_GL))
    with np.errstate(over="ignore", invalid="ignore"):
        positions, rotations = np.asarray(pos, np.float32), np.asarray(rot, np.float32)
    bad = ~np.all(np.isfinite(positions), axis=1) | (np.abs(positions).max(axis=1, initial=0) > MAX_COORDINATE)
    if bad.any():
        name = names[int(np.flatnonzero(bad)[0])]
        raise InvalidInputError(f"pose of {name} lies {np.abs(np.asarray(pos)[bad][0]).max():.3g} m out, beyond the "
                                f"{MAX_COORDINATE:g} m a scene can span")
    return PosedImages([files[n] for n in names], positions, rotations)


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
