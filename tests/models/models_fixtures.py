"""Tiny configurations and frames shared by the models tests (imported by name)."""

from __future__ import annotations

import numpy as np
import torch

from models.bev_geometry import BevGridSpec
from models.config import BackboneConfig, ModelConfig


def tiny_config(**overrides: object) -> ModelConfig:
    """13 x 32 x 32 at 2 m, widths 4..64: the message map is 32 x 4 x 4."""
    return ModelConfig(
        backbone=BackboneConfig(grid_size=32, widths=(4, 8, 16, 32, 64)),
        grid=BevGridSpec(cell_m=2.0),
        when2com_key_size=16,
        when2com_query_size=8,
        **overrides,
    )


def poses_to_transforms(global_SE3_lidar: np.ndarray) -> torch.Tensor:
    """(B, A, 4, 4) poses -> FloatTensor[B, A, A, 4, 4] T(j -> i) = inv(P_i) P_j."""
    inv = np.linalg.inv(global_SE3_lidar)
    return torch.from_numpy(np.einsum("bixy,bjyz->bijxz", inv, global_SE3_lidar)).float()


def random_poses(rng: np.random.Generator, b: int, a: int, spread_m: float = 10.0) -> np.ndarray:
    poses = np.tile(np.eye(4), (b, a, 1, 1))
    yaw = rng.uniform(-np.pi, np.pi, size=(b, a))
    poses[..., 0, 0], poses[..., 0, 1] = np.cos(yaw), -np.sin(yaw)
    poses[..., 1, 0], poses[..., 1, 1] = np.sin(yaw), np.cos(yaw)
    poses[..., :2, 3] = rng.uniform(-spread_m, spread_m, size=(b, a, 2))
    return poses


def two_frames() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A batch of 2 frames, 5 agent slots: frame 0 has agents {0, 2}, frame 1 all five."""
    rng = np.random.default_rng(0)
    bev = torch.from_numpy((rng.random((2, 5, 13, 32, 32)) > 0.9).astype(np.float32))
    mask = torch.tensor([[1, 0, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=torch.bool)
    transforms = poses_to_transforms(random_poses(rng, 2, 5))
    # the benchmark may leave anything in absent agents' slots: NaN must not leak
    transforms[~(mask[:, :, None] & mask[:, None, :])] = float("nan")
    bev[~mask] = float("nan")
    return bev, mask, transforms
