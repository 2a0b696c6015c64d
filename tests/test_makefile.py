"""The README's first-screen commands, as the Makefile spells them (read with `make -n`)."""

from __future__ import annotations

import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _demo_commands(name: str) -> list[list[str]]:
    """The `v2xsim NAME ...` command lines that `make demo` would run."""
    dry = subprocess.run(
        ["make", "-n", "demo", "DEMO_OUT=out/demo"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    words = [shlex.split(line) for line in dry.splitlines() if line.strip()]
    return [w for w in words if len(w) > 1 and w[0].endswith("v2xsim") and w[1] == name]


def _option(words: list[str], flag: str) -> str:
    return words[words.index(flag) + 1]


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_a_second_make_demo_can_regenerate_its_dataset() -> None:
    """`generate --overwrite` refuses a folder holding anything but a dataset: the demo's bench
    folder inside its dataset made every `make demo` after the first fail (session 48)."""
    (generate,) = _demo_commands("generate")
    (bench,) = _demo_commands("bench")
    assert "--overwrite" in generate
    dataset, results = Path(_option(generate, "--out")), Path(_option(bench, "--out"))
    assert Path(_option(bench, "--data")) == dataset
    assert not results.is_relative_to(dataset) and not dataset.is_relative_to(results)
    assert _option(bench, "--config") == "demo"


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_torch_is_installed_first_with_its_own_spec_and_pip_options(tmp_path: Path) -> None:
    """README: TORCH_SPEC and TORCH_PIP_ARGS pick the torch that goes in before the project
    (a plain `torch` requirement would pull PyPI's multi-GB CUDA wheel on Linux)."""
    dry = subprocess.run(
        [
            "make",
            "-n",
            "setup",
            f"VENV={tmp_path / 'venv'}",
            "TORCH_SPEC=torch==2.13.0",
            "TORCH_PIP_ARGS=--index-url https://download.pytorch.org/whl/cpu",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    installs = [shlex.split(line) for line in dry.splitlines() if " install " in line]
    torch_line = next(i for i, words in enumerate(installs) if "torch==2.13.0" in words)
    words = installs[torch_line]
    assert words[words.index("--index-url") + 1] == "https://download.pytorch.org/whl/cpu"
    project_line = next(i for i, words in enumerate(installs) if "-e" in words)
    assert torch_line < project_line
