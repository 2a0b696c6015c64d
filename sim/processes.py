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

import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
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


#: what a tied child runs first, in a bare Python (-I -S: no site, no environment): ask Linux
#: for SIGKILL when its parent ends, check that parent is still the one that started it (one
#: killed in between would never signal), then become the program (the request survives exec)
_TIE_AND_EXEC = (
    "import ctypes, os, sys\n"
    "libc = ctypes.CDLL(None)\n"
    f"libc.prctl({_PR_SET_PDEATHSIG}, 9, 0, 0, 0)\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    os._exit(1)\n"
    "os.execvp(sys.argv[2], sys.argv[2:])\n"
)


def tied_args(args: Sequence[str]) -> list[str]:
    """`args` as a command that Linux kills once the process (thread) that runs it ends; the
    same `args` elsewhere."""
    if not sys.platform.startswith("linux"):
        return list(args)
    return [sys.executable, "-I", "-S", "-c", _TIE_AND_EXEC, str(os.getpid()), *args]


def run_tied(args: Sequence[str], **kwargs: Any) -> subprocess.CompletedProcess:
    """`subprocess.run(args, **kwargs)`, the child killed if this thread's process is.

    Through a small Python that ties itself and then execs `args`, not through a
    `preexec_fn`: that runs Python's fork hooks in this process, where a Ctrl-C landing at the
    fork was swallowed ("Exception ignored in ... _releaseLock") and the run went on. Only the
    child itself is tied: one it starts in turn (randomTrips.py's duarouter) finishes its few
    seconds of work alone. Not on macOS or Windows, where it is a plain `subprocess.run`."""
    if "preexec_fn" in kwargs:
        raise TypeError("run_tied ties the child itself; it takes no preexec_fn")
    return subprocess.run(tied_args(args), **kwargs)
