"""sim.allocator: with glibc's thresholds raised, a sweep stops page-faulting its arrays in."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sim.allocator import MAX_MMAP_THRESHOLD_BYTES, retain_freed_memory

# three sensors among 40 vehicles on a ground plane, cast as one batch 25 times; prints the
# minor page faults per batch over the last 20
_BATCHES = """
import resource, sys
import numpy as np
if sys.argv[1] == "kept":
    from sim.allocator import retain_freed_memory
    assert retain_freed_memory()
from sim.config import LidarConfig
from sim.geometry import rotation_z
from sim.lidar import LidarCaster, Obstacles
rng = np.random.default_rng(5)
centres, yaws = rng.uniform(-30, 30, (40, 2)), rng.uniform(-np.pi, np.pi, 40)
sizes = np.column_stack([np.full(40, 2.0), np.full(40, 4.5), np.full(40, 1.6)])
ground = np.array([[-100, -100, 0], [100, -100, 0], [100, 100, 0], [-100, 100, 0]], float)
caster = LidarCaster(LidarConfig(), ground, np.array([[0, 1, 2], [0, 2, 3]]))
everyone = Obstacles.from_boxes(centres, yaws, sizes, np.arange(40))
own = np.array([3, 17, 29])
origins = np.column_stack([centres[own], np.full(3, 1.7)])
rotations = np.stack([rotation_z(y) for y in yaws[own]])
def batches(times):
    for _ in range(times):
        caster.cast_batch(origins, rotations, everyone, own)
batches(5)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
batches(20)
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 20)
"""


def _faults_per_batch(mode: str) -> float:
    out = subprocess.run(
        [sys.executable, "-c", _BATCHES, mode], capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_kept_memory_is_not_faulted_in_again():
    default, kept = _faults_per_batch("default"), _faults_per_batch("kept")
    assert default > 50  # glibc's defaults: each batch maps fresh pages for its arrays
    assert kept < 5  # kept: the freed pages are reused


def test_bad_thresholds_are_refused_with_the_value():
    with pytest.raises(ValueError, match="mmap_threshold_bytes must be in 1..33554432, got 0"):
        retain_freed_memory(mmap_threshold_bytes=0)
    with pytest.raises(ValueError, match="got 33554433"):
        retain_freed_memory(mmap_threshold_bytes=MAX_MMAP_THRESHOLD_BYTES + 1)
    with pytest.raises(ValueError, match="trim_threshold_bytes must be > 0, got -1"):
        retain_freed_memory(trim_threshold_bytes=-1)
