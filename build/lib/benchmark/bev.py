"""Points -> binary BEV occupancy (C height slices x H x W cells), vectorised.

Grid indexing is the models' convention (`models.bev_geometry`, docs/architecture.md): a point
(x, y, z) in an agent's LiDAR frame falls in `col = floor((x - x_min) / cell_m)`, `row =
floor((y - y_min) / cell_m)`, `z = floor((z - z_min) / z_cell_m)`; the dense grid is
`[z, row, col]`; points outside [min, max) on any axis are dropped. Same grid as
`models.bev_geometry.points_to_occupancy`, without its dense scatter per call.

The compact form is the sorted, unique flat index `slice * H * W + row * W + col` (int32), the
cache stores grids bit-packed.
"""

from __future__ import annotations

import numpy as np

from models.bev_geometry import BevGridSpec


def occupied_flat_indices(points_xyz: np.ndarray, grid: BevGridSpec) -> np.ndarray:
    """(M,) int32 sorted unique flat cell indices hit by (N, >=3) points (LiDAR frame, metres)."""
    pts = np.asarray(points_xyz)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"points must have shape (N, >=3), got {pts.shape}")
    n_z, n_rows, n_cols = grid.shape
    x = pts[:, 0].astype(np.float64)
    y = pts[:, 1].astype(np.float64)
    z = pts[:, 2].astype(np.float64)
    keep = (
        (x >= grid.x_range_m[0])
        & (x < grid.x_range_m[1])
        & (y >= grid.y_range_m[0])
        & (y < grid.y_range_m[1])
        & (z >= grid.z_range_m[0])
        & (z < grid.z_range_m[1])
    )
    col = np.floor((x[keep] - grid.x_range_m[0]) / grid.cell_m).astype(np.int64)
    row = np.floor((y[keep] - grid.y_range_m[0]) / grid.cell_m).astype(np.int64)
    slc = np.floor((z[keep] - grid.z_range_m[0]) / grid.z_cell_m).astype(np.int64)
    np.clip(col, 0, n_cols - 1, out=col)
    np.clip(row, 0, n_rows - 1, out=row)
    np.clip(slc, 0, n_z - 1, out=slc)
    flat = (slc * n_rows + row) * n_cols + col
    return np.unique(flat).astype(np.int32)


def dense_from_indices(flat_indices: np.ndarray, grid: BevGridSpec) -> np.ndarray:
    """(C, H, W) float32 occupancy (0 / 1) from flat cell indices."""
    out = np.zeros(int(np.prod(grid.shape)), dtype=np.float32)
    out[np.asarray(flat_indices, dtype=np.int64)] = 1.0
    return out.reshape(grid.shape)


def occupancy(points_xyz: np.ndarray, grid: BevGridSpec) -> np.ndarray:
    """(C, H, W) float32 binary occupancy of (N, >=3) points in the LiDAR frame."""
    return dense_from_indices(occupied_flat_indices(points_xyz, grid), grid)


def pack_indices(flat_indices: np.ndarray, grid: BevGridSpec) -> np.ndarray:
    """(ceil(C*H*W / 8),) uint8: the occupancy as a bit field (what the cache stores)."""
    bits = np.zeros(int(np.prod(grid.shape)), dtype=bool)
    bits[np.asarray(flat_indices, dtype=np.int64)] = True
    return np.packbits(bits)


def unpack_dense(packed: np.ndarray, grid: BevGridSpec) -> np.ndarray:
    """(..., C, H, W) float32 occupancy from (..., nbytes) bit fields of `pack_indices`."""
    bits = np.unpackbits(
        np.asarray(packed, dtype=np.uint8), axis=-1, count=int(np.prod(grid.shape))
    )
    return bits.reshape(*packed.shape[:-1], *grid.shape).astype(np.float32)


def points_in_frame(
    points_per_agent: list[np.ndarray], lidar_i_SE3_lidar_k: list[np.ndarray]
) -> np.ndarray:
    """(sum N_k, 3) float64: every agent k's (N_k, >=3) points moved into agent i's LiDAR frame.

    The teacher's (holistic-view) input: the union of all agents' scans, aligned to agent i.
    """
    moved = []
    for pts, i_SE3_k in zip(points_per_agent, lidar_i_SE3_lidar_k, strict=True):
        xyz = np.asarray(pts[:, :3], dtype=np.float64)
        moved.append(xyz @ i_SE3_k[:3, :3].T + i_SE3_k[:3, 3])
    if not moved:
        return np.zeros((0, 3))
    return np.concatenate(moved, axis=0)
