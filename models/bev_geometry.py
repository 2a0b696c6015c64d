"""The one definition of the BEV grid: its extent, its cells and how a point finds its cell.

Convention (docs/architecture.md "BEV grid convention"): a grid is a float tensor
``grid[z, row, col]`` of shape ``(num_z, num_rows, num_cols)`` in one agent's LiDAR frame, with

- ``col`` <-> x (forward), increasing with x: ``col = floor((x - x_min) / cell_m)``;
- ``row`` <-> y (left), increasing with y: ``row = floor((y - y_min) / cell_m)``;
- ``z`` <-> height slice: ``z = floor((z - z_min) / z_cell_m)``.

A point is inside when ``min <= coordinate < max`` on all three axes. Cell ``(row, col)`` has its
centre at ``x = x_min + (col + 0.5) * cell_m``, ``y = y_min + (row + 0.5) * cell_m``.
Because ``col`` follows x and ``row`` follows y, torch's ``affine_grid`` normalised coordinates
are ``u = (x - x_centre) / x_half_range`` (width axis) and ``v = (y - y_centre) / y_half_range``
(height axis), which is what `models.warping` uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


def are_numbers(value: object, n: int) -> bool:
    """True for a tuple or list of `n` real numbers (bools are not): what a config's ranges and
    anchor shapes must be before they are unpacked."""
    return (
        isinstance(value, (tuple, list))
        and len(value) == n
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    )


@dataclass(frozen=True)
class BevGridSpec:
    """Extent and resolution of the BEV occupancy grid, in metres, in an agent's LiDAR frame.

    The paper's setting (the default) is [-32, 32] x [-32, 32] x [-3, 2] m at 0.25 x 0.25 x 0.4 m
    -> 13 x 256 x 256. ``num_z = ceil((z_max - z_min) / z_cell_m)``: with 5 m / 0.4 m the last
    slice covers [1.8, 2.0) only, as in the reference code (MotionNet voxelisation).
    """

    x_range_m: tuple[float, float] = (-32.0, 32.0)
    y_range_m: tuple[float, float] = (-32.0, 32.0)
    z_range_m: tuple[float, float] = (-3.0, 2.0)
    cell_m: float = 0.25
    z_cell_m: float = 0.4

    def __post_init__(self) -> None:
        for name in ("x_range_m", "y_range_m", "z_range_m"):
            value = getattr(self, name)
            if not are_numbers(value, 2):
                raise ValueError(f"{name}={value!r}: need two numbers (min, max), like (-3, 2)")
            lo, hi = value
            if not hi > lo:
                raise ValueError(f"{name}={getattr(self, name)!r}: need min < max")
        if self.cell_m <= 0 or self.z_cell_m <= 0:
            raise ValueError(
                f"cell_m={self.cell_m}, z_cell_m={self.z_cell_m}: cell sizes must be > 0"
            )
        for name in ("x_range_m", "y_range_m"):
            lo, hi = getattr(self, name)
            cells = (hi - lo) / self.cell_m
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"{name}={getattr(self, name)!r} is not a whole number of cell_m={self.cell_m}"
                )

    @classmethod
    def paper(cls) -> BevGridSpec:
        """13 x 256 x 256 at 0.25 m (paper §4.2)."""
        return cls()

    @classmethod
    def cpu(cls) -> BevGridSpec:
        """13 x 128 x 128 at 0.5 m over the same 64 m x 64 m x 5 m crop (the CPU setting)."""
        return cls(cell_m=0.5)

    @property
    def num_cols(self) -> int:
        """Cells along x (the tensor's last axis, W)."""
        return round((self.x_range_m[1] - self.x_range_m[0]) / self.cell_m)

    @property
    def num_rows(self) -> int:
        """Cells along y (the tensor's second-to-last axis, H)."""
        return round((self.y_range_m[1] - self.y_range_m[0]) / self.cell_m)

    @property
    def num_z(self) -> int:
        """Height slices (the channel axis C)."""
        return math.ceil((self.z_range_m[1] - self.z_range_m[0]) / self.z_cell_m - 1e-9)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(C, H, W) = (num_z, num_rows, num_cols)."""
        return (self.num_z, self.num_rows, self.num_cols)

    @property
    def x_half_range_m(self) -> float:
        return (self.x_range_m[1] - self.x_range_m[0]) / 2.0

    @property
    def y_half_range_m(self) -> float:
        return (self.y_range_m[1] - self.y_range_m[0]) / 2.0

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the crop: a picture's axes (matplotlib's extent)."""
        return (*self.x_range_m, *self.y_range_m)

    @property
    def centre_xy_m(self) -> tuple[float, float]:
        return (
            (self.x_range_m[0] + self.x_range_m[1]) / 2.0,
            (self.y_range_m[0] + self.y_range_m[1]) / 2.0,
        )

    def cell_centres_xy_m(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(H, W) float32 x and y of every cell centre, metres, LiDAR frame."""
        x = (
            self.x_range_m[0]
            + (torch.arange(self.num_cols, dtype=torch.float64) + 0.5) * self.cell_m
        )
        y = (
            self.y_range_m[0]
            + (torch.arange(self.num_rows, dtype=torch.float64) + 0.5) * self.cell_m
        )
        yy, xx = torch.meshgrid(y, x, indexing="ij")
        return xx.float(), yy.float()


def points_to_occupancy(
    points_xyz: np.ndarray | torch.Tensor, grid: BevGridSpec
) -> np.ndarray | torch.Tensor:
    """Binary occupancy ``(num_z, num_rows, num_cols)`` float32 of (N, >=3) points (LiDAR frame).

    The reference voxeliser of the convention above (the benchmark may use a faster one, it must
    agree with this). Returns the same kind (ndarray or Tensor) as it is given.
    """
    is_torch = isinstance(points_xyz, torch.Tensor)
    xyz = (points_xyz.detach().cpu().numpy() if is_torch else np.asarray(points_xyz))[:, :3]
    xyz = xyz.astype(np.float64)
    lo = np.array([grid.x_range_m[0], grid.y_range_m[0], grid.z_range_m[0]])
    hi = np.array([grid.x_range_m[1], grid.y_range_m[1], grid.z_range_m[1]])
    inside = np.all((xyz >= lo) & (xyz < hi), axis=1)
    idx = np.floor((xyz[inside] - lo) / np.array([grid.cell_m, grid.cell_m, grid.z_cell_m]))
    n_z, n_rows, n_cols = grid.shape
    col = np.clip(idx[:, 0].astype(np.int64), 0, n_cols - 1)
    row = np.clip(idx[:, 1].astype(np.int64), 0, n_rows - 1)
    z = np.clip(idx[:, 2].astype(np.int64), 0, n_z - 1)
    out = np.zeros(grid.shape, dtype=np.float32)
    out[z, row, col] = 1.0
    return torch.from_numpy(out) if is_torch else out
