"""Atomic file writes: a killed process leaves either the old file or the new one, never half of one.
Files get the permissions `open()` would give them (0666 less the umask, 0644 usually), not mkstemp's 0600,
so a cache shared between users stays readable."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mgnav.faults import point


def current_umask() -> int:
    mask = os.umask(0o022)  # reading the umask means setting it: put it straight back
    os.umask(mask)
    return mask


def file_digest(path: str | os.PathLike, n: int) -> str:
    """The first `n` hex digits of a file's sha256, read in chunks (weights files run to megabytes)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:n]


def fsync_dir(folder: str | os.PathLike) -> None:
    """Makes a rename inside `folder` durable (the directory entry, not only the file, reaches the disk)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Calls `write(tmp_path)` on a temporary file next to `path`, fsyncs it, then renames it over `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # keep the real suffix last: writers that pick a format from the name (video, images) still work
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    tmp_path = Path(tmp)
    try:
        os.close(fd)
        write(tmp_path)
        # after writing: a writer may put its own file in place of the temporary one (safetensors makes it 0600)
        os.chmod(tmp_path, 0o666 & ~current_umask())
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        point("atomic_write", path.name)  # fault tests: killed with the new file complete but not yet in place
        os.replace(tmp_path, path)
        fsync_dir(path.parent)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda p: p.write_bytes(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, data: Any) -> Path:
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def atomic_write_npz(path: str | os.PathLike, data: dict[str, Any]) -> Path:
    """A compressed `.npz` of named arrays, written atomically (data shards)."""
    import numpy as np

    def write(p: Path) -> None:
        with open(p, "wb") as fh:
            np.savez_compressed(fh, **data)

    return atomic_write(path, write)


# What atomic writers leave behind when killed: `.NAME.RANDOM.tmp[.suffix]` files and folders, `.old` trash.
STALE_AFTER_S = 6 * 3600.0


def clean_stale_temps(folder: str | os.PathLike, max_age_s: float = STALE_AFTER_S) -> list[Path]:
    """Removes temp files and folders of killed writers in `folder` that are older than `max_age_s` (younger
    ones may belong to a live writer). Returns what was removed."""
    import shutil
    import time

    folder = Path(folder)
    removed = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        name = entry.name
        if not name.startswith(".") or not (".tmp" in name or name.endswith(".old")):
            continue
        try:
            if now - entry.lstat().st_mtime < max_age_s:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
        except OSError:
            continue  # another process cleaned it first, or it is not ours to remove
    return removed


class NpzError(ValueError):
    """An .npz file is truncated, corrupted, or holds other arrays than expected."""


def read_npz(path: str | os.PathLike, keys: tuple[str, ...], max_bytes: int = 8 << 30) -> dict[str, Any]:
    """The named arrays of an `.npz`, checked before anything is allocated: zip CRCs, each array's header
    against the bytes actually there (a flipped shape must not allocate terabytes), no pickled objects."""
    import io
    import zipfile
    import zlib

    import numpy as np

    path = Path(path)
    out = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for key in keys:
                try:
                    info = zf.getinfo(f"{key}.npy")
                except KeyError:
                    raise NpzError(f"{path} has no array {key!r}") from None
                if info.file_size > max_bytes:
                    raise NpzError(f"{path}: array {key!r} declares {info.file_size} bytes (limit {max_bytes})")
                raw = zf.read(info)  # checks the CRC
                fh = io.BytesIO(raw)
                version = np.lib.format.read_magic(fh)
                read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                    np.lib.format.read_array_header_2_0
                shape, fortran, dtype = read_header(fh)
                if dtype.hasobject:
                    raise NpzError(f"{path}: array {key!r} holds Python objects")
                need = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
                if need != len(raw) - fh.tell():
                    raise NpzError(f"{path}: array {key!r} of shape {shape} needs {need} bytes, "
                                   f"the file holds {len(raw) - fh.tell()}")
                fh.seek(0)
                out[key] = np.lib.format.read_array(fh, allow_pickle=False)
    except FileNotFoundError:
        raise NpzError(f"{path} does not exist") from None
    except NpzError:
        raise
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError) as exc:
        # RuntimeError: a flipped flag bit marks a member encrypted
        raise NpzError(f"{path} is truncated or corrupted: {exc}") from None
    return out


def _exchange(a: Path, b: Path) -> bool:
    """Swaps two paths in one step (Linux renameat2 RENAME_EXCHANGE); False where the system cannot."""
    import ctypes
    import errno

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def replace_dir(new: Path, out: Path, fault: str = "replace_dir") -> None:
    """Puts the complete folder `new` in place of `out` as a whole: a kill at any moment leaves the old folder
    or the new one at `out` (where the system cannot swap in one step, the old one waits in `.OUT.PID.old`,
    which `recover_dir` puts back)."""
    import errno
    import shutil

    new, out = Path(new), Path(out)
    try:
        os.rename(new, out)  # `out` absent (or an empty folder)
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
        if _exchange(new, out):
            point(fault, "swapped")
            shutil.rmtree(new, ignore_errors=True)  # it holds the old folder now
        else:
            trash = out.parent / f".{out.name}.{os.getpid()}.old"
            os.rename(out, trash)
            point(fault, "between")
            os.rename(new, out)
            shutil.rmtree(trash, ignore_errors=True)
    fsync_dir(out.parent)


def recover_dir(out: Path) -> bool:
    """Puts back the old folder a killed `replace_dir` left aside when `out` is missing; True if it did."""
    out = Path(out)
    if out.exists():
        return False
    olds = sorted(out.parent.glob(f".{out.name}.*.old"), key=lambda p: p.stat().st_mtime) if out.parent.is_dir() else []
    for old in reversed(olds):
        try:
            os.rename(old, out)
            return True
        except OSError:
            continue
    return False

