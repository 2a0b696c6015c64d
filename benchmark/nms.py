"""Rotated non-maximum suppression and the reference post-processing (score > 0.7, NMS IoU 0.01).

Boxes are (N, 5) BEV boxes (x, y, w, l, yaw) in metres/radians, any one frame. Cars do not
overlap in BEV, which is why the reference code suppresses at an IoU as low as 0.01.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.rotated_iou import as_boxes, rotated_iou_matrix, rotated_iou_pairs

SCORE_THRESHOLD = 0.7  # reference post-processing: keep scores strictly above this
NMS_IOU = 0.01  # reference post-processing: suppress a box whose IoU with a kept one exceeds this
PRE_NMS_MAX = 1000  # boxes entering NMS at most (highest scores), bounds the NMS work
MAX_DETECTIONS = 100  # boxes a crop may keep after NMS


def _as_scores(scores: np.ndarray, n: int) -> np.ndarray:
    arr = np.asarray(scores, dtype=np.float64).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"scores must have one value per box ({n}), got {arr.shape[0]}")
    if np.isnan(arr).any():
        raise ValueError("scores contain NaN; only numbers are allowed")
    return arr


def score_order(scores: np.ndarray) -> np.ndarray:
    """Indices by descending score; equal scores keep their index order (a stable tie-break)."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


_PAIR_BLOCK = 4_000_000  # box pairs a distance test looks at at once (bounds temporary memory)


