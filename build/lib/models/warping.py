"""Warping a neighbour's BEV map into the ego's frame (pose-aware collaboration).

For output cell p_i of agent i (its LiDAR frame) the value is read from agent j's map at
``p_j = T(i -> j) p_i = inv(T(j -> i)) p_i``. With `models.bev_geometry`'s convention the
affine_grid normalised coordinates are ``u = (x - x_c) / x_half``, ``v = (y - y_c) / y_half``
(align_corners=False, cell centres), so ``theta = N inv(T2d(j -> i)) N^-1`` with N the
metres -> normalised map. T2d is the yaw (atan2 of the rotation's first column) and the x-y
translation of T(j -> i): the planar part of a rigid motion, exactly orthonormal.

Where the cells of a coarse map are: encoder level L is made by L stride-2 3x3 convolutions
(padding 1), each centred on input cell 2o, so level-L cell o is centred on fine cell 2^L o,
not on the middle of the fine cells 2^L o .. 2^L o + 2^L - 1. `feature_grid` gives that
lattice (the crop shifted by -(2^L - 1) / 2 fine cells); warping a level-L map with it keeps
neighbours' features aligned under rotation (with the plain crop, as the reference code does,
a 180-degree relative yaw misplaces level-3 features by 2 x 3.5 fine cells on each axis).
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F

from models.bev_geometry import BevGridSpec


def feature_grid(grid: BevGridSpec, level: int) -> BevGridSpec:
    """The lattice of encoder level `level`'s cells: cell size 2^L cell_m, centres on fine
    cells 2^L o (see the module doc). Level 0 is `grid` itself."""
    if level < 0:
        raise ValueError(f"level={level} must be >= 0")
    stride = 2**level
    shift_m = -(stride - 1) / 2.0 * grid.cell_m
    return dataclasses.replace(
        grid,
        x_range_m=(grid.x_range_m[0] + shift_m, grid.x_range_m[1] + shift_m),
        y_range_m=(grid.y_range_m[0] + shift_m, grid.y_range_m[1] + shift_m),
        cell_m=grid.cell_m * stride,
    )


def affine_theta(lidar_i_SE3_lidar_j: torch.Tensor, grid: BevGridSpec) -> torch.Tensor:
    """FloatTensor[..., 2, 3] affine_grid matrices from FloatTensor[..., 4, 4] T(j -> i)."""
    t = lidar_i_SE3_lidar_j.to(torch.float64)
    yaw = torch.atan2(t[..., 1, 0], t[..., 0, 0])
    c, s = torch.cos(yaw), torch.sin(yaw)
    tx, ty = t[..., 0, 3], t[..., 1, 3]
    # inverse planar motion: p_j = R^T (p_i - t)
    inv_tx = -(c * tx + s * ty)
    inv_ty = -(-s * tx + c * ty)
    (xc, yc), hx, hy = grid.centre_xy_m, grid.x_half_range_m, grid.y_half_range_m
    # u_j = (x_j - xc) / hx with x_j = c x_i + s y_i + inv_tx, x_i = hx u_i + xc, y_i = hy v_i + yc
    theta = torch.stack(
        [
            torch.stack([c, s * hy / hx, (c * xc + s * yc + inv_tx - xc) / hx], -1),
            torch.stack([-s * hx / hy, c, (-s * xc + c * yc + inv_ty - yc) / hy], -1),
        ],
        dim=-2,
    )
    return theta.to(torch.float32)


def warp_maps(maps_j: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    """FloatTensor[P, C, h, w] maps in frame j -> the same maps in frame i (bilinear, zeros out).

    ``theta``: FloatTensor[P, 2, 3] from `affine_theta`. The map's extent is the BEV crop
    whatever its resolution (the 1/8 map covers the same 64 m as the input).

    The sampling runs in float32 at least, whatever the maps' dtype (bfloat16 under autocast):
    a bfloat16 grid rounds the normalised coordinates by up to 2^-8 of the crop's half width,
    0.31 m on a 64 m crop, which misplaces neighbours' features by a sixth of a 2 m cell.
    """
    if maps_j.shape[0] == 0:
        return maps_j
    dtype = torch.promote_types(maps_j.dtype, torch.float32)
    with torch.autocast(maps_j.device.type, enabled=False):
        flow = F.affine_grid(theta.to(dtype), list(maps_j.shape), align_corners=False)
        return F.grid_sample(
            maps_j.to(dtype), flow, mode="bilinear", padding_mode="zeros", align_corners=False
        )
