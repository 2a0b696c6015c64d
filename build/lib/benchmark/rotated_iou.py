"""Exact IoU of rotated BEV boxes (x, y, w, l, yaw), vectorised over box pairs.

Both boxes of a pair are convex quadrilaterals, so their intersection is the convex polygon whose
vertices are (a) the corners of either box that lie inside the other and (b) the crossings of
their edges: at most 4 + 4 + 16 = 24 candidate points a pair. Sorting the valid candidates by
angle about their mean and applying the shoelace formula gives the intersection area. Every step
is a numpy operation over all pairs at once; a circumscribed-circle test first discards the pairs
that cannot overlap, so only candidate pairs pay for the polygon work.

Boxes follow `sim.geometry.bev_box_corners`: `l` runs along the yaw, `w` across it; metres and
radians; any frame, as long as both arguments share it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim.geometry import bev_box_corners

_INSIDE_TOL_M = 1e-9  # corners this close to an edge count as inside
_PARALLEL_TOL = 1e-12  # |edge x edge| below this (m^2) treats two edges as parallel
_BOUND_MARGIN = 1e-9  # slack of the IoU bound's test against rounding
_CHUNK_PAIRS = 65_536  # pairs a polygon step works on at once (bounds temporary memory)


def as_boxes(boxes: np.ndarray, name: str = "boxes") -> np.ndarray:
    """(N, 5) float64 copy of `boxes`; ValueError on a wrong shape, non-finite values or negative sizes."""
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.shape == (0,):  # an empty list
        return arr.reshape(0, 5)
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"{name} must have shape (N, 5) as (x, y, w, l, yaw), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains non-finite values; only finite numbers are allowed")
    if (arr[:, 2:4] < 0).any():
        raise ValueError(f"{name} has a negative width or length; sizes must be >= 0")
    return arr


def may_overlap(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """(P,) bool: False where the circumscribed circles of the (P, 5) box pairs are apart."""
    radius_a = 0.5 * np.hypot(boxes_a[:, 2], boxes_a[:, 3])
    radius_b = 0.5 * np.hypot(boxes_b[:, 2], boxes_b[:, 3])
    dist = np.hypot(boxes_a[:, 0] - boxes_b[:, 0], boxes_a[:, 1] - boxes_b[:, 1])
    return dist < radius_a + radius_b


def iou_upper_bound(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """(P,) an upper bound of the IoU of (P, 5) box pairs from their axis-aligned bounding
    boxes: the intersection is at most theirs, so IoU <= I / (area_a + area_b - I)."""

    def extents(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.abs(np.cos(boxes[:, 4])), np.abs(np.sin(boxes[:, 4]))
        half_l, half_w = boxes[:, 3] / 2, boxes[:, 2] / 2
        return half_l * c + half_w * s, half_l * s + half_w * c

    (ax, ay), (bx, by) = extents(boxes_a), extents(boxes_b)
    overlap_x = np.minimum(boxes_a[:, 0] + ax, boxes_b[:, 0] + bx) - np.maximum(
        boxes_a[:, 0] - ax, boxes_b[:, 0] - bx
    )
    overlap_y = np.minimum(boxes_a[:, 1] + ay, boxes_b[:, 1] + by) - np.maximum(
        boxes_a[:, 1] - ay, boxes_b[:, 1] - by
    )
    inter = np.clip(overlap_x, 0.0, None) * np.clip(overlap_y, 0.0, None)
    union = boxes_a[:, 2] * boxes_a[:, 3] + boxes_b[:, 2] * boxes_b[:, 3] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(union > 0, inter / union, np.where(inter > 0, np.inf, 0.0))


def _inside(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(P, K) bool: whether each of K (P, K, 2) points lies in the pair's box (P, 5) (edges included)."""
    dx = points[..., 0] - boxes[:, None, 0]
    dy = points[..., 1] - boxes[:, None, 1]
    c, s = np.cos(boxes[:, 4])[:, None], np.sin(boxes[:, 4])[:, None]
    along = dx * c + dy * s  # along the length
    across = -dx * s + dy * c  # along the width
    return (np.abs(along) <= boxes[:, None, 3] / 2 + _INSIDE_TOL_M) & (
        np.abs(across) <= boxes[:, None, 2] / 2 + _INSIDE_TOL_M
    )


