"""Request bodies -> the arrays the agent reads: RGB (PNG / JPEG), depth (16-bit PNG in millimetres or float32
.npy in metres), instance buffers and odometry, each checked against the expected frame with an error that names
the field and says what was expected."""

from __future__ import annotations

import io
import math

import cv2
import numpy as np

from mgnav.serve.camera import ExpectedFrame
from mgnav.serve.errors import FieldError

NPY_MAGIC = b"\x93NUMPY"


def _size_check(field: str, shape: tuple[int, ...], frame: ExpectedFrame, depth: bool = False) -> None:
    want = (frame.depth_height, frame.depth_width) if depth else (frame.height, frame.width)
    if tuple(shape[:2]) != want:
        raise FieldError(field, f"image is {shape[1]}x{shape[0]} (width x height), the robot's "
                                f"{'depth' if depth else 'RGB'} camera is expected to give {want[1]}x{want[0]} "
                                "(--embodiment); send frames at the camera's size")


def _load_npy(field: str, data: bytes) -> np.ndarray:
    try:
        return np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise FieldError(field, f"not a readable .npy array ({exc})") from None


def decode_rgb(field: str, data: bytes | None, frame: ExpectedFrame) -> np.ndarray:
    """PNG / JPEG bytes -> uint8 (H, W, 3) RGB of the expected size."""
    if not data:
        raise FieldError(field, "missing; send an RGB image (PNG or JPEG) as a multipart file")
    buf = np.frombuffer(data, np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise FieldError(field, f"{len(data)} bytes that are not a decodable PNG or JPEG image")
    if img.dtype != np.uint8:
        raise FieldError(field, f"{img.dtype} image; RGB must be 8 bits per channel")
    if img.ndim == 2 or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise FieldError(field, f"image has {1 if img.ndim == 2 else img.shape[2]} channel(s); RGB must have 3")
    _size_check(field, img.shape, frame)
    code = cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
    return np.ascontiguousarray(cv2.cvtColor(img, code))


def decode_depth(field: str, data: bytes | None, frame: ExpectedFrame, seen_far: bool = False) -> np.ndarray:
    """16-bit PNG (millimetres) or float32 .npy (metres, or [0, 1] for [min_depth, max_depth] when the frame
    says normalised, as `Embodiment.depth_to_metres` reads it) -> float32 (H, W, 1) metres, clipped to the sensor's range as the simulator's depth is. `seen_far`: this robot has
    already sent a reading beyond 1 m, so a frame with everything within 1 m is a wall close by, not a
    normalised image."""
    if not data:
        raise FieldError(field, "missing; send depth as a 16-bit PNG in millimetres or a float32 .npy in metres")
    if data[:6] == NPY_MAGIC:
        arr = _load_npy(field, data)
        if arr.dtype not in (np.float32, np.float64):
            raise FieldError(field, f".npy of dtype {arr.dtype}; depth as .npy must be float32 metres "
                                    "(or send a 16-bit PNG in millimetres)")
        metres = arr.astype(np.float32)
        png = False
    else:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise FieldError(field, f"{len(data)} bytes that are neither a .npy array nor a decodable PNG")
        if img.dtype != np.uint16:
            raise FieldError(field, f"{img.dtype} PNG; depth as PNG must be 16-bit, one channel, in millimetres "
                                    "(an 8-bit depth picture has lost its metric scale)")
        metres = img.astype(np.float32) / 1000.0
        png = True
    if metres.ndim == 3 and metres.shape[2] == 1:
        metres = metres[..., 0]
    if metres.ndim != 2:
        raise FieldError(field, f"array of shape {metres.shape}; depth must be one channel (H, W) or (H, W, 1)")
    _size_check(field, metres.shape, frame, depth=True)
    bad = int((~np.isfinite(metres)).sum())
    if bad:
        raise FieldError(field, f"{bad} NaN or infinite pixels; send 0 for pixels without a reading")
    if float(metres.min()) < 0:
        raise FieldError(field, f"negative depth ({float(metres.min()):.3f}); depth is a distance, >= 0")
    peak = float(metres.max())
    if not png and peak > 10.0 * frame.max_depth:  # no indoor reading lies 10x beyond the sensor range
        raise FieldError(field, f"values up to {peak:.1f}: this looks like millimetres; depth as .npy must be in "
                                "metres (divide by 1000), or send it as a 16-bit PNG in millimetres")
    if frame.depth_unit == "normalised":
        if png or peak > 1.0:
            raise FieldError(field, f"values up to {peak:.3f}; this robot's depth is normalised to [0, 1] "
                                    f"(for {frame.min_depth:g}-{frame.max_depth:g} m) and is expected as a float32 .npy")
        metres = frame.min_depth + metres * (frame.max_depth - frame.min_depth)
    elif peak <= 1.0 and not seen_far:
        # Every pixel within 1 m is what a normalised depth image looks like, not a metric one.
        unit = "millimetres" if png else "metres"
        raise FieldError(field, f"every value lies in [0, {peak:.3f}]: this looks like depth normalised to [0, 1]; "
                                f"the server expects metric depth in {unit}: multiply by the sensor's range "
                                f"(e.g. {frame.max_depth:g} m{' -> mm' if png else ''}) before sending (or create the session with depth_unit=normalised)")
    np.minimum(metres, frame.max_depth, out=metres)
    return metres[..., None]


def decode_instance(field: str, data: bytes | None, frame: ExpectedFrame) -> np.ndarray | None:
    """The simulator's instance buffer (.npy of integers, or a 16-bit PNG), for the ground-truth segmenter."""
    if not data:
        return None
    if data[:6] == NPY_MAGIC:
        arr = _load_npy(field, data)
    else:
        arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise FieldError(field, f"{len(data)} bytes that are neither a .npy array nor a decodable PNG")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.integer):
        raise FieldError(field, f"{arr.dtype} array of shape {arr.shape}; expected integer instance ids (H, W)")
    _size_check(field, arr.shape, frame)
    return arr.astype(np.int32)


def parse_floats(field: str, text: str | None, count: int) -> tuple[float, ...] | None:
    """'a,b,c' (commas or spaces) -> `count` finite floats; None when absent."""
    if text is None or not str(text).strip():
        return None
    parts = str(text).replace(",", " ").split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise FieldError(field, f"{text!r} is not {count} number(s) separated by commas") from None
    if len(values) != count:
        raise FieldError(field, f"{text!r} has {len(values)} number(s), expected {count}")
    if not all(math.isfinite(v) for v in values):
        raise FieldError(field, f"{text!r} must be finite")
    return values


def odometry(gps: str | None, compass: str | None, pose: str | None) -> dict[str, np.ndarray]:
    """Habitat's gps (forward, right; metres) + compass (radians, counter-clockwise), or a planar odometry pose
    (x forward, y left, yaw counter-clockwise; metres and radians, in the frame the robot started in) ->
    the observation's `gps` and `compass` arrays."""
    p = parse_floats("pose", pose, 3)
    g = parse_floats("gps", gps, 2)
    c = parse_floats("compass", compass, 1)
    if p is not None and (g is not None or c is not None):
        raise FieldError("pose", "send either pose, or gps and compass, not both")
    if p is not None:
        g, c = (p[0], -p[1]), (p[2],)
    if g is None or c is None:
        missing = "gps" if g is None else "compass"
        raise FieldError(missing, "missing; send gps ('forward,right' metres) and compass (radians), "
                                  "or pose ('x,y,yaw' odometry)")
    return {"gps": np.asarray(g, np.float32), "compass": np.asarray(c, np.float32)}
