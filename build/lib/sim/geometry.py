"""Rigid-body helpers shared by every stage: SE(3) matrices, yaw <-> quaternion, box corners.

Conventions (the dataset's, docs/schema.md): quaternions are (w, x, y, z); yaw is about +z,
counter-clockwise from +x; a 4x4 `a_SE3_b` maps homogeneous points in frame b to frame a.
"""

from __future__ import annotations

import numpy as np


def se3_from_rotation_translation(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(4, 4) float64 transform from a (3, 3) rotation and a (3,) translation."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def rotation_z(yaw_rad: float) -> np.ndarray:
    """(3, 3) rotation about +z by `yaw_rad` (counter-clockwise)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def se3_from_yaw(yaw_rad: float, translation: np.ndarray) -> np.ndarray:
    """(4, 4) transform: rotation about +z by `yaw_rad`, then `translation` (3,)."""
    return se3_from_rotation_translation(rotation_z(yaw_rad), np.asarray(translation, float))


def inverse_se3(a_SE3_b: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform, without a general matrix inverse."""
    r = a_SE3_b[:3, :3]
    t = a_SE3_b[:3, 3]
    return se3_from_rotation_translation(r.T, -r.T @ t)


def transform_points(a_SE3_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Apply (4, 4) `a_SE3_b` to (N, >=3) points; columns past xyz are carried unchanged."""
    out = np.array(points_b, copy=True)
    xyz = points_b[:, :3].astype(np.float64)
    out[:, :3] = xyz @ a_SE3_b[:3, :3].T + a_SE3_b[:3, 3]
    return out


def quaternion_from_yaw(yaw_rad: float) -> np.ndarray:
    """(4,) quaternion (w, x, y, z) of a rotation about +z."""
    return np.array([np.cos(yaw_rad / 2.0), 0.0, 0.0, np.sin(yaw_rad / 2.0)])


def quaternion_from_rotation(rotation: np.ndarray) -> np.ndarray:
    """(4,) quaternion (w, x, y, z), w >= 0, of a (3, 3) rotation matrix."""
    m = np.asarray(rotation, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rotation_from_quaternion(q_wxyz: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a (w, x, y, z) quaternion."""
    w, x, y, z = np.asarray(q_wxyz, float) / np.linalg.norm(q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def yaw_from_quaternion(q_wxyz: np.ndarray) -> float:
    """Yaw (rad, about +z) of a (w, x, y, z) quaternion."""
    w, x, y, z = np.asarray(q_wxyz, float)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def se3_from_quaternion_translation(q_wxyz: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(4, 4) transform of a nuScenes-style (rotation quaternion, translation) record."""
    return se3_from_rotation_translation(
        rotation_from_quaternion(q_wxyz), np.asarray(translation, float)
    )


def bev_box_corners(boxes_xywlr: np.ndarray) -> np.ndarray:
    """(N, 4, 2) BEV corners, counter-clockwise, of (N, 5) boxes (x, y, w, l, yaw).

    `l` runs along the heading (yaw), `w` across it, as nuScenes sizes (w, l, h).
    """
    b = np.asarray(boxes_xywlr, float).reshape(-1, 5)
    half_l, half_w = b[:, 3:4] / 2.0, b[:, 2:3] / 2.0
    local = np.stack(
        [
            np.concatenate([half_l, -half_w], 1),
            np.concatenate([half_l, half_w], 1),
            np.concatenate([-half_l, half_w], 1),
            np.concatenate([-half_l, -half_w], 1),
        ],
        axis=1,
    )  # (N, 4, 2) in the box frame
    c, s = np.cos(b[:, 4])[:, None], np.sin(b[:, 4])[:, None]
    x = local[..., 0] * c - local[..., 1] * s + b[:, None, 0]
    y = local[..., 0] * s + local[..., 1] * c + b[:, None, 1]
    return np.stack([x, y], axis=-1)
