"""The wheel `pip install .` builds holds the whole project: every module of the four packages
and the `v2xsim` command. The suite runs from an editable install, which would not notice a
package left out of `[tool.setuptools.packages.find]`; a non-editable install would break."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "v2xsim", "models", "benchmark")


@pytest.mark.slow
def test_wheel_holds_every_module_and_the_command(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("v2xsim-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        names = set(zf.namelist())
        entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
        commands = zf.read(entry_points).decode()
    sources = {
        path.relative_to(ROOT).as_posix()
        for package in PACKAGES
        for path in (ROOT / package).rglob("*")
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc"
    }
    assert sources, "no package sources found"
    assert sorted(sources - names) == []
    assert not any(n.split("/")[0] in {"tests", "benchmarks", "docs", "data"} for n in names)
    assert "v2xsim = v2xsim.cli:main" in commands
