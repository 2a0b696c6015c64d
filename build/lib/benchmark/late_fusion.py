"""Late collaboration: every agent's final boxes moved into the ego frame, then one global NMS.

This is the "+ late" row of Table 1 (lower-bound + late, upper-bound + late). What an agent sends
is its post-processed box list; the ego agent i keeps the best-scoring box of every overlapping
group. Unlike the reference code, the scores travel with their boxes through the NMS.

Before the NMS the ego drops what it can rule out by itself: boxes on its own vehicle (partners
see and rightly detect it, but it is nobody's ground truth in its own entry, so each such box
was a confident false positive) and, given a crop, boxes whose centre is outside its region (so
that a partner's box of a car on the crop's edge cannot suppress the ego's box of it inside).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchmark.nms import NMS_IOU, rotated_nms_many
from benchmark.rotated_iou import as_boxes, rotated_iou_matrix

#: a BEV region ((x_min, x_max), (y_min, y_max)) in metres, min included, max excluded
Region = tuple[tuple[float, float], tuple[float, float]]


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def transform_boxes(a_SE3_b: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """(N, 5) BEV boxes (x, y, w, l, yaw) in frame b -> frame a via the (4, 4) `a_SE3_b`.

    The centre is rotated and translated; the yaw gains the transform's rotation about +z (the
    BEV view ignores roll and pitch); sizes are unchanged.
    """
    t = np.asarray(a_SE3_b, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"a_SE3_b must be a (4, 4) transform, got shape {t.shape}")
    b = as_boxes(boxes_b)
    out = b.copy()
    out[:, :2] = b[:, :2] @ t[:2, :2].T + t[:2, 3]
    out[:, 4] = wrap_angle(b[:, 4] + np.arctan2(t[1, 0], t[0, 0]))
    return out


def late_fuse(
    boxes_per_agent: Sequence[np.ndarray],
    scores_per_agent: Sequence[np.ndarray],
    lidar_i_SE3_lidar_k: Sequence[np.ndarray],
    nms_iou: float = NMS_IOU,
    own_box: np.ndarray | None = None,
    region: Region | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fuse the agents' detections in the ego agent i's LiDAR frame.

    boxes_per_agent[k]: (N_k, 5) boxes of agent k in ITS lidar frame; scores_per_agent[k]: (N_k,);
    lidar_i_SE3_lidar_k[k]: (4, 4) T(k -> i) (identity for the ego itself). Returns
    ((K, 5) boxes in agent i's frame, (K,) scores), best score first, after one rotated NMS at
    `nms_iou` over all agents' boxes together.

    own_box: the ego's own vehicle (5,) in its frame (None or NaN: not known); boxes whose IoU
    with it exceeds `nms_iou` are dropped first, as if it were the best-scored detection of the
    NMS, and it is not returned. region: boxes whose centre lies outside it are dropped first.
    """
    fusion = (boxes_per_agent, scores_per_agent, lidar_i_SE3_lidar_k)
    own = None if own_box is None else [own_box]
    return late_fuse_many([fusion], nms_iou, own, region)[0]


def late_fuse_many(
    fusions: Sequence[tuple[Sequence[np.ndarray], Sequence[np.ndarray], Sequence[np.ndarray]]],
    nms_iou: float = NMS_IOU,
    own_boxes: Sequence[np.ndarray | None] | None = None,
    region: Region | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`late_fuse(*fusions[f], nms_iou, own_boxes[f], region)` of every fusion f, e.g. every
    ego of every test frame, with their NMS batched (`benchmark.nms.rotated_nms_many`): the
    same boxes, far fewer numpy calls."""
    if own_boxes is not None and len(own_boxes) != len(fusions):
        raise ValueError(
            f"own_boxes needs one entry per fusion ({len(fusions)}), got {len(own_boxes)}"
        )
    gathered = []
    for f, fusion in enumerate(fusions):
        boxes, scores = _in_ego_frame(*fusion)
        keep = _not_ruled_out(boxes, nms_iou, None if own_boxes is None else own_boxes[f], region)
        gathered.append((boxes[keep], scores[keep]))
    keeps = rotated_nms_many(gathered, nms_iou)
    return [(b[keep], s[keep]) for (b, s), keep in zip(gathered, keeps, strict=True)]


def _not_ruled_out(
    boxes: np.ndarray, nms_iou: float, own_box: np.ndarray | None, region: Region | None
) -> np.ndarray:
    """(N,) bool: the boxes neither on the ego's own vehicle nor outside its region."""
    keep = np.ones(len(boxes), dtype=bool)
    if region is not None:
        (x0, x1), (y0, y1) = region
        x, y = boxes[:, 0], boxes[:, 1]
        keep &= (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
    if own_box is not None and len(boxes):
        own = np.asarray(own_box, dtype=np.float64).reshape(-1)
        if own.shape != (5,):
            raise ValueError(f"own_box must be one (x, y, w, l, yaw) box, got shape {own.shape}")
        if np.isfinite(own).all():
            keep &= rotated_iou_matrix(own[None], boxes)[0] <= nms_iou
    return keep


def _in_ego_frame(
    boxes_per_agent: Sequence[np.ndarray],
    scores_per_agent: Sequence[np.ndarray],
    lidar_i_SE3_lidar_k: Sequence[np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Every agent's boxes moved into the ego frame and concatenated, with their scores."""
    if not len(boxes_per_agent) == len(scores_per_agent) == len(lidar_i_SE3_lidar_k):
        raise ValueError(
            "boxes_per_agent, scores_per_agent and lidar_i_SE3_lidar_k need one entry per agent, "
            f"got {len(boxes_per_agent)}, {len(scores_per_agent)} and {len(lidar_i_SE3_lidar_k)}"
        )
    moved, scores = [np.zeros((0, 5))], [np.zeros(0)]
    for k, (boxes, agent_scores, transform) in enumerate(
        zip(boxes_per_agent, scores_per_agent, lidar_i_SE3_lidar_k, strict=True)
    ):
        s = np.asarray(agent_scores, dtype=np.float64).reshape(-1)
        b = transform_boxes(transform, boxes)
        if s.shape[0] != b.shape[0]:
            raise ValueError(f"agent {k} has {b.shape[0]} boxes but {s.shape[0]} scores")
        moved.append(b)
        scores.append(s)
    return np.concatenate(moved), np.concatenate(scores)
