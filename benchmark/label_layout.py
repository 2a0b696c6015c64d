"""Where the labels of a scatter plot go so that none covers another label or any row's dot or
error bar (the AP-against-bandwidth picture, where rows that send about the same bytes crowd
round one spot).

Pure geometry on axis-aligned boxes in display pixels, (x0, y0, x1, y1) with y up, so that it is
tested without drawing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def boxes_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`overlap[i, j]`: box a[i] and box b[j] overlap (boxes that only touch do not)."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    return (
        (a[:, None, 0] < b[None, :, 2])
        & (b[None, :, 0] < a[:, None, 2])
        & (a[:, None, 1] < b[None, :, 3])
        & (b[None, :, 1] < a[:, None, 3])
    )


def _slide(box: np.ndarray, obstacles: np.ndarray, direction: int, pad: float) -> np.ndarray:
    """`box` moved along x in `direction` (+1 right, -1 left) just past every obstacle it would
    cover, `pad` pixels clear; unmoved if it covers none."""
    box = box.copy()
    while len(obstacles):
        hit = boxes_overlap(box, obstacles)[0]
        if not hit.any():
            break
        if direction > 0:
            box[[0, 2]] += obstacles[hit, 2].max() + pad - box[0]
        else:
            box[[0, 2]] += obstacles[hit, 0].min() - pad - box[2]
    return box


def place_labels(
    labels: np.ndarray,
    marks: np.ndarray,
    bounds: Sequence[float],
    mirror_gap: float,
    pad: float = 2.0,
    levels: int = 8,
) -> np.ndarray:
    """Boxes for `labels` that cover no mark, no other label, and stay inside `bounds`.

    `labels[i]` is row i's label where it would be drawn (beside its dot, `mirror_gap` pixels
    right of the dot's centre), `marks[i]` row i's dot with its error bar, `bounds` the axes'
    box. Each label keeps its place where that is clear; otherwise it goes to the clear place
    nearest to it (by the distance between box centres) among: its own height and `levels`
    steps of half its height up and down, each either right of the dot or mirrored to its left,
    and slid outward past whatever it would cover (`pad` pixels clear). Labels that are clear
    where they are go first, then the others in row order; one with no clear place anywhere
    keeps its own. The same boxes always give the same places.
    """
    labels = np.asarray(labels, dtype=float).reshape(-1, 4)
    marks = np.asarray(marks, dtype=float).reshape(-1, 4)
    if labels.shape != marks.shape:
        raise ValueError(f"{len(labels)} labels for {len(marks)} marks; give each label its mark")
    x_lo, y_lo, x_hi, y_hi = (float(v) for v in bounds)
    n = len(labels)
    others = ~np.eye(n, dtype=bool)
    clear_as_drawn = ~(boxes_overlap(labels, marks).any(axis=1)) & ~(
        (boxes_overlap(labels, labels) & others).any(axis=1)
    )
    order = [i for i in range(n) if clear_as_drawn[i]] + [
        i for i in range(n) if not clear_as_drawn[i]
    ]
    placed: list[int] = []
    out = labels.copy()
    for i in order:
        own = labels[i]
        width, height = own[2] - own[0], own[3] - own[1]
        obstacles = np.concatenate([marks, out[placed]]) if placed else marks
        dot_x = own[0] - mirror_gap
        best, best_cost = own, math.inf
        for level in range(-levels, levels + 1):
            dy = level * height / 2
            right = own + np.array([0.0, dy, 0.0, dy])
            left = np.array(
                [dot_x - mirror_gap - width, own[1] + dy, dot_x - mirror_gap, own[3] + dy]
            )
            for start, direction in ((right, 1), (left, -1)):
                box = _slide(start, obstacles, direction, pad)
                inside = box[0] >= x_lo and box[2] <= x_hi and box[1] >= y_lo and box[3] <= y_hi
                cost = math.hypot(box[0] - own[0] + (box[2] - own[2]), 2 * dy) / 2
                if inside and cost < best_cost - 1e-9:
                    best, best_cost = box, cost
        out[i] = best
        placed.append(i)
    return out
