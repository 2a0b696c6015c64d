"""Where a scene's short-lived SUMO files go while it runs.

randomTrips.py and libsumo read and write files (the trips, the routes, the SUMO config); they
live in a temporary folder that is removed when the scene ends. A process killed mid-scene
(`kill -9`, the OOM killer, a preempted cluster node) cannot remove it, and in the system's temp
folder nobody ever would. So a caller that cleans up after a kill names its own folder with
`scratch_under` (the dataset writer names one inside the output's work folder, which `--resume`
and `--overwrite` clear); without one the system's temp folder is used.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

_ROOT: ContextVar[Path | None] = ContextVar("v2xsim_sim_scratch_root", default=None)


@contextmanager
def scratch_under(folder: Path) -> Iterator[Path]:
    """Within the block, the scratch folders `scratch_directory` makes are made in `folder`
    (created if missing). A relative `folder` is taken from the current folder now: the tools
    run inside their scratch folder, where a relative path would name another place."""
    folder = Path(folder).absolute()
    folder.mkdir(parents=True, exist_ok=True)
    token = _ROOT.set(folder)
    try:
        yield folder
    finally:
        _ROOT.reset(token)


def scratch_root() -> Path | None:
    """The folder named by the innermost `scratch_under`, or None (the system's temp folder)."""
    return _ROOT.get()


def scratch_directory(prefix: str) -> tempfile.TemporaryDirectory:
    """A new temporary folder `<prefix>XXXXXXXX` in the scratch root, removed on cleanup."""
    return tempfile.TemporaryDirectory(prefix=prefix, dir=scratch_root())
