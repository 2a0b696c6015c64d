"""`v2xsim.provenance` and `v2xsim --version`: which code made a file."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from v2xsim.cli import main
from v2xsim.provenance import SOURCE_ROOT, package_version, source_revision


def _git(root: Path, *args: str) -> str:
    done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_source_revision_is_the_commit_and_says_when_tracked_files_differ(tmp_path: Path) -> None:
    assert source_revision(tmp_path) is None  # not a checkout (an installed wheel)
    _git(tmp_path, "init", "-q")
    (tmp_path / "a.py").write_text("x = 1\n")
    _git(tmp_path, "add", "a.py")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    head = _git(tmp_path, "rev-parse", "HEAD")
    assert source_revision(tmp_path) == head[:12]
    (tmp_path / "notes.txt").write_text("untracked files are not the code\n")
    assert source_revision(tmp_path) == head[:12]
    (tmp_path / "a.py").write_text("x = 2\n")
    assert source_revision(tmp_path) == head[:12] + "+dirty"


def test_source_revision_without_git_is_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / ".git").mkdir()
    monkeypatch.setenv("PATH", str(tmp_path / "nothing-here"))
    assert source_revision(tmp_path) is None


def test_version_prints_the_package_version_on_stdout(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert out.startswith(f"v2xsim {package_version()}")
    revision = source_revision(SOURCE_ROOT)
    if revision is None:
        assert out == f"v2xsim {package_version()}\n"
    else:
        assert out == f"v2xsim {package_version()} (commit {revision})\n"
        assert re.fullmatch(r"[0-9a-f]{12}(\+dirty)?", revision)


def test_the_installed_version_is_pyprojects() -> None:
    text = (SOURCE_ROOT / "pyproject.toml").read_text()
    declared = re.search(r'^version = "([^"]+)"', text, re.M).group(1)
    assert package_version() == declared


def test_the_version_flag_runs_no_subcommand() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "v2xsim", "--version"], capture_output=True, text=True
    )
    assert done.returncode == 0 and done.stdout.startswith("v2xsim ") and done.stderr == ""
