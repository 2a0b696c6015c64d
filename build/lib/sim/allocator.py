"""Keep freed memory inside the process instead of handing it back to the kernel (glibc only).

A key frame allocates and frees a few MB of numpy arrays (ray indices, distances, points). glibc
serves every block above its mmap threshold (128 KiB at first) with a fresh `mmap` and returns
the free top of its heap to the kernel, so each sweep page-faults its arrays in again; on this
project's virtual machines a page fault costs more than the arithmetic on the page (the 5-agent
key frame: ~10 ms with the defaults, ~9 ms with the memory kept, `benchmarks/bench_sim.py`).
`retain_freed_memory` raises both thresholds, so freed blocks are reused instead. The process
keeps up to `trim_threshold_bytes` of free heap; the simulator calls it in every process that
casts (`sim.scenario`), nothing else in the package does.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

# mallopt parameter numbers from glibc's malloc.h
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

#: glibc's upper limit for M_MMAP_THRESHOLD on 64-bit systems (4 * 1024 * 1024 * sizeof(long))
MAX_MMAP_THRESHOLD_BYTES = 32 << 20

_applied: tuple[int, int] | None = None


def retain_freed_memory(
    mmap_threshold_bytes: int = MAX_MMAP_THRESHOLD_BYTES, trim_threshold_bytes: int = 256 << 20
) -> bool:
    """Raise glibc's mmap and trim thresholds for this process; False where there is no glibc
    (macOS, Windows, musl), where nothing is changed. Calling it again is free."""
    global _applied
    wanted = (mmap_threshold_bytes, trim_threshold_bytes)
    if not 0 < mmap_threshold_bytes <= MAX_MMAP_THRESHOLD_BYTES:
        raise ValueError(
            f"mmap_threshold_bytes must be in 1..{MAX_MMAP_THRESHOLD_BYTES}, "
            f"got {mmap_threshold_bytes}"
        )
    if trim_threshold_bytes <= 0:
        raise ValueError(f"trim_threshold_bytes must be > 0, got {trim_threshold_bytes}")
    if _applied == wanted:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # no C library to load, or one without mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, mmap_threshold_bytes) == 1
    ok = mallopt(_M_TRIM_THRESHOLD, trim_threshold_bytes) == 1 and ok
    if ok:
        _applied = wanted
    return ok
