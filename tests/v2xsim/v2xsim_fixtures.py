"""Shared helpers of the v2xsim tests: the tiny synthetic source and a tree digest."""

from __future__ import annotations

import hashlib
from pathlib import Path

from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SyntheticSource

VERSION = "v1.0-trainval"
SOURCE = SyntheticSource(seed=3, frames=4, vehicles=7, agents_min=2, agents_max=4)
SCENES = 4


def tree_digest(root: Path) -> dict[str, str]:
    """Relative path -> sha1 of every file under `root` (the dataset's exact bytes)."""
    return {
        str(p.relative_to(root)): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def make_dataset(out: Path, source: SyntheticSource = SOURCE, scenes: int = SCENES, **kw) -> Path:
    generate_dataset(source, GenerateOptions(out_dir=out, scenes=scenes, progress=False, **kw))
    return out
