"""Runs scene jobs (serially, in a process pool or on Ray) and publishes the dataset.

Resumable and safe: the output folder must be empty, or `resume` continues the interrupted run
with the same options (complete scenes are kept, the rest are written again), or `overwrite`
deletes a previous v2xsim dataset there first. Which backend or how many workers ran a scene
never changes a byte of the result.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import shutil
import socket
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sim.processes import exit_with_parent
from v2xsim.constants import (
    COMPLETE_MARKER,
    DEFAULT_VERSION,
    SCENE_INDEX_LIMIT,
    SPLIT_NAMES,
    WORK_DIR,
    is_version_name,
)
from v2xsim.errors import UserError
from v2xsim.files import make_output_dir, read_json, write_json_atomic
from v2xsim.sources import SceneJobSource
from v2xsim.writer import (
    SceneSummary,
    completed_scenes,
    dataset_entries,
    finalize_dataset,
    remove_temp_files,
    write_scene,
)

BACKENDS = ("local", "ray")
JOB_FILE = "job.json"
#: tqdm's default bar with the count to one decimal (it moves in fractions of a scene)
FRACTIONAL_BAR = "{l_bar}{bar}| {n:.1f}/{total_fmt} [{elapsed}<{remaining}, {rate_fmt}{postfix}]"


@dataclass(frozen=True)
class GenerateOptions:
    """How to run a generation (none of these change the dataset's bytes except the first four
    and the last two)."""

    out_dir: Path
    scenes: int
    version: str = DEFAULT_VERSION
    annotation_range_m: float = 70.0
    workers: int = 1
    backend: str = "local"
    resume: bool = False
    overwrite: bool = False
    progress: bool = True
    #: index of the first scene simulated: a dataset of `scenes` scenes from `first_scene` on
    #: holds new scenes of the same town, none of those of a dataset of `first_scene` scenes
    first_scene: int = 0
    #: every scene in this split (e.g. "test": a held-out set); None: about 80/9/11 %
    only_split: str | None = None

    @property
    def scene_indices(self) -> range:
        return range(self.first_scene, self.first_scene + self.scenes)


@dataclass(frozen=True)
class GenerateResult:
    out_dir: Path
    marker: dict[str, Any]
    scenes_generated: int  #: scenes simulated by this run (the rest were resumed)
    seconds: float


def _job_description(source: SceneJobSource, options: GenerateOptions) -> dict[str, Any]:
    """What fixes the dataset's bytes, as plain JSON values (so it compares with job.json)."""
    job = {
        "version": options.version,
        "scenes": options.scenes,
        "annotation_range_m": float(options.annotation_range_m),
        "town": source.town,
        "seed": source.seed,
        **source.describe(),
    }
    if options.first_scene:  # only where set, so earlier datasets' descriptions still match
        job["first_scene"] = options.first_scene
    if options.only_split is not None:
        job["only_split"] = options.only_split
    return json.loads(json.dumps(job))


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for key in sorted(set(a) | set(b)):
            out += _diff(a.get(key), b.get(key), f"{prefix}{key}.")
        return out
    return [] if a == b else [f"{prefix[:-1]} {a!r} vs {b!r}"]


def _same_job(previous: Any, job: dict[str, Any], what: str) -> None:
    if previous != job:
        raise UserError(
            f"--resume with options that differ from {what}: "
            + "; ".join(_diff(previous, job)[:5])
            + " (resume with the same options, or start again with --overwrite)"
        )