def _intersection_area(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """(P,) intersection area (m^2) of (P, 5) box pairs, exact for convex quads."""
    corners_a = bev_box_corners(boxes_a)  # (P, 4, 2), counter-clockwise
    corners_b = bev_box_corners(boxes_b)
    pairs = boxes_a.shape[0]

    # Edge crossings: edge i of A (p + t r) with edge j of B (q + u s), t, u in [0, 1].
    p = corners_a[:, :, None, :]  # (P, 4, 1, 2)
    r = (np.roll(corners_a, -1, axis=1) - corners_a)[:, :, None, :]
    q = corners_b[:, None, :, :]  # (P, 1, 4, 2)
    s = (np.roll(corners_b, -1, axis=1) - corners_b)[:, None, :, :]
    r_cross_s = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]  # (P, 4, 4)
    qp = q - p
    qp_cross_s = qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]
    qp_cross_r = qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]
    not_parallel = np.abs(r_cross_s) > _PARALLEL_TOL
    safe = np.where(not_parallel, r_cross_s, 1.0)
    t = qp_cross_s / safe
    u = qp_cross_r / safe
    eps = 1e-12
    crossing_ok = not_parallel & (t >= -eps) & (t <= 1 + eps) & (u >= -eps) & (u <= 1 + eps)
    crossing = p + t[..., None] * r  # (P, 4, 4, 2)

    points = np.concatenate(
        [corners_a, corners_b, crossing.reshape(pairs, 16, 2)], axis=1
    )  # (P, 24, 2)
    valid = np.concatenate(
        [_inside(corners_a, boxes_b), _inside(corners_b, boxes_a), crossing_ok.reshape(pairs, 16)],
        axis=1,
    )  # (P, 24)

    count = valid.sum(axis=1)
    centre = (points * valid[..., None]).sum(axis=1) / np.maximum(count, 1)[:, None]
    rel = points - centre[:, None, :]
    angle = np.where(valid, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    order = np.argsort(angle, axis=1, kind="stable")
    rel = np.take_along_axis(rel, order[..., None], axis=1)
    valid = np.take_along_axis(valid, order, axis=1)
    # Invalid slots (sorted last) repeat the first valid point: zero-length edges add no area.
    rel = np.where(valid[..., None], rel, rel[:, :1, :])
    nxt = np.roll(rel, -1, axis=1)
    area = 0.5 * (rel[..., 0] * nxt[..., 1] - rel[..., 1] * nxt[..., 0]).sum(axis=1)
    return np.where(count >= 3, np.abs(area), 0.0)


def rotated_iou_pairs(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """(P,) float64 IoU of box a[k] with box b[k] for (P, 5) arrays (x, y, w, l, yaw).

    Pairs whose circumscribed circles do not meet get 0 without polygon work; zero-area pairs get 0.
    """
    a = as_boxes(boxes_a, "boxes_a")
    b = as_boxes(boxes_b, "boxes_b")
    if a.shape != b.shape:
        raise ValueError(
            f"boxes_a and boxes_b must pair up one to one, got {a.shape} and {b.shape}"
        )
    iou = np.zeros(a.shape[0], dtype=np.float64)
    candidates = np.flatnonzero(may_overlap(a, b))
    area_a = a[:, 2] * a[:, 3]
    area_b = b[:, 2] * b[:, 3]
    for start in range(0, candidates.size, _CHUNK_PAIRS):
        idx = candidates[start : start + _CHUNK_PAIRS]
        inter = _intersection_area(a[idx], b[idx])
        union = area_a[idx] + area_b[idx] - inter
        iou[idx] = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return np.clip(iou, 0.0, 1.0)


def rotated_iou_matrix(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """(N, M) float64 BEV IoU of every (N, 5) box in `boxes_a` with every (M, 5) box in `boxes_b`."""
    return rotated_iou_matrices([(boxes_a, boxes_b)])[0]


def rotated_iou_matrices(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]], at_least: float = 0.0
) -> list[np.ndarray]:
    """`rotated_iou_matrix(a, b)` of every (a, b) of `pairs`, the polygon work of all of them in
    one vectorised pass (many small matrices cost numpy's per-call overhead once, not each).

    With `at_least` > 0 an entry whose IoU cannot reach it (`iou_upper_bound`, with a margin
    for rounding) is 0 without polygon work: for callers that only compare with `at_least`.
    """
    checked = [(as_boxes(a, "boxes_a"), as_boxes(b, "boxes_b")) for a, b in pairs]
    sizes = [len(a) * len(b) for a, b in checked]
    flat = np.zeros(sum(sizes), dtype=np.float64)
    if flat.size:
        rows, cols = [], []
        for a, b in checked:
            r, c = np.divmod(np.arange(len(a) * len(b)), len(b))
            rows.append(a[r])
            cols.append(b[c])
        all_a, all_b = np.concatenate(rows), np.concatenate(cols)
        maybe = may_overlap(all_a, all_b)
        if at_least > 0:
            maybe &= iou_upper_bound(all_a, all_b) >= at_least - _BOUND_MARGIN
        near = np.flatnonzero(maybe)
        flat[near] = rotated_iou_pairs(all_a[near], all_b[near])
    ends = np.cumsum(sizes)
    return [
        flat[end - size : end].reshape(len(a), len(b))
        for (a, b), size, end in zip(checked, sizes, ends, strict=True)
    ]
