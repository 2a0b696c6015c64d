"""Which ground-truth cars an agent sees with its own LiDAR, and which only its partners see.

Collaboration can only pay on the second kind: a car hidden from agent i (occluded or out of
its beams' reach) that another agent's points hit. The benchmark's ground truth holds both
kinds (docs/evaluation.md), so one AP mixes a near-saturated easy part with the part the paper
is about. `benchmarks/ap_by_visibility.py` scores the two apart with
`benchmark.evaluate.subset_matches`.

A box counts as seen by agent i when at least `min_points` of agent i's own points lie inside
it, above `ground_clearance_m` over the box's bottom (the ground under a car's edges falls
inside its box but is not the car).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchmark.configs import BenchConfig
from benchmark.targets import ground_truth_mask
from v2xsim.reader import POINT_ON_FACE_MARGIN_M

GROUND_CLEARANCE_M = 0.3
#: A vehicle's mesh fills its box, so its points lie on the box faces and float32 rounding
#: puts about half of them up to 1e-5 m outside: counted strictly, 29 % of a car's points were
#: missed and 2.2 % of the cars "only partners see" were seen by the agent itself (session 55).
#: The reader's `AgentBox.contains` keeps the same margin.
FACE_TOLERANCE_M = POINT_ON_FACE_MARGIN_M
#: Points are tested against this many boxes at a time, to bound the (boxes x points) arrays.
_BOX_CHUNK = 64


def count_points_in_boxes(
    points: np.ndarray,
    centers_m: np.ndarray,
    sizes_wlh_m: np.ndarray,
    yaws_rad: np.ndarray,
    ground_clearance_m: float = GROUND_CLEARANCE_M,
) -> np.ndarray:
    """(G,) int: how many of (N, >=3) points lie in each 3-D box (its faces
    `FACE_TOLERANCE_M` out), above its bottom + clearance.

    Boxes: (G, 3) centres, (G, 3) width/length/height (length along the heading), (G,) yaws,
    all in the points' frame. Vectorised over points and boxes.
    """
    pts = np.asarray(points, dtype=np.float64)[:, :3]
    c = np.asarray(centers_m, dtype=np.float64).reshape(-1, 3)
    size = np.asarray(sizes_wlh_m, dtype=np.float64).reshape(-1, 3)
    yaw = np.asarray(yaws_rad, dtype=np.float64).reshape(-1)
    if not (len(c) == len(size) == len(yaw)):
        raise ValueError(f"got {len(c)} centres, {len(size)} sizes and {len(yaw)} yaws")
    counts = np.zeros(len(c), dtype=np.int64)
    for start in range(0, len(c), _BOX_CHUNK):
        sl = slice(start, start + _BOX_CHUNK)
        d = pts[None, :, :] - c[sl, None, :]  # (g, N, 3)
        cos, sin = np.cos(yaw[sl])[:, None], np.sin(yaw[sl])[:, None]
        along = d[..., 0] * cos + d[..., 1] * sin
        across = -d[..., 0] * sin + d[..., 1] * cos
        half = size[sl] / 2.0
        outer = half + FACE_TOLERANCE_M
        inside = (
            (np.abs(along) <= outer[:, None, 1])
            & (np.abs(across) <= outer[:, None, 0])
            & (d[..., 2] <= outer[:, None, 2])
            & (d[..., 2] >= -half[:, None, 2] + ground_clearance_m)
        )
        counts[sl] = inside.sum(axis=1)
    return counts


def own_point_counts(
    ds, sample_token: str, config: BenchConfig, ground_clearance_m: float = GROUND_CLEARANCE_M
) -> list[np.ndarray]:
    """Per agent slot of the cached frame (the cache's agent order), each ground-truth box's
    count of that agent's OWN points, in the order of `CachedFrame.boxes_of(slot)`.

    `ds` is a v2xsim reader (`V2XSim`); the boxes are chosen by the same rule as the cache's
    (`benchmark.targets.ground_truth_mask`), so the two line up box for box.
    """
    agents = list(ds.sample_agents(sample_token))[: config.data.max_agents]
    out = []
    for k in agents:
        boxes = ds.agent_boxes(sample_token, k)
        if not boxes:
            out.append(np.zeros(0, dtype=np.int64))
            continue
        centres = np.array([b.center_m for b in boxes], dtype=np.float64)
        hits = np.array([b.num_lidar_pts for b in boxes])
        keep = ground_truth_mask(centres, hits, config.grid)
        sizes = np.array([b.size_wlh_m for b in boxes], dtype=np.float64)[keep]
        yaws = np.array([b.yaw_rad for b in boxes], dtype=np.float64)[keep]
        points = ds.agent_points(sample_token, k, frame="sensor")
        out.append(count_points_in_boxes(points, centres[keep], sizes, yaws, ground_clearance_m))
    return out


def seen_by_self(
    ds,
    frames: Sequence,
    config: BenchConfig,
    min_points: int = 1,
    ground_clearance_m: float = GROUND_CLEARANCE_M,
) -> list[np.ndarray]:
    """One (M, ) bool mask per (frame, agent) entry, in `benchmark.inference.entries` order:
    True where the agent's own points hit the box (>= `min_points`, counting only points more
    than `ground_clearance_m` above its bottom).

    `frames` are the `CachedFrame`s scored, in order. ValueError when the reader's boxes do not
    line up with the cache's (a cache built from another dataset).
    """
    masks = []
    for frame in frames:
        counts = own_point_counts(ds, frame.sample_token, config, ground_clearance_m)
        for slot in range(frame.num_agents):
            cached = frame.boxes_of(slot)
            if slot >= len(counts) or len(counts[slot]) != len(cached):
                raise ValueError(
                    f"sample {frame.sample_token} agent slot {slot}: the cache holds "
                    f"{len(cached)} ground-truth boxes, the dataset gives "
                    f"{len(counts[slot]) if slot < len(counts) else 0}; rebuild the cache"
                )
            masks.append(counts[slot] >= min_points)
    return masks
