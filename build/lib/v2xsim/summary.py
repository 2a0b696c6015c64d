"""What `v2xsim info` reports: counts from the tables (no point file is read) and disk size."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from v2xsim.constants import agent_index_of_channel
from v2xsim.reader import V2XSim


@dataclass(frozen=True)
class DatasetSummary:
    dataroot: str
    version: str
    town: str
    seed: int | None
    scenes: int
    scenes_per_split: dict[str, int]
    frames: int
    frames_per_split: dict[str, int]
    agents_per_sample: dict[int, int]  #: number of agents -> samples
    scans: int
    annotations: int
    annotations_with_points: int
    instances: int
    points_per_scan_mean: float
    points_per_scan_min: int
    points_per_scan_max: int
    disk_bytes: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def lines(self) -> list[str]:
        split = ", ".join(f"{k} {v}" for k, v in self.scenes_per_split.items())
        fsplit = ", ".join(f"{k} {v}" for k, v in self.frames_per_split.items())
        agents = ", ".join(f"{n} agents: {c}" for n, c in sorted(self.agents_per_sample.items()))
        return [
            f"dataset      {self.dataroot} ({self.version}), town {self.town}, seed {self.seed}",
            f"scenes       {self.scenes} ({split})",
            f"frames       {self.frames} ({fsplit})",
            f"agents       {agents} samples",
            f"scans        {self.scans}",
            f"annotations  {self.annotations} ({self.annotations_with_points} hit by >= 1 point;"
            f" {self.instances} instances)",
            f"points/scan  mean {self.points_per_scan_mean:.0f}, min {self.points_per_scan_min},"
            f" max {self.points_per_scan_max}",
            f"disk size    {self.disk_bytes / 2**20:.1f} MiB",
        ]


def disk_bytes(path: Path) -> int:
    total = 0
    for dirpath, _, filenames in os.walk(path):
        for name in filenames:
            try:
                total += os.stat(os.path.join(dirpath, name)).st_size
            except OSError:
                pass
    return total


def summarise(ds: V2XSim) -> DatasetSummary:
    """Counts of `ds` (agent channels only; the LIDAR_TOP alias is not a scan)."""
    scans = [sd for sd in ds.sample_data if agent_index_of_channel(sd["channel"]) is not None]
    n_points = np.array([sd.get("num_points", 0) for sd in scans], dtype=np.int64)
    scenes_per_split = {s: len(ds.split_scenes(s)) for s in ("train", "val", "test")}
    frames_per_split = {
        s: sum(rec["nbr_samples"] for rec in ds.split_scenes(s)) for s in ("train", "val", "test")
    }
    agents = Counter(len(ds.sample_agents(rec["token"])) for rec in ds.sample)
    gen = ds.generation.get("generation", {})
    return DatasetSummary(
        dataroot=str(ds.dataroot),
        version=ds.version,
        town=str(gen.get("town", ds.log[0]["location"] if ds.log else "")),
        seed=gen.get("seed"),
        scenes=len(ds.scene),
        scenes_per_split=scenes_per_split,
        frames=len(ds.sample),
        frames_per_split=frames_per_split,
        agents_per_sample=dict(sorted(agents.items())),
        scans=len(scans),
        annotations=len(ds.sample_annotation),
        annotations_with_points=sum(1 for a in ds.sample_annotation if a["num_lidar_pts"] > 0),
        instances=len(ds.instance),
        points_per_scan_mean=float(n_points.mean()) if len(n_points) else 0.0,
        points_per_scan_min=int(n_points.min()) if len(n_points) else 0,
        points_per_scan_max=int(n_points.max()) if len(n_points) else 0,
        disk_bytes=disk_bytes(ds.dataroot),
    )
