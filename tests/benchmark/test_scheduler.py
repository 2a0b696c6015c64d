"""Training several networks at once: the same networks as one at a time, teachers first,
the first error stops the rest."""

from __future__ import annotations

import dataclasses
import multiprocessing
import signal
from pathlib import Path

import pytest
import torch
from bench_fixtures import FakeReader
from process_fixtures import running

from benchmark import scheduler
from benchmark.cache import anchors_khw5, build_cache
from benchmark.configs import SMOKE
from benchmark.data import FrameDataset
from benchmark.plan import JobFactory
from benchmark.train import DistInfo, checkpoint_path, load_checkpoint, train_job

CONFIG = dataclasses.replace(
    SMOKE, train=dataclasses.replace(SMOKE.train, epochs=2, steps_per_epoch=2, milestones=(1,))
)


def _train_set(tmp: Path) -> FrameDataset:
    cache = build_cache(FakeReader(frames=2), "fake", CONFIG, tmp / "cache", progress=False)
    return FrameDataset(cache, "train", CONFIG.grid, anchors_khw5(CONFIG), max_frames=4)


def _weights(out: Path, run_name: str) -> dict[str, torch.Tensor]:
    return torch.load(checkpoint_path(out, run_name), map_location="cpu", weights_only=False)[
        "model"
    ]


@pytest.mark.slow
def test_two_at_a_time_trains_the_networks_of_one_at_a_time(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(scheduler, "available_cores", lambda: 2)  # 1 thread a worker
    data = _train_set(tmp_path)
    factory = JobFactory(CONFIG, "fake")
    # the teacher, its student (which must wait for it) and an independent network
    order = [factory.teacher(), factory.plain("disconet"), factory.plain("lower-bound")]
    done: list[str] = []
    parallel = scheduler.train_all(
        order,
        CONFIG,
        data,
        tmp_path / "two",
        seed=1,
        progress=False,
        jobs=2,
        on_done=lambda job, result: done.append(job.run_name),
    )
    assert list(parallel) == ["upper-bound", "disconet", "lower-bound"]
    assert done.index("upper-bound") < done.index("disconet")
    assert all(r.epochs == 2 and not r.reused for r in parallel.values())

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for job in order:
            train_job(job, CONFIG, data, tmp_path / "one", seed=1, progress=False)
    finally:
        torch.set_num_threads(threads)
    for job in order:
        a, b = _weights(tmp_path / "two", job.run_name), _weights(tmp_path / "one", job.run_name)
        assert a.keys() == b.keys()
        for name in a:
            torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)
        assert (
            parallel[job.run_name].epoch_losses
            == load_checkpoint(checkpoint_path(tmp_path / "one", job.run_name), CONFIG, job)[
                "epoch_losses"
            ]
        )

    # a second call reuses everything without starting workers
    again = scheduler.train_all(order, CONFIG, data, tmp_path / "two", seed=1, jobs=2)
    assert all(r.reused for r in again.values())


