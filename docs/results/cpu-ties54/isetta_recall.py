"""Recall (any score) of the Isettas (w < 1.6 m) vs other cars, from a run's detection files."""
import json, sys
import numpy as np
from benchmark.rotated_iou import rotated_iou_matrix
for path in sys.argv[1:]:
    d = json.load(open(path))
    hit = {"isetta": [0, 0, 0], "other": [0, 0, 0]}
    for e in d["entries"]:
        gt = np.asarray(e["ground_truth"], float).reshape(-1, 5)
        pr = np.asarray(e["boxes"], float).reshape(-1, 5)
        if len(gt) == 0:
            continue
        iou = rotated_iou_matrix(gt, pr).max(axis=1) if len(pr) else np.zeros(len(gt))
        small = gt[:, 2] < 1.6
        for name, m in (("isetta", small), ("other", ~small)):
            hit[name][0] += int(m.sum()); hit[name][1] += int((iou[m] >= 0.5).sum()); hit[name][2] += int((iou[m] >= 0.7).sum())
    print(path.split("runs/")[-1], {k: f"n={v[0]} r50={v[1]/max(v[0],1):.2f} r70={v[2]/max(v[0],1):.2f}" for k, v in hit.items()})
