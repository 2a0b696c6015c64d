"""torch Dataset over the cache: one item = one key frame with all its agents, padded to A slots.

A batch (`FrameBatch`) holds the tensors every method's network takes (docs/architecture.md):
`bev [B, A, C, H, W]`, `agent_mask [B, A]`, `lidar_i_SE3_lidar_j [B, A, A, 4, 4]` (identity on
padded slots), the teacher's grids, dense classification targets `[B, A, K, H, W]` and the
positives sparsely: `positive_index [P, 3]` = (b, a, flat K*H*W anchor) with their box code
`box_targets [P, 6]` (`models.anchors.encode_boxes`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import torch
from torch.utils.data import Dataset

from benchmark.bev import unpack_dense
from benchmark.cache import BevCache, CachedFrame, FrameLabels
from models.anchors import encode_boxes
from models.bev_geometry import BevGridSpec


def spread_subset(total: int, limit: int | None) -> np.ndarray:
    """(m,) int64 indices of `limit` items spread evenly over `total` (all when limit is None)."""
    if limit is None or limit >= total:
        return np.arange(total)
    if limit <= 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.linspace(0, total - 1, limit).round().astype(np.int64))


@dataclass
class FrameBatch:
    """B key frames, A agent slots each (absent slots are zeros, mask False)."""

    bev: torch.Tensor  #: FloatTensor[B, A, C, H, W] own-scan occupancy
    teacher_bev: torch.Tensor  #: FloatTensor[B, A, C, H, W] all agents' points (or empty [0])
    agent_mask: torch.Tensor  #: BoolTensor[B, A]
    lidar_i_SE3_lidar_j: torch.Tensor  #: FloatTensor[B, A, A, 4, 4], T(j -> i)
    cls_targets: torch.Tensor  #: FloatTensor[B, A, K, H, W] 1 on positive anchors
    positive_index: torch.Tensor  #: LongTensor[P, 3] (b, a, k*H*W + row*W + col)
    box_targets: torch.Tensor  #: FloatTensor[P, 6]
    frame_index: torch.Tensor  #: LongTensor[B] index of each frame in its dataset

    def to(self, device: torch.device | str) -> FrameBatch:
        moved = {f.name: getattr(self, f.name).to(device, non_blocking=True) for f in fields(self)}
        return FrameBatch(**moved)

    @property
    def batch_size(self) -> int:
        return int(self.bev.shape[0])


class FrameDataset(Dataset):
    """The cached key frames of one split (optionally an evenly spread subset)."""

    def __init__(
        self,
        cache: BevCache,
        split: str,
        grid: BevGridSpec,
        anchors_khw5: np.ndarray,
        max_agents: int = 5,
        max_frames: int | None = None,
        with_teacher: bool = True,
    ) -> None:
        self.cache = cache
        self.split = split
        self.grid = grid
        self.anchors_flat = np.asarray(anchors_khw5, dtype=np.float64).reshape(-1, 5)
        self.num_anchors = int(anchors_khw5.shape[0])
        self.max_agents = max_agents
        self.with_teacher = with_teacher
        self.frame_ids = spread_subset(cache.num_frames(split), max_frames)

    def __len__(self) -> int:
        return len(self.frame_ids)

    def cached_frame(self, index: int, teacher: bool | None = None) -> CachedFrame:
        """Frame `index` with its grids; the teacher's grid read when `teacher` (default:
        `with_teacher`), else its `teacher_packed` is None."""
        with_teacher = self.with_teacher if teacher is None else teacher
        return self.cache.frame(self.split, int(self.frame_ids[index]), teacher=with_teacher)

    def frame_labels(self, index: int) -> FrameLabels:
        """Frame `index`'s labels alone (boxes, transforms, point counts: no grids read)."""
        return self.cache.labels(self.split, int(self.frame_ids[index]))

    def scene_of(self, index: int) -> str:
        """The scene (its cache file) that frame `index` belongs to."""
        return self.cache.scene_of(self.split, int(self.frame_ids[index]))

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        f = self.cached_frame(index)
        n = min(f.num_agents, self.max_agents)
        c, h, w = self.grid.shape
        a = self.max_agents
        bev = np.zeros((a, c, h, w), dtype=np.float32)
        bev[:n] = unpack_dense(f.occupancy_packed[:n], self.grid)
        teacher = np.zeros((a, c, h, w) if self.with_teacher else (0,), dtype=np.float32)
        if self.with_teacher:
            teacher[:n] = unpack_dense(f.teacher_packed[:n], self.grid)
        transforms = np.tile(np.eye(4, dtype=np.float32), (a, a, 1, 1))
        transforms[:n, :n] = f.lidar_i_SE3_lidar_j[:n, :n]
        mask = np.zeros(a, dtype=bool)
        mask[:n] = True
        keep = f.positive_agent < n
        flat = f.positive_flat[keep].astype(np.int64)
        slot = f.positive_agent[keep].astype(np.int64)
        boxes = f.gt_boxes[f.positive_box[keep]].astype(np.float64)
        box_targets = encode_boxes(boxes, self.anchors_flat[flat]).astype(np.float32)
        return {
            "bev": bev,
            "teacher_bev": teacher,
            "agent_mask": mask,
            "lidar_i_SE3_lidar_j": transforms,
            "positive_slot": slot,
            "positive_flat": flat,
            "box_targets": box_targets.reshape(-1, 6),
            "frame_index": np.int64(index),
            "num_anchors": np.int64(self.num_anchors),
        }


def collate_frames(items: Sequence[dict[str, np.ndarray]]) -> FrameBatch:
    """Stack dataset items into a `FrameBatch` (dense class targets built here, in torch)."""
    bev = torch.from_numpy(np.stack([it["bev"] for it in items]))
    b, a, _, h, w = bev.shape
    k = int(items[0]["num_anchors"])
    cls = torch.zeros(b, a, k * h * w)
    index_rows = []
    for i, it in enumerate(items):
        slot = torch.from_numpy(it["positive_slot"])
        flat = torch.from_numpy(it["positive_flat"])
        cls[i, slot, flat] = 1.0
        index_rows.append(torch.stack([torch.full_like(slot, i), slot, flat], dim=1))
    positive_index = torch.cat(index_rows) if index_rows else torch.zeros(0, 3, dtype=torch.long)
    return FrameBatch(
        bev=bev,
        teacher_bev=torch.from_numpy(np.stack([it["teacher_bev"] for it in items])),
        agent_mask=torch.from_numpy(np.stack([it["agent_mask"] for it in items])),
        lidar_i_SE3_lidar_j=torch.from_numpy(np.stack([it["lidar_i_SE3_lidar_j"] for it in items])),
        cls_targets=cls.reshape(b, a, k, h, w),
        positive_index=positive_index.long(),
        box_targets=torch.from_numpy(np.concatenate([it["box_targets"] for it in items])).float(),
        frame_index=torch.tensor([int(it["frame_index"]) for it in items], dtype=torch.long),
    )
