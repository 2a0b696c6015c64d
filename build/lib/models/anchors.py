"""Anchors of the detection head and the box coding between boxes and regression targets.

Boxes are ``(x, y, w, l, yaw)`` in an agent's LiDAR frame (metres, radians; ``l`` along the
heading, ``w`` across it, yaw about +z counter-clockwise from +x, as `sim.geometry`).
The 6 numbers regressed per anchor ``(xa, ya, wa, la, θa)`` are (docs/models.md, reference code)::

    t = ((x - xa) / wa, (y - ya) / la, log(w / wa), log(l / la), sin(yaw - θa), cos(yaw - θa))

and decoding inverts it exactly: ``x = xa + t0 wa``, ``y = ya + t1 la``, ``w = wa exp(t2)``,
``l = la exp(t3)``, ``yaw = wrap(θa + atan2(t4, t5))`` with ``wrap`` into ``[-π, π)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from models.bev_geometry import BevGridSpec, are_numbers

#: (w, l, yaw) of the reference code's 6 anchors a cell.
REFERENCE_ANCHORS_WLYAW: tuple[tuple[float, float, float], ...] = (
    (2.0, 4.0, 0.0),
    (2.0, 4.0, math.pi / 2),
    (2.0, 4.0, -math.pi / 4),
    (3.0, 12.0, 0.0),
    (3.0, 12.0, math.pi / 2),
    (3.0, 12.0, -math.pi / 4),
)

BOX_CODE_SIZE = 6


@dataclass(frozen=True)
class AnchorConfig:
    """Anchor shapes placed at every cell centre: a tuple of (w_m, l_m, yaw_rad)."""

    shapes_wlyaw: tuple[tuple[float, float, float], ...] = REFERENCE_ANCHORS_WLYAW

    def __post_init__(self) -> None:
        if not self.shapes_wlyaw:
            raise ValueError("AnchorConfig.shapes_wlyaw is empty; need at least one (w, l, yaw)")
        for shape in self.shapes_wlyaw:
            if not are_numbers(shape, 3):
                raise ValueError(
                    f"shapes_wlyaw={self.shapes_wlyaw!r}: each anchor is three numbers "
                    f"(w, l, yaw), like ((1.8, 4.5, 0.0),), got {shape!r}"
                )
            w, length, _ = shape
            if w <= 0 or length <= 0:
                raise ValueError(f"anchor size (w={w}, l={length}) must be > 0")

    @property
    def num_anchors(self) -> int:
        """K, anchors a cell."""
        return len(self.shapes_wlyaw)


def make_anchors(grid: BevGridSpec, config: AnchorConfig) -> torch.Tensor:
    """FloatTensor[H, W, K, 5] ``(x, y, w, l, yaw)``: every anchor shape at every cell centre.

    ``[row, col, k]`` is the anchor of head output ``[k, row, col]``; use ``.permute(2, 0, 1, 3)``
    for the head's ``[K, H, W]`` order.
    """
    xx, yy = grid.cell_centres_xy_m()  # (H, W)
    shapes = torch.tensor(config.shapes_wlyaw, dtype=torch.float32)  # (K, 3)
    h, w, k = grid.num_rows, grid.num_cols, config.num_anchors
    out = torch.empty(h, w, k, 5)
    out[..., 0] = xx[:, :, None]
    out[..., 1] = yy[:, :, None]
    out[..., 2:] = shapes[None, None]
    return out


def _wrap_angle(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def _as_tensor(x: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, bool]:
    if isinstance(x, torch.Tensor):
        return x, False
    return torch.as_tensor(np.asarray(x, dtype=np.float64)), True


def encode_boxes(
    boxes_xywlr: np.ndarray | torch.Tensor, anchors_xywlr: np.ndarray | torch.Tensor
) -> np.ndarray | torch.Tensor:
    """Regression targets ``[..., 6]`` of boxes ``[..., 5]`` against anchors ``[..., 5]``.

    Shapes broadcast; ndarray in -> float64 ndarray out, Tensor in -> Tensor out.
    """
    b, was_np = _as_tensor(boxes_xywlr)
    a, _ = _as_tensor(anchors_xywlr)
    a = a.to(b.dtype)
    d_yaw = b[..., 4] - a[..., 4]
    out = torch.stack(
        [
            (b[..., 0] - a[..., 0]) / a[..., 2],
            (b[..., 1] - a[..., 1]) / a[..., 3],
            torch.log(b[..., 2] / a[..., 2]),
            torch.log(b[..., 3] / a[..., 3]),
            torch.sin(d_yaw),
            torch.cos(d_yaw),
        ],
        dim=-1,
    )
    return out.numpy() if was_np else out


def decode_boxes(
    deltas: np.ndarray | torch.Tensor, anchors_xywlr: np.ndarray | torch.Tensor
) -> np.ndarray | torch.Tensor:
    """Boxes ``[..., 5]`` ``(x, y, w, l, yaw)`` from regression outputs ``[..., 6]`` and anchors.

    The exact inverse of `encode_boxes` (yaw wrapped into [-π, π)).
    """
    t, was_np = _as_tensor(deltas)
    a, _ = _as_tensor(anchors_xywlr)
    a = a.to(t.dtype)
    out = torch.stack(
        [
            a[..., 0] + t[..., 0] * a[..., 2],
            a[..., 1] + t[..., 1] * a[..., 3],
            a[..., 2] * torch.exp(t[..., 2]),
            a[..., 3] * torch.exp(t[..., 3]),
            _wrap_angle(a[..., 4] + torch.atan2(t[..., 4], t[..., 5])),
        ],
        dim=-1,
    )
    return out.numpy() if was_np else out
