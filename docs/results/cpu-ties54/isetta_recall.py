"""Recall (at any score) of the Isettas (width < 1.6 m) and of the other cars at IoU 0.5 / 0.7.

Reads a run's `detections_<row>.json` files (`benchmark.detections_file`):

    python docs/results/cpu-ties54/isetta_recall.py runs/ties54-s8/disconet/detections_*.json
"""

import json
import sys

import numpy as np

from benchmark.rotated_iou import rotated_iou_matrix

ISETTA_MAX_WIDTH_M = 1.6  # the 1.48 m Isetta; every other model is at least 1.79 m wide


def recall_by_size(path: str) -> dict[str, tuple[int, float, float]]:
    """{"isetta" | "other": (cars, recall at IoU 0.5, recall at IoU 0.7)} of one detection file."""
    counts = {"isetta": [0, 0, 0], "other": [0, 0, 0]}
    for entry in json.load(open(path))["entries"]:
        gt = np.asarray(entry["ground_truth"], float).reshape(-1, 5)
        pred = np.asarray(entry["boxes"], float).reshape(-1, 5)
        if len(gt) == 0:
            continue
        best = rotated_iou_matrix(gt, pred).max(axis=1) if len(pred) else np.zeros(len(gt))
        small = gt[:, 2] < ISETTA_MAX_WIDTH_M
        for name, mask in (("isetta", small), ("other", ~small)):
            c = counts[name]
            c[0] += int(mask.sum())
            c[1] += int((best[mask] >= 0.5).sum())
            c[2] += int((best[mask] >= 0.7).sum())
    return {k: (n, hit50 / max(n, 1), hit70 / max(n, 1)) for k, (n, hit50, hit70) in counts.items()}


if __name__ == "__main__":
    for path in sys.argv[1:]:
        cells = [
            f"{k} n={n} recall@0.5 {r50:.2f} recall@0.7 {r70:.2f}"
            for k, (n, r50, r70) in recall_by_size(path).items()
        ]
        print(path, "  ".join(cells))
