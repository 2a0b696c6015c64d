"""The wheel `pip install .` builds holds the whole project: every module of the four packages
and the `v2xsim` command. The suite runs from an editable install, which would not notice a
package left out of `[tool.setuptools.packages.find]`; a non-editable install would break."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "v2xsim", "models", "benchmark")


def _sources(root: Path) -> set[str]:
    return {
        path.relative_to(root).as_posix()
        for package in PACKAGES
        for path in (root / package).rglob("*")
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc"
    }


@pytest.mark.slow
def test_wheel_holds_every_module_and_the_command(tmp_path):
    # built from a copy: setuptools leaves a build/ folder beside the sources it builds
    tree = tmp_path / "tree"
    for name in (*PACKAGES, "benchmarks"):
        shutil.copytree(ROOT / name, tree / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, tree / name)
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(tree)],
        check=True,
        capture_output=True,
    )
    (wheel,) = wheels.glob("v2xsim-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
        commands = zf.read(entry_points).decode()
    sources = _sources(ROOT)
    assert sources, "no package sources found"
    assert sorted(sources - names) == []
    assert not any(n.split("/")[0] in {"tests", "benchmarks", "docs", "data"} for n in names)
    assert "v2xsim = v2xsim.cli:main" in commands