def prepare_output(source: SceneJobSource, options: GenerateOptions) -> set[int]:
    """Check / prepare the output folder; returns the scene indices already complete."""
    if options.scenes < 1:
        raise UserError(f"--scenes must be at least 1, got {options.scenes}")
    if options.first_scene < 0:
        raise UserError(f"--first-scene must be at least 0, got {options.first_scene}")
    if options.first_scene + options.scenes > SCENE_INDEX_LIMIT:
        # before anything is written: an absurd count also built a list of every index (OOM)
        last = SCENE_INDEX_LIMIT - 1
        raise UserError(
            f"--first-scene {options.first_scene} + --scenes {options.scenes} passes scene index "
            f"{last}: scenes are named scene_0000 to scene_{last} (4 digits), so --first-scene "
            f"+ --scenes must be at most {SCENE_INDEX_LIMIT}"
        )
    if options.only_split is not None and options.only_split not in SPLIT_NAMES:
        raise UserError(
            f"--split must be one of {', '.join(SPLIT_NAMES)}, got {options.only_split!r}"
        )
    if options.workers < 1:
        raise UserError(f"--workers must be at least 1, got {options.workers}")
    if not (math.isfinite(options.annotation_range_m) and options.annotation_range_m > 0):
        # inf annotated every vehicle of the town, NaN none (every comparison is False)
        raise UserError(
            f"--annotation-range-m must be > 0 and finite (metres from an agent), got "
            f"{options.annotation_range_m}"
        )
    if options.backend not in BACKENDS:
        raise UserError(f"--backend must be one of {', '.join(BACKENDS)}, got {options.backend!r}")
    if options.resume and options.overwrite:
        raise UserError("--resume and --overwrite exclude each other")
    others = [e for e in dataset_entries(DEFAULT_VERSION) if e != DEFAULT_VERSION]
    if not is_version_name(options.version) or options.version in others:
        raise UserError(
            f"--version {options.version!r} is not a version name like {DEFAULT_VERSION!r}: one "
            f"folder name, not '.', '..', or one of {', '.join(others)}"
        )
    out = options.out_dir
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} exists and is not a directory")
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    job = _job_description(source, options)
    if entries and options.overwrite:
        ours = set(dataset_entries(options.version))
        foreign = [e for e in entries if e not in ours]
        # tables of another --version (they hold its completion marker) are a v2xsim dataset
        # too, but not the one --overwrite was told to replace
        versions = [e for e in foreign if (out / e / COMPLETE_MARKER).is_file()]
        others = [e for e in foreign if e not in versions]
        if others:
            raise UserError(
                f"--overwrite refuses to delete {out}: it holds files that are not a v2xsim "
                f"dataset ({', '.join(others[:5])})"
            )
        if versions:
            raise UserError(
                f"--overwrite refuses to delete {out}: it holds a v2xsim dataset of another "
                f"version ({', '.join(versions)}), and --overwrite replaces only the --version "
                f"given ({options.version}); pass --version {versions[0]} to replace it, or "
                "choose another --out"
            )
        # the tables and their completion marker go first: a run killed while deleting the
        # (multi-GiB) rest leaves a folder that no reader takes for a dataset; and the marker
        # before the tables (rmtree deletes in directory order), or a kill among them left a
        # marker over half the tables, which `--resume` took for a complete dataset
        if (out / options.version).is_dir():
            (out / options.version / COMPLETE_MARKER).unlink(missing_ok=True)
        for e in sorted(entries, key=lambda name: name != options.version):
            path = out / e
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        entries = []
    if entries and not options.resume:
        raise UserError(
            f"output directory {out} is not empty; use --resume to continue an interrupted "
            "generation or --overwrite to replace it"
        )
    if options.resume and entries:
        marker_path = out / options.version / COMPLETE_MARKER
        job_path = out / WORK_DIR / JOB_FILE
        if marker_path.exists():  # already complete (maybe killed while cleaning up)
            _same_job(read_json(marker_path).get("generation"), job, "the dataset")
            return set(options.scene_indices)
        if not job_path.exists():
            raise UserError(f"--resume: {out} holds no interrupted v2xsim generation ({job_path})")
        _same_job(read_json(job_path), job, "the interrupted run")
        remove_temp_files(out)
        return {i for i in completed_scenes(out) if i in options.scene_indices}
    make_output_dir(out)
    write_json_atomic(out / WORK_DIR / JOB_FILE, job)
    return set()


def _run_job(
    out_dir: Path, source: SceneJobSource, scene_index: int, annotation_range_m: float
) -> SceneSummary:
    return write_scene(out_dir, source, scene_index, annotation_range_m)


#: how long `--backend ray` waits for the cluster RAY_ADDRESS names to take a connection
RAY_CONNECT_TIMEOUT_S = 5.0


