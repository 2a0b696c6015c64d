"""How sure a difference in AP is: a paired bootstrap over test frames.

The cpu benchmark scores 220 test frames; two methods a few tenths of a point apart may swap
places on another draw of frames. Frames (not entries) are resampled with replacement, because
the agents of one frame see the same cars; every method is scored on the same resampled frames,
so the spread of a *difference* is measured, not guessed from two separate intervals.

Each resample reuses the per-detection outcomes of `evaluate.match_detections` (a detection's
match depends only on its own entry), weighting each entry by how often its frame was drawn:
the AP of the weighted ranking equals the AP of the resampled list of entries.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.evaluate import DetectionMatches, ap_from_precision_recall


@dataclass(frozen=True)
class BootstrapAP:
    """AP of one method on the full set and on each resample (fractions, not %)."""

    ap: float
    samples: np.ndarray  #: (num_samples,)

    def interval(self, level: float = 0.95) -> tuple[float, float]:
        """The percentile interval holding `level` of the resampled APs."""
        lo, hi = np.quantile(self.samples, [(1 - level) / 2, (1 + level) / 2])
        return float(lo), float(hi)


def weighted_ap(matches: DetectionMatches, entry_weight: np.ndarray) -> float:
    """AP when entry e counts `entry_weight[e]` times (0: left out); all-point, as `evaluate`."""
    w = np.asarray(entry_weight, dtype=np.float64)
    if w.shape != matches.entry_ground_truth.shape:
        raise ValueError(
            f"entry_weight has shape {w.shape}, expected ({matches.entry_ground_truth.size},)"
        )
    num_gt = float(np.dot(w, matches.entry_ground_truth))
    if num_gt == 0:
        return float("nan")
    dw = w[matches.entry]
    tp = np.cumsum(dw * matches.true_positive)
    count = np.cumsum(dw)
    keep = dw > 0  # a left-out detection adds no point to the curve
    return ap_from_precision_recall(tp[keep] / count[keep], tp[keep] / num_gt)


def bootstrap_ap(
    methods: Sequence[DetectionMatches],
    entry_frame: np.ndarray,
    num_samples: int = 1000,
    seed: int = 0,
) -> list[BootstrapAP]:
    """Paired bootstrap: the same `num_samples` resamples of frames for every method.

    `entry_frame` (E,) gives the frame of each entry; every method must have the same E
    entries (the same test set scored). Deterministic for a given `seed`.
    """
    frames = np.asarray(entry_frame)
    if num_samples < 1:
        raise ValueError(f"num_samples must be >= 1, got {num_samples}")
    for k, m in enumerate(methods):
        if m.entry_ground_truth.shape != frames.shape:
            raise ValueError(
                f"methods[{k}] has {m.entry_ground_truth.size} entries but entry_frame has "
                f"{frames.size}; score every method on the same test set"
            )
    ids, frame_of_entry = np.unique(frames, return_inverse=True)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(ids), size=(num_samples, len(ids)))
    samples = np.empty((len(methods), num_samples))
    for s in range(num_samples):
        entry_weight = np.bincount(draws[s], minlength=len(ids))[frame_of_entry]
        for k, m in enumerate(methods):
            samples[k, s] = weighted_ap(m, entry_weight)
    full = np.ones(frames.size)
    return [BootstrapAP(weighted_ap(m, full), samples[k]) for k, m in enumerate(methods)]


def difference_summary(a: BootstrapAP, b: BootstrapAP, level: float = 0.95) -> dict[str, float]:
    """AP(a) - AP(b) on the full set, its percentile interval and how often a > b resampled."""
    diff = a.samples - b.samples
    lo, hi = np.quantile(diff, [(1 - level) / 2, (1 + level) / 2])
    return {
        "difference": a.ap - b.ap,
        "low": float(lo),
        "high": float(hi),
        "fraction_a_better": float(np.mean(diff > 0)),
    }
