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


def _one_commit(root: Path) -> str:
    """A checkout at `root` of one commit holding a.py; its full hash."""
    _git(root, "init", "-q")
    (root / "a.py").write_text("x = 1\n")
    _git(root, "add", "a.py")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    return _git(root, "rev-parse", "HEAD")


def test_a_staged_change_is_dirty_too(tmp_path: Path) -> None:
    """Code `git add`-ed but not committed is not the commit's code either."""
    head = _one_commit(tmp_path)
    (tmp_path / "a.py").write_text("x = 2\n")
    _git(tmp_path, "add", "a.py")
    assert _git(tmp_path, "diff") == ""  # nothing unstaged
    assert source_revision(tmp_path) == head[:12] + "+dirty"


def test_a_git_worktree_names_its_commit(tmp_path: Path) -> None:
    """A worktree's .git is a file pointing at the main checkout, not a folder."""
    (tmp_path / "main").mkdir()
    head = _one_commit(tmp_path / "main")
    _git(tmp_path / "main", "worktree", "add", "-q", "--detach", str(tmp_path / "wt"), "HEAD")
    assert (tmp_path / "wt" / ".git").is_file()
    assert source_revision(tmp_path / "wt") == head[:12]


def test_a_folder_inside_a_checkout_is_not_that_checkout(tmp_path: Path) -> None:
    """An installed wheel under a checkout (a .venv in it) is not that checkout's code."""
    _one_commit(tmp_path)
    site = tmp_path / ".venv" / "site-packages"
    site.mkdir(parents=True)
    assert source_revision(site) is None


def test_a_git_folder_git_cannot_read_is_none(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """git runs but fails (a broken or empty .git): no revision, not an error or an empty one."""
    (tmp_path / ".git").mkdir()
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))  # look no further up
    assert source_revision(tmp_path) is None


def test_an_uninstalled_tree_has_version_0_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.metadata

    def not_installed(name: str) -> str:
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert package_version() == "0+unknown"


def test_only_the_version_flag_asks_git(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """Every command builds the parser: it runs no git until --version is given."""
    from v2xsim import provenance
    from v2xsim.cli import build_parser

    asked: list[int] = []
    monkeypatch.setattr(provenance, "source_revision", lambda: asked.append(1) or "c0ffee")
    build_parser()
    assert asked == []
    with pytest.raises(SystemExit):
        main(["--version"])
    assert asked == [1] and capsys.readouterr().out.endswith("(commit c0ffee)\n")
