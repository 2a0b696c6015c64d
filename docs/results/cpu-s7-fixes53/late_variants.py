"""Which part of fix 1 moves the "+ late" rows: re-fuse a row's per-agent detections four ways.

Run from the repository root: `.venv/bin/python docs/results/cpu-s7-fixes53/late_variants.py
runs/late-s53 lower-bound` (and `upper-bound`). It reads `<run>/all/detections_<row>.json` (each
agent's own boxes), the frames' poses, own boxes and ground truth from the run's cache, fuses
every ego's entry with and without dropping the ego's own vehicle and with the crop before or
after the NMS, and prints AP@0.5 / AP@0.7 of each (both on: the row's "+ late" AP exactly).
"""

import json
import sys
from collections import defaultdict

import numpy as np

from benchmark.cache import BevCache
from benchmark.detections_file import read_detections
from benchmark.evaluate import evaluate_detections
from benchmark.late_fusion import late_fuse_many

CACHE_KEY = "07ffc3e3d04c4096"  # this run's cache (format 2, which has the own boxes)
REGION = ((-32.0, 32.0), (-32.0, 32.0))


def main(run_dir: str, row: str) -> None:
    cache = BevCache(f"{run_dir}/cache/{CACHE_KEY}")
    labels = {}
    for i in range(cache.num_frames("test")):
        lab = cache.labels("test", i)
        labels[lab.sample_token] = lab
    path = f"{run_dir}/all/detections_{row}.json"
    with open(path) as f:
        keys = [(e["sample_token"], e["agent"]) for e in json.load(f)["entries"]]
    frames = defaultdict(dict)
    for (token, k), d in zip(keys, read_detections(path).detections, strict=True):
        frames[token][k] = d
    for own_on in (False, True):
        for crop_first in (False, True):
            fusions, owns, gts = [], [], []
            for token, per_agent in frames.items():
                lab = labels[token]
                slots = list(lab.agent_indices)
                boxes = [per_agent[k].boxes for k in slots]
                scores = [per_agent[k].scores for k in slots]
                for i in range(len(slots)):
                    t = [
                        lab.lidar_i_SE3_lidar_j[i, j].astype(np.float64) for j in range(len(slots))
                    ]
                    fusions.append((boxes, scores, t))
                    owns.append(lab.own_boxes[i].astype(np.float64) if own_on else None)
                    gts.append(lab.boxes_of(i).astype(np.float64))
            fused = late_fuse_many(fusions, 0.01, owns, REGION if crop_first else None)
            out = []
            for b, s in fused:  # the crop after the NMS, as before fix 1 (a no-op when first)
                keep = (b[:, 0] >= -32) & (b[:, 0] < 32) & (b[:, 1] >= -32) & (b[:, 1] < 32)
                out.append((b[keep], s[keep]))
            ap = evaluate_detections(out, gts, (0.5, 0.7))
            print(
                f"{row}: own vehicle dropped={own_on!s:5} crop before NMS={crop_first!s:5} "
                f"AP@0.5 {100 * ap[0.5]:.1f}  AP@0.7 {100 * ap[0.7]:.1f}"
            )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
