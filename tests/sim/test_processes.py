"""Children end with their parent: a killed run leaves nothing running (sim.processes)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from process_fixtures import running

from sim.processes import exit_with_parent, run_tied

ROOT = Path(__file__).resolve().parents[2]
LINUX = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")

# the grandchild prints its pid on the stdout it inherits, then sleeps
SLEEPER = "import os, time; print(os.getpid(), flush=True); time.sleep(120)"
PARENT = """
import subprocess, sys
from sim.processes import run_tied
run = run_tied if sys.argv[1] == "tied" else subprocess.run
run([sys.executable, "-c", sys.argv[2]])
"""
WATCHED = """
import sys
from sim.processes import exit_with_parent
exit_with_parent(poll_s=0.05)
exec(sys.argv[1])
"""


def gone_within(pid: int, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while running(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not running(pid)


def kill_parent_of_sleeper(parent_code: str, *args: str) -> int:
    """Start `parent_code`, read the pid its sleeping child prints, SIGKILL the parent; the pid."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    parent = subprocess.Popen(
        [sys.executable, "-c", parent_code, *args], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        child = int(parent.stdout.readline())
        assert running(child)
    finally:
        parent.kill()
        parent.wait(timeout=10)
        parent.stdout.close()
    return child


@LINUX
def test_a_tied_child_is_killed_with_its_parent() -> None:
    child = kill_parent_of_sleeper(PARENT, "tied", SLEEPER)
    assert gone_within(child, 5), f"child {child} still runs after its parent was killed"


@LINUX
def test_a_plain_child_outlives_its_killed_parent() -> None:
    """What `run_tied` is for: `subprocess.run`'s child is handed to another parent and runs on."""
    child = kill_parent_of_sleeper(PARENT, "plain", SLEEPER)
    try:
        assert not gone_within(child, 1)
    finally:
        os.kill(child, 9)


@LINUX
def test_a_watched_process_exits_once_its_parent_is_gone() -> None:
    code = (
        "import subprocess, sys; subprocess.run([sys.executable, '-c', sys.argv[1], sys.argv[2]])"
    )
    child = kill_parent_of_sleeper(code, WATCHED, SLEEPER)
    assert gone_within(child, 5), f"process {child} still runs after its parent was killed"


def test_run_tied_runs_as_subprocess_run() -> None:
    done = run_tied([sys.executable, "-c", "print('hi'); raise SystemExit(3)"], capture_output=True)
    assert (done.returncode, done.stdout) == (3, b"hi\n")
    with pytest.raises(TypeError, match="preexec_fn"):
        run_tied(["true"], preexec_fn=lambda: None)


def test_run_tied_runs_no_fork_hook_here() -> None:
    """A `preexec_fn` ran Python's fork hooks in this process, and a Ctrl-C that landed in one
    was swallowed ("Exception ignored in ... _releaseLock"): the run went on to the end."""
    calls = []
    os.register_at_fork(before=lambda: calls.append("before"))
    run_tied(["true"])
    assert calls == []
    subprocess.run(["true"], preexec_fn=lambda: None)  # what the first version did
    assert calls == ["before"]


def test_the_watch_thread_is_a_daemon() -> None:
    """It must not keep a finished worker alive."""
    thread = exit_with_parent(poll_s=60)
    assert thread.daemon and thread.is_alive() and thread.name == "exit-with-parent"
