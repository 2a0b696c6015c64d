"""Train a target's networks, several at once on a CPU, each teacher before its students.

Why: at the `cpu` size one training keeps two cores only partly busy (small convolutions, the
Python between ops, data loading), so two trainings with one thread each get through more steps
than one with two threads: 3.2 + 2.8 against 4.75 steps a second for the lower-bound on this
project's 2-core machine, 1.27x (docs/benchmark.md). Each network still trains exactly as it
would alone: the same seed, data order and schedule; its own checkpoint every epoch, so a killed
run resumes with `--resume` as before.

The thread count is part of what a network's last digits depend on (oneDNN splits its sums by
thread), so `jobs` is a setting like the seed: the same arguments on the same machine give the
same networks. Networks that can only train one after another (a teacher and its one student)
train in this process with every thread: faster, but other last digits than two at a time.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path

from benchmark.configs import BenchConfig
from benchmark.data import FrameDataset
from benchmark.plugins import load_plugins, loaded_plugins
from benchmark.train import DistInfo, TrainJob, TrainResult, is_finished, train_job
from sim.processes import exit_with_parent


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_jobs(info: DistInfo) -> int:
    """2 on a CPU with at least 2 cores; 1 on a GPU or under torchrun (one network a device)."""
    if info.world_size > 1 or info.device.type != "cpu":
        return 1
    return 2 if available_cores() >= 2 else 1


def threads_per_job(jobs: int) -> int:
    return max(1, available_cores() // max(1, jobs))


def check_jobs(jobs: int) -> int:
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ValueError(f"--jobs {jobs!r}: expected a whole number >= 1")
    return jobs


def _init_worker(threads: int, plugins: Sequence[str] = ()) -> None:
    import threading

    import torch
    from tqdm import tqdm

    load_plugins(plugins)  # the methods of `bench --plugin`, which a spawned process lacks
    torch.set_num_threads(threads)
    torch.set_num_interop_threads(1)
    exit_with_parent()  # a killed `bench` leaves no training behind (sim.processes)
    # tqdm's default lock holds a multiprocessing semaphore, which a spawned worker shares with
    # no one; stopped on Ctrl-C, the worker never unregistered it and Python warned of "leaked
    # semaphore objects" after the one-line "interrupted" (session 63)
    tqdm.set_lock(threading.RLock())


def train_all(
    order: Sequence[TrainJob],
    config: BenchConfig,
    train_set: FrameDataset,
    out: Path,
    *,
    seed: int = 0,
    resume: bool = False,
    progress: bool = True,
    jobs: int = 1,
    dist_info: DistInfo | None = None,
    on_done: Callable[[TrainJob, TrainResult], None] | None = None,
    keep_epochs: bool = False,
) -> dict[str, TrainResult]:
    """Train (or reuse) every job of `order` (teachers before students, as
    `plan.training_order` gives them), up to `jobs` at a time; {run name: result}.

    `jobs == 1` (the default on a GPU and under torchrun), or jobs that can only run one after
    another (a teacher and its one student), train in this process with all its threads.
    Otherwise each runs in a spawned worker process with `threads_per_job(jobs)` threads; a job
    starts once its teacher has finished. The first error stops the other workers and is raised here
    (what they finished is kept: every epoch is checkpointed). `keep_epochs`: every job keeps
    each epoch's weights too (`train.epoch_snapshot_path`).
    """
    jobs = effective_jobs(order, config, out, jobs)
    on_done = on_done or (lambda job, result: None)
    results: dict[str, TrainResult] = {}
    if jobs > 1:  # finished networks are reused here, without starting a worker for them
        for job in order:
            if is_finished(out, config, job):
                results[job.run_name] = train_job(job, config, train_set, out, seed=seed)
                on_done(job, results[job.run_name])
    waiting = [job for job in order if job.run_name not in results]
    options = {"seed": seed, "resume": resume, "progress": progress, "keep_epochs": keep_epochs}
    if jobs == 1:
        for job in waiting:
            result = train_job(job, config, train_set, out, **options, dist_info=dist_info)
            results[job.run_name] = result
            on_done(job, result)
        return {job.run_name: results[job.run_name] for job in order}

    names = {job.run_name for job in order}
    free_slots = list(range(min(jobs, len(waiting))))
    running: dict[Future, tuple[TrainJob, int]] = {}  # -> (job, progress-bar slot)
    pool = ProcessPoolExecutor(
        len(free_slots),
        # spawn, not fork: a forked child would inherit this process's torch threads and locks
        mp_context=mp.get_context("spawn"),
        initializer=_init_worker,
        initargs=(threads_per_job(jobs), loaded_plugins()),
    )
    try:
        while waiting or running:
            for job in list(waiting):
                if not free_slots:
                    break
                teacher = job.teacher.run_name if job.teacher is not None else None
                if teacher is not None and teacher in names and teacher not in results:
                    continue  # its teacher is still training (or waiting)
                slot = free_slots.pop(0)
                waiting.remove(job)
                future = pool.submit(
                    train_job, job, config, train_set, out, **options, progress_position=slot
                )
                running[future] = (job, slot)
            if not running:  # cannot happen with `training_order`'s order; never hang on it
                raise ValueError(
                    "jobs wait for teachers that are not in the list: "
                    + ", ".join(j.run_name for j in waiting)
                )
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                job, slot = running.pop(future)
                free_slots = sorted([*free_slots, slot])
                result = future.result()  # a worker's error (or BrokenProcessPool) is raised here
                results[job.run_name] = result
                on_done(job, result)
    except BaseException:
        _stop_workers(pool)  # the other trainings stop at once; their last epochs are on disk
        raise
    pool.shutdown(wait=True)
    return {job.run_name: results[job.run_name] for job in order}


def effective_jobs(order: Sequence[TrainJob], config: BenchConfig, out: Path, jobs: int) -> int:
    """How many networks `train_all` will train at once: `jobs`, or 1 when no two of the
    networks still to train could run together (then one process with all its threads is faster).
    """
    check_jobs(jobs)
    if jobs == 1:
        return 1
    waiting = [job for job in order if not is_finished(out, config, job)]
    return jobs if _can_overlap(waiting) else 1


def _can_overlap(jobs: Sequence[TrainJob]) -> bool:
    """Whether two of `jobs` could train at the same time (neither is the other's teacher)."""

    def teacher_of(job: TrainJob) -> str | None:
        return job.teacher.run_name if job.teacher is not None else None

    return any(
        teacher_of(a) != b.run_name and teacher_of(b) != a.run_name
        for i, a in enumerate(jobs)
        for b in jobs[i + 1 :]
    )


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Kill the pool's processes now (`shutdown` alone would wait for running trainings)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        process.terminate()
    # then let the pool's own manager thread see them gone and reap them (joining them here as
    # well races with it: a process reaped by the other thread can look alive for a moment)
    pool.shutdown(wait=True, cancel_futures=True)
    for process in processes:
        process.join(timeout=10)
