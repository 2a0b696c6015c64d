"""Child processes that end with the process that started them.

Why: a `v2xsim generate` or `bench` killed by SIGKILL (or by SIGTERM, which Python does not turn
into cleanup) runs none of its `finally` blocks, so nothing it started is stopped. Its pool
workers went on simulating or training unseen, beside the `--resume` that followed, and then
waited forever for work; its randomTrips.py went on routing in a folder `--resume` was
removing. Two ways out, one for each kind of child:

- a worker of ours (a Python process we can run code in) calls `exit_with_parent`: a thread that
  ends the process once its parent pid changes (an orphan is handed to another parent);
- a program we only start (randomTrips.py, netgenerate) runs through `run_tied`: on Linux the
  kernel sends it SIGKILL when the thread that started it ends (`PR_SET_PDEATHSIG`).

Files stay whole either way: everything the project writes goes to a temporary name first.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

#: prctl option of <linux/prctl.h>: the signal a process gets when its parent (thread) ends
_PR_SET_PDEATHSIG = 1


def exit_with_parent(poll_s: float = 1.0) -> threading.Thread:
    """Start a daemon thread that ends this process (exit status 1) once its parent is gone.

    Call it first thing in a worker process (a pool's `initializer`). A finished epoch or scene
    is already on disk, so `--resume` continues from there; the unfinished one is redone."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    thread = threading.Thread(target=watch, name="exit-with-parent", daemon=True)
    thread.start()
    return thread


def _parent_death_signal() -> Callable[[], None] | None:
    """A `preexec_fn` that asks Linux for SIGKILL when the parent ends; None elsewhere.

    The prctl function is looked up here, in the parent, so the forked child only calls it
    (no import, no library loading between fork and exec). The child then checks its parent
    is still the one that forked it: a parent killed in between would never signal it."""
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    prctl = libc.prctl
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    parent = os.getpid()

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:
            os._exit(1)

    return preexec


def run_tied(args: Sequence[str], **kwargs: Any) -> subprocess.CompletedProcess:
    """`subprocess.run(args, **kwargs)`, the child killed if this thread's process is.

    Only the child itself is tied: one it starts in turn (randomTrips.py's duarouter) is not,
    and finishes its few seconds of work alone. Not on macOS or Windows, where it is a plain
    `subprocess.run`."""
    if "preexec_fn" in kwargs:
        raise TypeError("run_tied sets preexec_fn itself")
    return subprocess.run(list(args), preexec_fn=_parent_death_signal(), **kwargs)
