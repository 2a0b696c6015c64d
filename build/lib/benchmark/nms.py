"""Rotated non-maximum suppression and the reference post-processing (score > 0.7, NMS IoU 0.01).

Boxes are (N, 5) BEV boxes (x, y, w, l, yaw) in metres/radians, any one frame. Cars do not
overlap in BEV, which is why the reference code suppresses at an IoU as low as 0.01.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchmark.rotated_iou import (
    as_boxes,
    rotated_iou_matrices,
    rotated_iou_matrix,
    rotated_iou_pairs,
)

SCORE_THRESHOLD = 0.7  # reference post-processing: keep scores strictly above this
NMS_IOU = 0.01  # reference post-processing: suppress a box whose IoU with a kept one exceeds this
PRE_NMS_MAX = 1000  # boxes entering NMS at most (highest scores), bounds the NMS work
MAX_DETECTIONS = 100  # boxes a crop may keep after NMS


def _as_scores(scores: np.ndarray, n: int) -> np.ndarray:
    arr = np.asarray(scores, dtype=np.float64).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"scores must have one value per box ({n}), got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise ValueError("scores contain NaN or infinity; only finite numbers are allowed")
    return arr


def score_order(scores: np.ndarray) -> np.ndarray:
    """Indices by descending score; equal scores keep their index order (a stable tie-break)."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


def _check_nms_arguments(iou_threshold: float, max_kept: int | None) -> None:
    if not 0.0 <= iou_threshold <= 1.0:
        raise ValueError(f"iou_threshold must be in [0, 1], got {iou_threshold}")
    if max_kept is not None and max_kept < 1:
        raise ValueError(f"max_kept must be >= 1 or None, got {max_kept}")


def _greedy_nms_many(
    ranked: list[np.ndarray], iou_threshold: float, max_kept: int | None
) -> list[np.ndarray]:
    """Greedy NMS of several independent sets of boxes at once, each in descending score order:
    (K_c,) int64 kept positions per set.

    Round r keeps every set's r-th box: its best box not yet kept or suppressed (everything
    above it is settled, so nothing can suppress it any more), then suppresses, in one IoU call
    for all sets, the open boxes of its set that it overlaps at IoU > `iou_threshold`. Only pairs
    whose circumscribed circles meet are computed. The rounds are as many as the most boxes a
    set keeps, not the sum over sets: numpy's per-call cost is paid per round.
    """
    sizes = np.array([len(r) for r in ranked], dtype=np.int64)
    total = int(sizes.sum())
    kept: list[list[int]] = [[] for _ in ranked]
    if total == 0:
        return [np.zeros(0, dtype=np.int64) for _ in ranked]
    boxes = np.concatenate(ranked)
    set_of = np.repeat(np.arange(len(ranked)), sizes)
    start_of = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    radius = 0.5 * np.hypot(boxes[:, 2], boxes[:, 3])
    open_ = np.ones(total, dtype=bool)  # neither kept nor suppressed yet
    counts = np.zeros(len(ranked), dtype=np.int64)
    while True:
        idx = np.flatnonzero(open_)
        if idx.size == 0:
            break
        sets = set_of[idx]
        first = np.ones(idx.size, dtype=bool)
        first[1:] = sets[1:] != sets[:-1]
        heads = idx[first]  # each set's best open box: kept
        open_[heads] = False
        for head, c in zip(heads.tolist(), set_of[heads].tolist(), strict=True):
            kept[c].append(head - int(start_of[c]))
        counts[set_of[heads]] += 1
        if max_kept is not None:
            open_ &= counts[set_of] < max_kept  # a full set keeps nothing more
        head_of_set = np.full(len(ranked), -1, dtype=np.int64)
        head_of_set[set_of[heads]] = heads
        rest = idx[~first]
        rest = rest[open_[rest]]
        head = head_of_set[set_of[rest]]
        dist = np.hypot(boxes[rest, 0] - boxes[head, 0], boxes[rest, 1] - boxes[head, 1])
        near = dist < radius[rest] + radius[head]
        rest, head = rest[near], head[near]
        if rest.size:
            iou = rotated_iou_pairs(boxes[head], boxes[rest])
            open_[rest[iou > iou_threshold]] = False
    return [np.array(k, dtype=np.int64) for k in kept]


