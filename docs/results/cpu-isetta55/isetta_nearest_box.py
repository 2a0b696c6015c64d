"""Per detection file: how many test Isettas have a detected box within 1 m of their centre,
and that box's median width, length, score and centre distance (session 55):

    python docs/results/cpu-isetta55/isetta_nearest_box.py runs/isetta55-s9/*/detections_*.json
"""

import json
import sys

import numpy as np

ISETTA_MAX_WIDTH_M = 1.6

for path in sys.argv[1:]:
    near, missing, n = [], 0, 0
    for entry in json.load(open(path))["entries"]:
        gt = np.asarray(entry["ground_truth"], float).reshape(-1, 5)
        boxes = np.asarray(entry["boxes"], float).reshape(-1, 5)
        scores = np.asarray(entry["scores"], float).reshape(-1)
        for car in gt[gt[:, 2] < ISETTA_MAX_WIDTH_M]:
            n += 1
            dist = np.hypot(*(boxes[:, :2] - car[:2]).T) if len(boxes) else np.zeros(0)
            if len(dist) == 0 or dist.min() > 1.0:
                missing += 1
                continue
            i = dist.argmin()
            near.append((boxes[i, 2], boxes[i, 3], scores[i], dist[i]))
    median = np.median(np.array(near), axis=0) if near else [np.nan] * 4
    print(
        f"{path}: {n} Isettas, {missing} with no box within 1 m; nearest box w / l median "
        f"{median[0]:.2f} / {median[1]:.2f} m, score {median[2]:.2f}, {median[3]:.2f} m off"
    )
