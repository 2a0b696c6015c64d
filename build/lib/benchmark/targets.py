"""Ground-truth rule and anchor targets for one agent of one key frame.

Ground truth of agent i (docs/evaluation.md): the vehicles whose box centre lies in agent i's BEV crop
and that at least one LiDAR point of any agent hits (`AgentBox.num_lidar_pts > 0`).

Anchor assignment (reference code facts): an anchor is positive for a box when its cell centre
lies inside the box's BEV footprint ("near the centre") and its rotated IoU with the box is
above `TargetConfig.positive_iou` (reference: 0); the best anchor of every box is always
positive, so every ground-truth box has at least one, and with
`TargetConfig.best_ties_positive` so is every anchor that ties it (to `BEST_TIE_TOLERANCE`).
Anchors are (K, H, W, 5) boxes (x, y, w, l, yaw) in the agent's LiDAR frame, indexed like the
head's outputs; positives are returned sparsely as flat indices `k * H * W + row * W + col`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.configs import TargetConfig
from benchmark.rotated_iou import rotated_iou_pairs
from models.bev_geometry import BevGridSpec

#: IoUs this close to a box's best count as tying it (exact ties: the anchor covers the box)
BEST_TIE_TOLERANCE = 1e-6


@dataclass(frozen=True)
class AnchorTargets:
    """Sparse positives of one agent: flat anchor index and the box each one regresses to."""

    positive_flat: np.ndarray  #: (P,) int32 into K * H * W
    positive_box: np.ndarray  #: (P,) int32 index into the agent's ground-truth boxes


def ground_truth_mask(
    centers_m: np.ndarray, num_lidar_pts: np.ndarray, grid: BevGridSpec
) -> np.ndarray:
    """(N,) bool: box centre (N, >=2, LiDAR frame) inside the crop and hit by >= 1 point."""
    c = np.asarray(centers_m, dtype=np.float64)
    c = c.reshape(len(c), -1) if c.size else np.zeros((0, 3))
    (x0, x1), (y0, y1) = grid.x_range_m, grid.y_range_m
    inside = (c[:, 0] >= x0) & (c[:, 0] < x1) & (c[:, 1] >= y0) & (c[:, 1] < y1)
    return inside & (np.asarray(num_lidar_pts).reshape(-1) > 0)


def _cells_inside_boxes(
    boxes: np.ndarray, grid: BevGridSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(box index, row, col) of every cell whose centre lies inside a (G, 5) box footprint.

    Plus, for a box too small to cover any cell centre, the cell holding its centre.
    """
    cell, x0, y0 = grid.cell_m, grid.x_range_m[0], grid.y_range_m[0]
    half_diag = 0.5 * np.hypot(boxes[:, 2], boxes[:, 3])
    win = int(np.ceil(half_diag.max() / cell)) + 1 if len(boxes) else 0
    c_col = np.floor((boxes[:, 0] - x0) / cell).astype(np.int64)
    c_row = np.floor((boxes[:, 1] - y0) / cell).astype(np.int64)
    offs = np.arange(-win, win + 1)
    d_row, d_col = np.meshgrid(offs, offs, indexing="ij")
    rows = c_row[:, None] + d_row.reshape(1, -1)  # (G, S)
    cols = c_col[:, None] + d_col.reshape(1, -1)
    x = x0 + (cols + 0.5) * cell
    y = y0 + (rows + 0.5) * cell
    dx, dy = x - boxes[:, None, 0], y - boxes[:, None, 1]
    cos, sin = np.cos(boxes[:, 4])[:, None], np.sin(boxes[:, 4])[:, None]
    along = dx * cos + dy * sin
    across = -dx * sin + dy * cos
    inside = (np.abs(along) <= boxes[:, None, 3] / 2) & (np.abs(across) <= boxes[:, None, 2] / 2)
    centre = (d_row == 0).reshape(1, -1) & (d_col == 0).reshape(1, -1)
    inside |= centre & ~inside.any(axis=1, keepdims=True)
    inside &= (rows >= 0) & (rows < grid.num_rows) & (cols >= 0) & (cols < grid.num_cols)
    g, s = np.nonzero(inside)
    return g, rows[g, s], cols[g, s]


def assign_targets(
    boxes_xywlr: np.ndarray, anchors_khw5: np.ndarray, grid: BevGridSpec, targets: TargetConfig
) -> AnchorTargets:
    """Positive anchors of (G, 5) ground-truth boxes (x, y, w, l, yaw; agent's LiDAR frame)."""
    boxes = np.asarray(boxes_xywlr, dtype=np.float64).reshape(-1, 5)
    num_k, height, width = anchors_khw5.shape[:3]
    empty = AnchorTargets(np.zeros(0, np.int32), np.zeros(0, np.int32))
    if len(boxes) == 0:
        return empty
    g, rows, cols = _cells_inside_boxes(boxes, grid)
    if len(g) == 0:
        return empty
    ks = np.arange(num_k)
    g_all = np.repeat(g, num_k)
    flat_all = (ks[None, :] * height * width + (rows * width + cols)[:, None]).reshape(-1)
    anchors = anchors_khw5.reshape(-1, 5)[flat_all]
    iou = rotated_iou_pairs(anchors, boxes[g_all])
    positive = iou > targets.positive_iou
    # best anchor of every box among its candidates (always positive)
    order = np.lexsort((-iou, g_all))  # by box, then IoU descending
    first = np.ones(len(order), dtype=bool)
    first[1:] = g_all[order][1:] != g_all[order][:-1]
    positive[order[first]] = True
    if targets.best_ties_positive:
        best = np.empty(len(boxes))
        best[g_all[order[first]]] = iou[order[first]]
        positive |= iou >= best[g_all] - BEST_TIE_TOLERANCE
    flat, box, score = flat_all[positive], g_all[positive], iou[positive]
    # an anchor positive for two boxes regresses to the one it overlaps most
    order = np.lexsort((-score, flat))
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = flat[order][1:] != flat[order][:-1]
    sel = order[keep]
    return AnchorTargets(flat[sel].astype(np.int32), box[sel].astype(np.int32))