def _ray_host_port(address: str) -> tuple[str, int]:
    """("10.0.0.5", 6379) from "10.0.0.5:6379" or "ray://10.0.0.5:10001"; UserError otherwise."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    host = host.strip("[]")  # an IPv6 address in brackets
    if not sep or not host or not port.isdigit():
        raise UserError(
            f"RAY_ADDRESS={address}: expected HOST:PORT, ray://HOST:PORT, auto or local"
        )
    return host, int(port)


def _join_ray(ray) -> None:
    """`ray.init()`, joining the cluster RAY_ADDRESS names, with a one-line error where none
    answers: Ray retried an address nothing listens on for minutes, printing its own warnings,
    and RAY_ADDRESS=auto without a cluster ended in a ConnectionError traceback (session 64)."""
    address = os.environ.get("RAY_ADDRESS", "").strip()
    if address and address not in ("auto", "local"):
        host, port = _ray_host_port(address)
        try:
            socket.create_connection((host, port), timeout=RAY_CONNECT_TIMEOUT_S).close()
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise UserError(
                f"RAY_ADDRESS={address}: no Ray cluster answers at {host}:{port} ({reason}); "
                "start one (`ray start --head`) or unset RAY_ADDRESS to run Ray on this machine"
            ) from None
    try:
        ray.init(ignore_reinit_error=True, log_to_driver=False)
    except ConnectionError as exc:
        raise UserError(f"--backend ray (RAY_ADDRESS={address or 'unset'}): {exc}") from None


def _ray_cluster():
    """The `ray` module, joined to its cluster; a one-line UserError without Ray or a cluster.
    Called before the output folder is made: a refused run left one a rerun had to --resume."""
    try:
        import ray
    except ImportError:
        raise UserError(
            "--backend ray needs Ray, an optional extra: pip install 'v2xsim[ray]'"
        ) from None
    _join_ray(ray)
    return ray


def _ray_jobs(
    ray, out_dir: Path, source: SceneJobSource, todo: list[int], annotation_range_m: float
) -> Iterator[SceneSummary]:
    """The scene jobs as Ray tasks, yielded as they finish (each writes its own files)."""
    remote = ray.remote(_run_job)
    pending = [remote.remote(out_dir.resolve(), source, i, annotation_range_m) for i in todo]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                summary = ray.get(done[0])
            except ray.exceptions.RayTaskError as exc:
                # Ray's error is a UserError too, worded as the task's whole traceback (73
                # coloured lines for a one-line mistake; session 63): say what a local job says
                if isinstance(exc.cause, UserError):
                    raise UserError(str(exc.cause)) from None
                raise
            yield summary
    finally:  # a failed or interrupted run stops the scene jobs it has not finished
        for ref in pending:
            ray.cancel(ref)


def generate_dataset(
    source: SceneJobSource,
    options: GenerateOptions,
    on_scene_done: Callable[[SceneSummary], None] | None = None,
) -> GenerateResult:
    """Generate `options.scenes` scenes of `source` into `options.out_dir` and publish the tables.

    `on_scene_done` is called in this process after every completed scene (an exception raised
    there interrupts the run like Ctrl-C would; `resume` continues it).
    """
    start = time.perf_counter()
    out = options.out_dir
    ray = _ray_cluster() if options.backend == "ray" else None
    done = prepare_output(source, options)
    marker_path = out / options.version / COMPLETE_MARKER
    if marker_path.exists():  # resumed a complete dataset: at most the staging is left to remove
        shutil.rmtree(out / WORK_DIR, ignore_errors=True)
        return GenerateResult(out, read_json(marker_path), 0, time.perf_counter() - start)
    todo = [i for i in options.scene_indices if i not in done]
    per_frame = options.workers == 1 and options.backend == "local"
    bar = tqdm(
        total=options.scenes,
        initial=len(done),
        unit="scene",
        desc="v2xsim generate",
        disable=not options.progress,
        dynamic_ncols=True,
        # one process moves the bar a frame at a time: "8.6/14", not "8.550000000000008/14"
        bar_format=FRACTIONAL_BAR if per_frame else None,
    )
    frames_done = 0

    def finished(summary: SceneSummary) -> None:
        nonlocal frames_done
        frames_done += summary.frames
        elapsed = max(time.perf_counter() - start, 1e-9)
        bar.set_postfix_str(f"{frames_done / elapsed:.2f} frames/s", refresh=False)
        if per_frame:
            bar.n = round(bar.n)  # fractional per-frame progress -> whole scene
            bar.refresh()
        else:
            bar.update(1)
        if on_scene_done is not None:
            on_scene_done(summary)

    try:
        if options.backend == "ray":
            for summary in _ray_jobs(ray, out, source, todo, options.annotation_range_m):
                finished(summary)
        elif options.workers == 1:
            for i in todo:
                n_frames = source.frames_per_scene
                step = 1.0 / n_frames if n_frames > 0 else 0.0

                def on_frame(step: float = step) -> None:
                    if step:
                        bar.update(step)

                finished(write_scene(out, source, i, options.annotation_range_m, on_frame))
        else:
            ctx = multiprocessing.get_context("spawn")
            # a worker of a killed run (SIGKILL or SIGTERM: no cleanup here) ends itself
            with ProcessPoolExecutor(
                max_workers=options.workers, mp_context=ctx, initializer=exit_with_parent
            ) as pool:
                futures = {
                    pool.submit(_run_job, out, source, i, options.annotation_range_m) for i in todo
                }
                try:
                    while futures:
                        ready, futures = wait(futures, return_when=FIRST_COMPLETED)
                        for fut in ready:
                            finished(fut.result())
                except (Exception, KeyboardInterrupt):
                    for fut in futures:
                        fut.cancel()
                    raise
        generation = _job_description(source, options)
        marker = finalize_dataset(
            out, options.version, source, options.scene_indices, generation, options.only_split
        )
    finally:
        bar.close()
    return GenerateResult(out, marker, len(todo), time.perf_counter() - start)
