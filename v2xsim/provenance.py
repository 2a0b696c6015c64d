"""What code made a file: the installed package's version and, run from a git checkout, its
commit, so a results.json says which code scored it without anyone writing it down."""

from __future__ import annotations

import importlib.metadata
import subprocess
from pathlib import Path

#: the source tree these packages were imported from (a checkout, or site-packages)
SOURCE_ROOT = Path(__file__).resolve().parent.parent


def package_version() -> str:
    """The installed v2xsim distribution's version ("0+unknown" when run from a bare tree)."""
    try:
        return importlib.metadata.version("v2xsim")
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


def source_revision(root: Path = SOURCE_ROOT) -> str | None:
    """The commit of the git checkout at `root`, 12 hex digits, with "+dirty" where tracked
    files differ from it; None outside a checkout (an installed wheel) or without git."""
    if not (root / ".git").exists():  # a folder, or a worktree's file
        return None

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10, check=True
        )
        return done.stdout.strip()

    try:
        commit = git("rev-parse", "--short=12", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")
