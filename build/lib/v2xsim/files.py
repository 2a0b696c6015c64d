"""Atomic file writes and checked reads of the dataset's JSON tables and `.pcd.bin` point files."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from v2xsim.constants import POINT_BYTES, POINT_DIMS
from v2xsim.errors import UserError

try:
    import orjson as _orjson
except ImportError:  # optional: json is used instead
    _orjson = None


def _temp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextmanager
def atomic_output(path: Path) -> Iterator[BinaryIO]:
    """A binary file to write `path` through: a temporary beside it (`.<name>.tmp-<pid>`),
    renamed over `path` only when the block ends without error, so a killed or failed writer
    leaves the old file or none, never half of one (and no temporary). Created as `open` does,
    readable by everyone the umask allows: the `tempfile.mkstemp` this replaced made 0600
    files, so nobody else could reuse a shared run's checkpoints or cache."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_path(path)
    try:
        with open(tmp, "wb") as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write `data` to `path` through `atomic_output`, creating parents."""
    with atomic_output(path) as f:
        f.write(data)


def check_output_dir(out: Path) -> None:
    """The one-line error `make_output_dir(out)` would give for a file or a dangling link in
    the way, without creating anything: a command checks before its slow part, not after."""
    for parent in [out, *out.parents]:
        try:
            dangling = parent.is_symlink() and not parent.exists()
            a_file = parent.exists() and not parent.is_dir()
        except OSError:  # e.g. no permission to look: mkdir itself will say
            return
        if dangling:
            raise UserError(
                f"cannot create output folder {out}: {parent} is a link to "
                f"{os.readlink(parent)}, which does not exist"
            )
        if a_file:
            where = "a file is there" if parent == out else f"{parent} is a file, not a folder"
            raise UserError(f"cannot create output folder {out}: {where}")


def make_output_dir(out: Path) -> None:
    """mkdir -p, with a one-line error when a parent is in the way (a file, a dangling link)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        check_output_dir(out)
        raise UserError(
            f"cannot create output folder {out}: {exc.strerror} ({exc.filename})"
        ) from None


def dumps_json(value: Any) -> bytes:
    """Compact, deterministic JSON (fields in insertion order, floats as repr)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=True).encode("utf-8")


def write_json_atomic(path: Path, value: Any) -> None:
    write_bytes_atomic(path, dumps_json(value))


def _loads(data: bytes) -> Any:
    """orjson when installed (about 5x faster on the big tables), else json; json also takes
    what orjson refuses (NaN written by other tools), so both give the same result."""
    if _orjson is not None:
        try:
            return _orjson.loads(data)
        except _orjson.JSONDecodeError:
            pass
    return json.loads(data)


def read_json(path: Path) -> Any:
    """Load a JSON file; a missing, unreadable or corrupt file is a one-line `UserError` naming it."""
    try:
        with open(path, "rb") as f:
            return _loads(f.read())
    except FileNotFoundError:
        raise UserError(f"missing file {path}") from None
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"corrupt JSON in {path}: {exc}") from None


def write_points(path: Path, points_lidar: np.ndarray) -> None:
    """Write (N, 5) points as little-endian float32, nuScenes `.pcd.bin`, atomically."""
    pts = np.ascontiguousarray(points_lidar, dtype="<f4")
    if pts.ndim != 2 or pts.shape[1] != POINT_DIMS:
        raise ValueError(f"points must be (N, {POINT_DIMS}), got {pts.shape}")
    write_bytes_atomic(path, pts.tobytes())


def read_points(path: Path) -> np.ndarray:
    """(N, 5) float32 points of a `.pcd.bin` file; a size not a multiple of 20 bytes is an error."""
    try:
        raw = np.fromfile(path, dtype="<f4")
    except FileNotFoundError:
        raise UserError(f"missing point file {path}") from None
    if raw.size % POINT_DIMS:
        raise UserError(
            f"truncated point file {path}: {raw.size * 4} bytes is not a multiple of {POINT_BYTES}"
        )
    return raw.reshape(-1, POINT_DIMS).astype(np.float32, copy=False)
