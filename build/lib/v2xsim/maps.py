"""The town raster as the devkit expects a map mask: PNG, 0.1 m a pixel, global (0, 0) at its
bottom-left corner (nuScenes `MapMask`: px = x / 0.1, py = H - y / 0.1)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image

from v2xsim.constants import MAP_METRES_PER_PIXEL
from v2xsim.files import write_bytes_atomic
from v2xsim.sources import Raster


def devkit_mask(town: Raster, metres_per_pixel: float = MAP_METRES_PER_PIXEL) -> np.ndarray:
    """(H', W') uint8 resampling (nearest) of `town` onto the devkit grid; row 0 = north edge.

    The grid spans x in [0, x_max], y in [0, y_max] of the town's raster; parts of the town at
    negative coordinates cannot be shown by the devkit and are cut off.
    """
    src = np.isin(np.asarray(town.classes), town.foreground).astype(np.uint8) * 255
    h, w = src.shape
    ox, oy = town.origin_xy_m
    mpp = float(town.metres_per_pixel)
    x_max, y_max = ox + w * mpp, oy + h * mpp
    if x_max <= 0 or y_max <= 0:
        raise ValueError(f"town raster lies at negative coordinates (x_max={x_max}, y_max={y_max})")
    out_w = int(np.ceil(x_max / metres_per_pixel))
    out_h = int(np.ceil(y_max / metres_per_pixel))
    x = (np.arange(out_w) + 0.5) * metres_per_pixel
    y = (out_h - np.arange(out_h) - 0.5) * metres_per_pixel  # row 0 = northern edge
    col = np.floor((x - ox) / mpp).astype(np.int64)
    row = np.floor((oy + h * mpp - y) / mpp).astype(np.int64)  # source row 0 = northern edge
    col_ok = (col >= 0) & (col < w)
    row_ok = (row >= 0) & (row < h)
    out = np.zeros((out_h, out_w), np.uint8)
    sub = src[np.clip(row, 0, h - 1)][:, np.clip(col, 0, w - 1)]
    out[np.ix_(row_ok, col_ok)] = sub[np.ix_(row_ok, col_ok)]
    return out


def _png(image: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8), mode="L").save(buf, format="PNG")
    return buf.getvalue()


def write_map_png(path: Path, town: Raster) -> None:
    """Write the devkit map mask of `town` to `path` (deterministic PNG bytes), atomically."""
    write_bytes_atomic(path, _png(devkit_mask(town)))


def write_class_png(path: Path, town: Raster) -> None:
    """Write the town's class raster as it is (class values, its own resolution and origin)."""
    write_bytes_atomic(path, _png(town.classes))