@pytest.mark.slow
def test_the_first_error_stops_the_others_and_is_raised(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(scheduler, "available_cores", lambda: 2)
    data = _train_set(tmp_path)
    factory = JobFactory(CONFIG, "fake")
    lower = factory.plain("lower-bound")
    # an unfinished checkpoint without --resume is an error in its worker
    train_job(lower, CONFIG, data, tmp_path, seed=0, progress=False, stop_after_epochs=1)
    order = [factory.teacher(), factory.plain("disconet"), lower]
    stopped = []
    real_stop = scheduler._stop_workers

    def stop(pool) -> None:
        stopped.extend((pool._processes or {}).values())
        real_stop(pool)

    monkeypatch.setattr(scheduler, "_stop_workers", stop)
    with pytest.raises(ValueError, match="--resume"):
        scheduler.train_all(order, CONFIG, data, tmp_path, seed=0, progress=False, jobs=2)
    assert not [p for p in multiprocessing.active_children() if p.is_alive()]  # all stopped
    # killed, not left to finish: a pool's shutdown alone also leaves none alive once the
    # teacher's few steps are done, so that check could not fail (session 63, an audit)
    assert len(stopped) == 2 and all(p.exitcode == -signal.SIGTERM for p in stopped)
    # and with resume, the run finishes what the failed one left
    results = scheduler.train_all(
        order, CONFIG, data, tmp_path, seed=0, progress=False, jobs=2, resume=True
    )
    assert all(r.epochs == 2 for r in results.values())


def test_chains_train_in_this_process_and_bad_jobs_are_refused(tmp_path: Path) -> None:
    factory = JobFactory(CONFIG, "fake")
    teacher, student = factory.teacher(), factory.plain("disconet")
    assert not scheduler._can_overlap([teacher, student])  # the student waits anyway
    assert scheduler._can_overlap([teacher, factory.plain("lower-bound")])
    assert scheduler._can_overlap([student, factory.compressed("disconet", 16)])
    lower = factory.plain("lower-bound")
    assert scheduler.effective_jobs([teacher, student], CONFIG, tmp_path, 2) == 1
    assert scheduler.effective_jobs([teacher, student, lower], CONFIG, tmp_path, 2) == 2
    assert scheduler.effective_jobs([teacher, student, lower], CONFIG, tmp_path, 1) == 1
    for bad in (0, -1):
        with pytest.raises(ValueError, match=f"--jobs {bad}: expected a whole number >= 1"):
            scheduler.check_jobs(bad)


PARENT = """
import os, sys, time, multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from benchmark.scheduler import _init_worker

if __name__ == "__main__":
    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(1, mp_context=ctx, initializer=_init_worker, initargs=(1,))
    print(pool.submit(os.getpid).result(), flush=True)
    pool.submit(time.sleep, 120)  # a training that would outlive its killed parent
    time.sleep(120)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_a_killed_bench_leaves_no_worker_training(tmp_path: Path) -> None:
    """SIGKILL (or SIGTERM) of `bench` runs no cleanup; its workers went on training unseen."""
    import os
    import subprocess
    import sys
    import time

    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    parent = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env, cwd=root
    )
    try:
        worker = int(parent.stdout.readline())
        assert running(worker)
        parent.kill()
        parent.wait(timeout=10)
        deadline = time.monotonic() + 15
        while running(worker) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not running(worker), f"worker {worker} still runs after its parent was killed"
    finally:
        parent.kill()
        parent.stdout.close()


STOPPED = """
import sys, time, multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from benchmark.scheduler import _init_worker, _stop_workers


def train_with_a_bar() -> None:
    from tqdm import tqdm

    tqdm(total=10, file=sys.stderr)  # as a training's progress bar
    print("bar", flush=True)
    time.sleep(120)


if __name__ == "__main__":
    pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                               initargs=(1,))
    pool.submit(train_with_a_bar)
    while not sys.stdin.readline():
        pass
    _stop_workers(pool)  # what a Ctrl-C of `bench --jobs 2` does
"""


def test_workers_stopped_on_ctrl_c_leak_no_semaphore(tmp_path: Path) -> None:
    """Python warned "There appear to be 2 leaked semaphore objects" after `bench --jobs 2`'s
    one-line "interrupted": tqdm's default lock in each stopped worker (session 63)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "stopped.py"
    script.write_text(STOPPED)
    root = Path(__file__).resolve().parents[2]
    parent = subprocess.Popen(
        [sys.executable, str(script)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(root)},
        cwd=root,
    )
    try:
        assert parent.stdout.readline() == "bar\n"
        _, err = parent.communicate("go\n", timeout=60)
    finally:
        parent.kill()
    assert parent.returncode == 0, err
    assert "leaked semaphore" not in err, err


@pytest.mark.parametrize(
    ("cores", "world_size", "device", "expected"),
    [(2, 1, "cpu", 2), (1, 1, "cpu", 1), (16, 1, "cpu", 2), (2, 2, "cpu", 1), (16, 1, "cuda", 1)],
)
def test_two_at_a_time_only_on_a_cpu_of_two_cores_outside_torchrun(
    monkeypatch, cores: int, world_size: int, device: str, expected: int
) -> None:
    monkeypatch.setattr(scheduler, "available_cores", lambda: cores)
    info = DistInfo(world_size=world_size, device=torch.device(device))
    assert scheduler.default_jobs(info) == expected


@pytest.mark.parametrize("jobs", [0, -1, True, 2.0, "2"])
def test_jobs_must_be_a_whole_number_from_one(jobs) -> None:
    with pytest.raises(ValueError, match="--jobs .*: expected a whole number >= 1"):
        scheduler.check_jobs(jobs)
    assert scheduler.check_jobs(3) == 3
