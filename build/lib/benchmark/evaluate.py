"""Average precision of BEV car detections at rotated-box IoU thresholds (docs/evaluation.md).

How we score, in short: one *entry* per (test frame, agent) pair; all entries are pooled into
one ranking by score; inside its own entry a detection is matched, VOC style, to the ground-truth
box it overlaps most; it is a true positive when that IoU is >= the threshold and that box was not
already taken by a higher-ranked detection, a false positive otherwise. AP is the area under the
all-point interpolated precision-recall curve (VOC 2010+). Entries without detections still count
their ground truth as misses. The matching is vectorised: no Python loop over boxes or frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.rotated_iou import as_boxes, may_overlap, rotated_iou_pairs

IOU_THRESHOLDS = (0.5, 0.7)  # the paper's AP@0.5 and AP@0.7


@dataclass(frozen=True)
class FrameDetections:
    """Detections of one (frame, agent) entry: (N, 5) boxes (x, y, w, l, yaw) and (N,) scores."""

    boxes: np.ndarray
    scores: np.ndarray


@dataclass(frozen=True)
class FrameGroundTruth:
    """Ground truth of one (frame, agent) entry: (M, 5) boxes (x, y, w, l, yaw)."""

    boxes: np.ndarray


@dataclass(frozen=True)
class PrecisionRecall:
    """The pooled ranking at one IoU threshold: one point per detection, best score first.

    `precision`, `recall`, `scores` and `true_positive` are (K,) arrays over the K detections;
    `num_ground_truth` is the number of ground-truth boxes of all entries; `ap` the all-point AP.
    """

    iou_threshold: float
    precision: np.ndarray
    recall: np.ndarray
    scores: np.ndarray
    true_positive: np.ndarray
    num_ground_truth: int
    ap: float


@dataclass(frozen=True)
class _Pooled:
    """Every entry's boxes concatenated, with each detection's best-overlapping ground truth."""

    scores: np.ndarray  # (D,) detection scores, entries in input order
    entry: np.ndarray  # (D,) index of each detection's entry
    entry_ground_truth: np.ndarray  # (E,) ground-truth boxes of each entry
    best_iou: np.ndarray  # (D,) IoU with the most-overlapping ground truth of its entry (0: none)
    best_gt: np.ndarray  # (D,) global index of that ground-truth box, -1 when none overlaps

    @property
    def num_ground_truth(self) -> int:
        return int(self.entry_ground_truth.sum())

    def ranking(self) -> np.ndarray:
        """Detection indices best score first; ties: entry order, then box order."""
        return np.argsort(-self.scores, kind="stable")


def _entry_detections(entry: FrameDetections | tuple, index: int) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(entry, FrameDetections):
        boxes, scores = entry.boxes, entry.scores
    elif isinstance(entry, tuple) and len(entry) == 2:
        boxes, scores = entry
    else:
        raise ValueError(
            f"detections[{index}] must be a FrameDetections or a (boxes, scores) pair, "
            f"got {type(entry).__name__}"
        )
    b = as_boxes(boxes, f"detections[{index}].boxes")
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape[0] != b.shape[0]:
        raise ValueError(
            f"detections[{index}] has {b.shape[0]} boxes but {s.shape[0]} scores; they must match"
        )
    if not np.isfinite(s).all():
        raise ValueError(f"detections[{index}].scores contains non-finite values")
    return b, s


def _entry_ground_truth(entry: FrameGroundTruth | np.ndarray, index: int) -> np.ndarray:
    boxes = entry.boxes if isinstance(entry, FrameGroundTruth) else entry
    return as_boxes(boxes, f"ground_truths[{index}]")


def _pool(
    detections: Sequence[FrameDetections | tuple],
    ground_truths: Sequence[FrameGroundTruth | np.ndarray],
) -> _Pooled:
    if len(detections) != len(ground_truths):
        raise ValueError(
            f"detections and ground_truths must have one entry per (frame, agent) each, "
            f"got {len(detections)} and {len(ground_truths)}"
        )
    dets = [_entry_detections(d, i) for i, d in enumerate(detections)]
    gts = [_entry_ground_truth(g, i) for i, g in enumerate(ground_truths)]
    n_det = np.array([b.shape[0] for b, _ in dets], dtype=np.int64)
    n_gt = np.array([g.shape[0] for g in gts], dtype=np.int64)
    det_boxes = np.concatenate([b for b, _ in dets] + [np.zeros((0, 5))])
    scores = np.concatenate([s for _, s in dets] + [np.zeros(0)])
    gt_boxes = np.concatenate(gts + [np.zeros((0, 5))])
    num_det = det_boxes.shape[0]
    best_iou = np.zeros(num_det)
    best_gt = np.full(num_det, -1, dtype=np.int64)
    det_entry = np.repeat(np.arange(len(dets)), n_det)
    if num_det == 0 or gt_boxes.shape[0] == 0:
        return _Pooled(scores, det_entry, n_gt, best_iou, best_gt)

    # Every (detection, ground truth) pair of the same entry, without a loop over entries.
    gt_start = np.concatenate([[0], np.cumsum(n_gt)[:-1]])
    pairs_per_det = n_gt[det_entry]
    det_idx = np.repeat(np.arange(num_det), pairs_per_det)
    first_pair = np.concatenate([[0], np.cumsum(pairs_per_det)[:-1]])
    offset = np.arange(det_idx.size) - np.repeat(first_pair, pairs_per_det)
    gt_idx = gt_start[det_entry[det_idx]] + offset
    near = may_overlap(det_boxes[det_idx], gt_boxes[gt_idx])
    det_idx, gt_idx = det_idx[near], gt_idx[near]
    iou = rotated_iou_pairs(det_boxes[det_idx], gt_boxes[gt_idx])
    overlapping = iou > 0
    det_idx, gt_idx, iou = det_idx[overlapping], gt_idx[overlapping], iou[overlapping]
    # Best ground truth per detection: highest IoU, the lower index on a tie (as np.argmax).
    order = np.lexsort((gt_idx, -iou, det_idx))
    det_idx, gt_idx, iou = det_idx[order], gt_idx[order], iou[order]
    first = np.ones(det_idx.size, dtype=bool)
    first[1:] = det_idx[1:] != det_idx[:-1]
    best_iou[det_idx[first]] = iou[first]
    best_gt[det_idx[first]] = gt_idx[first]
    return _Pooled(scores, det_entry, n_gt, best_iou, best_gt)


def ap_from_precision_recall(precision: np.ndarray, recall: np.ndarray) -> float:
    """All-point interpolated AP (VOC 2010+) of (K,) precision/recall points in ranking order.

    The precision envelope p_interp(r) = max_{r' >= r} p(r') is integrated over recall: the sum of
    (r_k - r_{k-1}) * p_interp(r_k) over the points where recall rises.
    """
    p = np.asarray(precision, dtype=np.float64).reshape(-1)
    r = np.asarray(recall, dtype=np.float64).reshape(-1)
    if p.shape != r.shape:
        raise ValueError(
            f"precision and recall must have the same length, got {p.size} and {r.size}"
        )
    if p.size == 0:
        return 0.0
    mrec = np.concatenate([[0.0], r, [1.0]])
    mpre = np.concatenate([[0.0], p, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    rises = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[rises + 1] - mrec[rises]) * mpre[rises + 1]))


def _outcomes(
    pooled: _Pooled, iou_threshold: float, counted: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """(ranked detection indices, true_positive per ranked detection, ground truth counted).

    `counted` (G,) bool over all ground truth keeps a subset (`subset_matches`): detections
    that hit an uncounted box are dropped from the ranking."""
    if not 0.0 < iou_threshold <= 1.0:
        raise ValueError(f"iou_threshold must be in (0, 1], got {iou_threshold}")
    ranked = pooled.ranking()
    best_gt = pooled.best_gt[ranked]
    hit = (best_gt >= 0) & (pooled.best_iou[ranked] >= iou_threshold)
    # A ground-truth box goes to the highest-ranked detection that hits it; the rest are FPs.
    true_positive = np.zeros(ranked.size, dtype=bool)
    hit_ranks = np.flatnonzero(hit)
    _, first = np.unique(best_gt[hit_ranks], return_index=True)
    true_positive[hit_ranks[first]] = True
    if counted is None:
        return ranked, true_positive, pooled.num_ground_truth
    uncounted_hit = np.zeros_like(hit)
    uncounted_hit[hit] = ~counted[best_gt[hit]]
    kept = ~uncounted_hit
    return ranked[kept], true_positive[kept], int(np.count_nonzero(counted))


def _curve(
    pooled: _Pooled,
    iou_threshold: float,
    counted: np.ndarray | None = None,
    outcomes: tuple[np.ndarray, np.ndarray, int] | None = None,
) -> PrecisionRecall:
    """The curve of `_outcomes(pooled, iou_threshold, counted)` (pass them if already computed)."""
    ranked, true_positive, num_gt = outcomes or _outcomes(pooled, iou_threshold, counted)
    tp = np.cumsum(true_positive)
    precision = tp / np.arange(1, ranked.size + 1)
    if num_gt == 0:
        recall = np.full(ranked.size, np.nan)
        ap = float("nan")
    else:
        recall = tp / num_gt
        ap = ap_from_precision_recall(precision, recall)
    return PrecisionRecall(
        iou_threshold=float(iou_threshold),
        precision=precision,
        recall=recall,
        scores=pooled.scores[ranked],
        true_positive=true_positive,
        num_ground_truth=num_gt,
        ap=ap,
    )


def precision_recall_curve(
    detections: Sequence[FrameDetections | tuple],
    ground_truths: Sequence[FrameGroundTruth | np.ndarray],
    iou_threshold: float,
) -> PrecisionRecall:
    """The pooled precision-recall curve behind `average_precision` (same inputs), for plots."""
    return _curve(_pool(detections, ground_truths), iou_threshold)


def average_precision(
    detections: Sequence[FrameDetections | tuple],
    ground_truths: Sequence[FrameGroundTruth | np.ndarray],
    iou_threshold: float = 0.5,
) -> float:
    """BEV average precision of car detections at one rotated-box IoU threshold.

    Input format: one entry per (frame, agent) pair, the two sequences aligned and equally long.

    - `detections[k]`: a `FrameDetections(boxes, scores)` or a plain `(boxes, scores)` tuple;
      `boxes` is (N, 5) float as (x, y, w, l, yaw) -- centre x and y in metres, width (across
      the heading) and length (along it) in metres, yaw in radians counter-clockwise from +x --
      and `scores` is (N,) float, higher = more confident. N may be 0.
    - `ground_truths[k]`: a `FrameGroundTruth(boxes)` or a plain (M, 5) array, same layout. M may
      be 0. Any frame (an agent's LiDAR frame, the global frame) works, as long as entry k's
      detections and ground truth share it.

    Scoring: all detections of all entries are ranked by score (ties: earlier entry, then
    earlier box). Each detection is compared only with the ground truth of its own entry and
    matched to the box with the highest IoU; it is a true positive when that IoU is
    >= `iou_threshold` and no higher-ranked detection took that box, a false positive otherwise
    (so a duplicate is a false positive). Every ground-truth box counts, entries without
    detections included (as misses). AP = area under the all-point interpolated
    precision-recall curve (VOC 2010+), in [0, 1].

    Returns NaN when there is no ground-truth box at all (recall is undefined); 0.0 when there is
    ground truth but no detection.
    """
    return _curve(_pool(detections, ground_truths), iou_threshold).ap


def evaluate_detections(
    detections: Sequence[FrameDetections | tuple],
    ground_truths: Sequence[FrameGroundTruth | np.ndarray],
    iou_thresholds: Sequence[float] = IOU_THRESHOLDS,
) -> dict[float, float]:
    """{iou_threshold: AP} for every threshold, sharing one IoU computation (inputs as
    `average_precision`)."""
    pooled = _pool(detections, ground_truths)
    return {float(t): _curve(pooled, t).ap for t in iou_thresholds}


@dataclass(frozen=True)
class DetectionMatches:
    """Each detection's outcome at one IoU threshold, with the entry it belongs to.

    A ground-truth box belongs to one entry, so whether a detection is a true positive depends
    only on its own entry: these outcomes stay valid for any multiset of the entries, which is
    what a bootstrap over test frames needs (`benchmark.significance`).
    """

    iou_threshold: float
    entry: np.ndarray  #: (D,) entry index of each detection, in ranking order (best score first)
    scores: np.ndarray  #: (D,) in ranking order
    true_positive: np.ndarray  #: (D,) bool, in ranking order
    entry_ground_truth: np.ndarray  #: (E,) number of ground-truth boxes of each entry


def match_detections(
    detections: Sequence[FrameDetections | tuple],
    ground_truths: Sequence[FrameGroundTruth | np.ndarray],
    iou_thresholds: Sequence[float] = IOU_THRESHOLDS,
) -> dict[float, DetectionMatches]:
    """{iou_threshold: DetectionMatches}: the matching behind `average_precision` (same
    inputs), kept per detection and entry."""
    pooled = _pool(detections, ground_truths)
    entry_ranked = pooled.entry[pooled.ranking()]
    out = {}
    for t in iou_thresholds:
        curve = _curve(pooled, t)
        out[float(t)] = DetectionMatches(
            iou_threshold=float(t),
            entry=entry_ranked,
            scores=curve.scores,
            true_positive=curve.true_positive,
            entry_ground_truth=pooled.entry_ground_truth,
        )
    return out


def _counted_mask(
    counted: Sequence[np.ndarray], ground_truths: Sequence[FrameGroundTruth | np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """(G,) bool over all ground truth in pooled order, and (E,) counted boxes per entry."""
    if len(counted) != len(ground_truths):
        raise ValueError(
            f"counted must have one mask per entry, got {len(counted)} for "
            f"{len(ground_truths)} entries"
        )
    masks = []
    for k, (c, g) in enumerate(zip(counted, ground_truths, strict=True)):
        m = np.asarray(c, dtype=bool).reshape(-1)
        n = _entry_ground_truth(g, k).shape[0]
        if m.shape[0] != n:
            raise ValueError(f"counted[{k}] has {m.shape[0]} flags for {n} ground-truth boxes")
        masks.append(m)
    flat = np.concatenate(masks + [np.zeros(0, dtype=bool)])
    return flat, np.array([int(m.sum()) for m in masks], dtype=np.int64)


def subset_matches(
    detections: Sequence[FrameDetections | tuple],
    ground_truths: Sequence[FrameGroundTruth | np.ndarray],
    counted: Sequence[np.ndarray],
    iou_thresholds: Sequence[float] = IOU_THRESHOLDS,
) -> dict[float, tuple[DetectionMatches, PrecisionRecall]]:
    """AP and recall on a subset of the ground truth, e.g. the cars an agent cannot see itself.

    `counted[k]` is a (M_k,) bool mask over entry k's ground-truth boxes. Matching is done
    against ALL ground truth, as `average_precision`; then, as KITTI does with its "don't care"
    boxes, a detection that hits (IoU >= threshold) an uncounted box is left out of the ranking
    (neither true nor false positive), only counted boxes enter recall, and every other
    detection is scored as usual (a detection of nothing stays a false positive in every
    subset). With every flag True this is exactly `average_precision` / `match_detections`.
    Returns {iou_threshold: (matches for `benchmark.significance`, the curve)}.
    """
    pooled = _pool(detections, ground_truths)
    flat, per_entry = _counted_mask(counted, ground_truths)
    out = {}
    for t in iou_thresholds:
        outcomes = _outcomes(pooled, t, flat)
        curve = _curve(pooled, t, outcomes=outcomes)
        matches = DetectionMatches(
            iou_threshold=float(t),
            entry=pooled.entry[outcomes[0]],
            scores=curve.scores,
            true_positive=curve.true_positive,
            entry_ground_truth=per_entry,
        )
        out[float(t)] = (matches, curve)
    return out