def _near_pairs(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) int64 arrays, i < j, ordered by i then j, of the pairs of (N, 5) boxes whose
    circumscribed circles meet: the only pairs that can have an IoU above 0."""
    n = boxes.shape[0]
    radius = 0.5 * np.hypot(boxes[:, 2], boxes[:, 3])
    rows_per_block = max(1, _PAIR_BLOCK // max(n, 1))
    found_i, found_j = [], []
    for start in range(0, n, rows_per_block):
        rows = slice(start, min(n, start + rows_per_block))
        dist = np.hypot(
            boxes[rows, None, 0] - boxes[None, :, 0], boxes[rows, None, 1] - boxes[None, :, 1]
        )
        near = dist < radius[rows, None] + radius[None, :]
        near &= np.arange(n)[None, :] > np.arange(rows.start, rows.stop)[:, None]
        i, j = np.nonzero(near)
        found_i.append(i + start)
        found_j.append(j)
    if not found_i:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(found_i).astype(np.int64), np.concatenate(found_j).astype(np.int64)


@dataclass(frozen=True)
class _RankedOverlaps:
    """Boxes in descending score order and the rotated IoU of every pair that may overlap."""

    order: np.ndarray  #: (N,) indices of the input boxes, best score first
    i: np.ndarray  #: (P,) rank of the higher-scored box of each pair
    j: np.ndarray  #: (P,) rank of the lower-scored box, i < j
    iou: np.ndarray  #: (P,) their IoU

    @classmethod
    def of(cls, boxes: np.ndarray, scores: np.ndarray) -> _RankedOverlaps:
        order = score_order(scores)
        ranked = boxes[order]
        i, j = _near_pairs(ranked)
        return cls(order, i, j, rotated_iou_pairs(ranked[i], ranked[j]))

    def greedy(self, iou_threshold: float, max_kept: int | None) -> np.ndarray:
        """Ranks kept by greedy NMS: a box goes when a kept higher-ranked box overlaps it at
        IoU > `iou_threshold`. One IoU pass for all pairs, then a walk over the ranks."""
        n = self.order.size
        over = self.iou > iou_threshold
        suppressor, suppressed = self.i[over], self.j[over]  # still ordered by suppressor
        bounds = np.searchsorted(suppressor, np.arange(n + 1))
        alive = np.ones(n, dtype=bool)
        kept: list[int] = []
        for rank in range(n):
            if not alive[rank]:
                continue
            kept.append(rank)
            if max_kept is not None and len(kept) >= max_kept:
                break
            alive[suppressed[bounds[rank] : bounds[rank + 1]]] = False
        return np.array(kept, dtype=np.int64)

    def iou_rows(self, ranks: np.ndarray) -> np.ndarray:
        """(K, N) IoU of the boxes at `ranks` with every box, by rank (1 with themselves)."""
        n = self.order.size
        full = np.zeros((n, n), dtype=np.float64)
        full[self.i, self.j] = self.iou
        full[self.j, self.i] = self.iou
        np.fill_diagonal(full, 1.0)
        return full[ranks]


def _check_nms_arguments(iou_threshold: float, max_kept: int | None) -> None:
    if not 0.0 <= iou_threshold <= 1.0:
        raise ValueError(f"iou_threshold must be in [0, 1], got {iou_threshold}")
    if max_kept is not None and max_kept < 1:
        raise ValueError(f"max_kept must be >= 1 or None, got {max_kept}")


def rotated_nms(
    boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, max_kept: int | None = None
) -> np.ndarray:
    """Greedy NMS: (K,) int64 indices of the kept boxes, in descending score order.

    A box is dropped when its rotated IoU with an already kept, higher-ranked box is strictly
    greater than `iou_threshold`. Ties in score are broken by the lower index first. With
    `max_kept`, the pass stops once that many boxes are kept (same result as truncating).
    The IoUs of every pair whose circumscribed circles meet are computed in one vectorised
    pass (a per-kept-box pass paid numpy's call overhead once per kept box).
    """
    b = as_boxes(boxes)
    s = _as_scores(scores, b.shape[0])
    _check_nms_arguments(iou_threshold, max_kept)
    overlaps = _RankedOverlaps.of(b, s)
    return overlaps.order[overlaps.greedy(iou_threshold, max_kept)]


def _check_merge_iou(merge_iou: float) -> None:
    if not 0.0 < merge_iou <= 1.0:
        raise ValueError(f"merge_iou must be in (0, 1], got {merge_iou}")


def merge_boxes(
    kept: np.ndarray, candidates: np.ndarray, weights: np.ndarray, merge_iou: float
) -> np.ndarray:
    """(K, 5): each kept box replaced by the weighted mean of the candidates whose rotated IoU
    with it is >= `merge_iou` (weighted NMS / box voting).

    A box is the same box at yaw + pi, and (w, l, yaw) the same as (l, w, yaw + pi/2), so each
    candidate is first written in the form whose yaw is within pi/4 of the kept box's. A kept
    box that is among `candidates` always votes for itself (IoU 1).
    """
    k, c = as_boxes(kept, "kept"), as_boxes(candidates, "candidates")
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != c.shape[0]:
        raise ValueError(f"weights must have one value per candidate ({c.shape[0]}), got {len(w)}")
    _check_merge_iou(merge_iou)
    if not len(k) or not len(c):
        return k.copy()
    return _vote(k, c, w, rotated_iou_matrix(k, c), merge_iou)


def _vote(
    k: np.ndarray, c: np.ndarray, w: np.ndarray, iou: np.ndarray, merge_iou: float
) -> np.ndarray:
    """`merge_boxes` given the (K, C) IoU of the kept boxes with the candidates."""
    vote = np.where(iou >= merge_iou, w[None, :], 0.0)  # (K, C)
    total = vote.sum(axis=1)
    out = k.copy()
    has = total > 0
    vote, total = vote[has], total[has, None]
    out[has, :2] = vote @ c[:, :2] / total
    dyaw = np.mod(c[None, :, 4] - k[has, None, 4] + np.pi / 2, np.pi) - np.pi / 2  # (K', C)
    swap = np.abs(dyaw) > np.pi / 4  # the candidate is this box turned by a quarter
    dyaw = np.where(swap, dyaw - np.sign(dyaw) * (np.pi / 2), dyaw)
    width = np.where(swap, c[None, :, 3], c[None, :, 2])
    length = np.where(swap, c[None, :, 2], c[None, :, 3])
    out[has, 2] = (vote * width).sum(axis=1) / total[:, 0]
    out[has, 3] = (vote * length).sum(axis=1) / total[:, 0]
    out[has, 4] = k[has, 4] + (vote * dyaw).sum(axis=1) / total[:, 0]
    return out


def postprocess_detections(
    boxes: np.ndarray,
    scores: np.ndarray,
    score_threshold: float = SCORE_THRESHOLD,
    nms_iou: float = NMS_IOU,
    max_detections: int | None = MAX_DETECTIONS,
    pre_nms_max: int | None = PRE_NMS_MAX,
    merge_iou: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Decoded anchor boxes -> final detections of one agent's crop, as the reference does it.

    Keeps scores > `score_threshold`, the `pre_nms_max` best of those, runs `rotated_nms` at
    `nms_iou`, and keeps at most `max_detections` (None = no cap). With `merge_iou` (weighted
    NMS, not the reference's), each kept box becomes the score-weighted mean of the candidates
    overlapping it at IoU >= `merge_iou`; its score stays the highest. Returns ((K, 5) float64
    boxes, (K,) float64 scores) in descending score order.
    """
    b = as_boxes(boxes)
    s = _as_scores(scores, b.shape[0])
    for name, value in (("max_detections", max_detections), ("pre_nms_max", pre_nms_max)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be >= 1 or None, got {value}")
    _check_nms_arguments(nms_iou, max_detections)
    if merge_iou is not None:
        _check_merge_iou(merge_iou)
    idx = np.flatnonzero(s > score_threshold)
    idx = idx[score_order(s[idx])]
    if pre_nms_max is not None:
        idx = idx[:pre_nms_max]
    overlaps = _RankedOverlaps.of(b[idx], s[idx])  # idx is sorted, so ranks are positions
    kept_ranks = overlaps.greedy(nms_iou, max_detections)
    keep = idx[kept_ranks]
    if merge_iou is not None and keep.size:
        iou = overlaps.iou_rows(kept_ranks)  # the NMS pass's IoUs, reused for the votes
        return _vote(b[keep], b[idx], s[idx], iou, merge_iou), s[keep]
    return b[keep], s[keep]