def rotated_nms(
    boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, max_kept: int | None = None
) -> np.ndarray:
    """Greedy NMS: (K,) int64 indices of the kept boxes, in descending score order.

    A box is dropped when its rotated IoU with an already kept, higher-ranked box is strictly
    greater than `iou_threshold`. Ties in score are broken by the lower index first. With
    `max_kept`, the pass stops once that many boxes are kept (same result as truncating).
    IoUs are computed lazily, kept box against the boxes still open, so a dense cluster of
    boxes costs one sweep, not all pairs.
    """
    return rotated_nms_many([(boxes, scores)], iou_threshold, max_kept)[0]


def rotated_nms_many(
    sets: Sequence[tuple[np.ndarray, np.ndarray]],
    iou_threshold: float,
    max_kept: int | None = None,
) -> list[np.ndarray]:
    """`rotated_nms(boxes, scores, ...)` of every (boxes, scores) of `sets`, each on its own
    (the same indices), with the IoU work of all of them batched (`_greedy_nms_many`)."""
    _check_nms_arguments(iou_threshold, max_kept)
    checked = [(as_boxes(b), s) for b, s in sets]
    orders = [score_order(_as_scores(s, b.shape[0])) for b, s in checked]
    ranked = [b[order] for (b, _), order in zip(checked, orders, strict=True)]
    kept = _greedy_nms_many(ranked, iou_threshold, max_kept)
    return [order[k] for order, k in zip(orders, kept, strict=True)]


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
    return postprocess_many(
        [(boxes, scores)], score_threshold, nms_iou, max_detections, pre_nms_max, merge_iou
    )[0]


def postprocess_many(
    crops: Sequence[tuple[np.ndarray, np.ndarray]],
    score_threshold: float = SCORE_THRESHOLD,
    nms_iou: float = NMS_IOU,
    max_detections: int | None = MAX_DETECTIONS,
    pre_nms_max: int | None = PRE_NMS_MAX,
    merge_iou: float | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`postprocess_detections` of every (boxes, scores) crop of `crops`, each on its own (the
    same results), with the IoU work of all of them batched: one call per NMS round and one for
    the votes, where crop by crop paid numpy's per-call cost once per kept box."""
    for name, value in (("max_detections", max_detections), ("pre_nms_max", pre_nms_max)):
        if value is not None and value < 1:
            raise ValueError(f"{name} must be >= 1 or None, got {value}")
    _check_nms_arguments(nms_iou, None)  # max_detections: checked above, under its own name
    if merge_iou is not None:
        _check_merge_iou(merge_iou)
    prepared = []
    for boxes, scores in crops:
        b = as_boxes(boxes)
        s = _as_scores(scores, b.shape[0])
        idx = np.flatnonzero(s > score_threshold)
        idx = idx[score_order(s[idx])][:pre_nms_max]
        prepared.append((b, s, idx))
    kept = _greedy_nms_many([b[idx] for b, _, idx in prepared], nms_iou, max_detections)
    keeps = [idx[k] for (_, _, idx), k in zip(prepared, kept, strict=True)]
    if merge_iou is None:
        return [(b[keep], s[keep]) for (b, s, _), keep in zip(prepared, keeps, strict=True)]
    ious = rotated_iou_matrices(  # only IoU >= merge_iou votes: the rest need not be exact
        [(b[keep], b[idx]) for (b, _, idx), keep in zip(prepared, keeps, strict=True)], merge_iou
    )
    return [
        (_vote(b[keep], b[idx], s[idx], iou, merge_iou), s[keep])
        for (b, s, idx), keep, iou in zip(prepared, keeps, ious, strict=True)
    ]
