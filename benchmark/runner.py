"""`v2xsim bench`: check the input, build the BEV cache, train what a target needs, score it.

`run_bench` runs one target once, in phases: the datasets (`open_bench_data`), the frame sets
on the BEV cache (`frame_sets`), the networks (`benchmark.plan` says which, `benchmark.scheduler`
trains them), the scores (`benchmark.scoring`) and the report (`benchmark.report`). Results go
to `<out>/<target>/results.{json,md}` with the pictures beside them; `run_bench_seeds` runs a
target once per seed and summarises over the seeds.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from benchmark.configs import BenchConfig, get_config
from benchmark.plan import OWN_METHOD_HINT, SUITES, JobFactory, plan_rows, training_order
from benchmark.plugins import load_plugins, plugin_sources
from benchmark.scoring import score_rows
from v2xsim.files import make_output_dir

if TYPE_CHECKING:  # torch and the cache load only when a bench runs
    from benchmark.cache import BevCache, DatasetReader
    from benchmark.data import FrameDataset

#: the splits `run_bench` can score (`--eval-split`); train is what it trains on
EVAL_SPLITS: tuple[str, ...] = ("test", "val")
DEFAULT_OUT_ROOT = Path("data/bench")


def _describe_budget(
    config: BenchConfig, train_frames: int, test_frames: int, scored_on: str = "test frames"
) -> str:
    tc = config.train
    steps_full = int(np.ceil(train_frames / tc.batch_frames))
    steps = steps_full if tc.steps_per_epoch is None else min(steps_full, tc.steps_per_epoch)
    warmup = f" (ramped over {tc.kd_warmup_epochs} epochs)" if tc.kd_warmup_epochs else ""
    if tc.kd_car_weight != 1.0:
        warmup += f", car cells weighing {tc.kd_car_weight:g}x"
    if tc.kd_temperature != 1.0:
        warmup += f", KD temperature {tc.kd_temperature:g}"
    short = ""
    if tc.steps_per_epoch is not None and steps < tc.steps_per_epoch:
        # an epoch is one pass at most: fewer frames train fewer steps, not more passes
        short = f" (an epoch ends with the data: not train.steps_per_epoch={tc.steps_per_epoch})"
    return (
        f"training budget per network: {tc.epochs} epochs x {steps} steps{short} "
        f"x {tc.batch_frames} frames "
        f"= {tc.epochs * steps * tc.batch_frames} frame passes (of {train_frames} training frames); "
        f"Adam lr {tc.lr}, MultiStepLR {list(tc.milestones)} x {tc.gamma}, "
        f"lambda_kd {tc.lambda_kd:g}{warmup}; "
        f"scoring on {test_frames} {scored_on}"
    )


def float32_schedule_line(asked: BenchConfig, trains: BenchConfig) -> str:
    """What the float32 schedule changes against the asked config, and how to undo it ("" where
    nothing that trains changes: lambda_kd is not named when no layer is distilled)."""
    a, t = asked.train, trains.train
    changes, undo = [], []
    if t.steps_per_epoch != a.steps_per_epoch:
        changes.append(f"{t.steps_per_epoch} steps an epoch instead of {a.steps_per_epoch}")
        undo.append(f"--set train.steps_per_epoch={a.steps_per_epoch}")
    if t.lambda_kd != a.lambda_kd and t.kd_layers:
        changes.append(f"lambda_kd {t.lambda_kd:g} instead of {a.lambda_kd:g}")
        undo.append(f"--set train.lambda_kd={a.lambda_kd:g}")
    if not changes:
        return ""
    return (
        f"float32 schedule: this CPU has no bfloat16, so {trains.name} trains "
        f"{' and '.join(changes)} (train.float32_*: the same time budget, docs/benchmark.md; "
        f"{' '.join(undo)} trains the bfloat16 schedule in float32)"
    )


def default_out_dir(config_name: str, overrides: Sequence[str] = ()) -> Path:
    """`data/bench/<config>`; a variant that trains differently: `data/bench/<config>-<fp>`."""
    config, plain = get_config(config_name, overrides), get_config(config_name)
    if config.fingerprint() != plain.fingerprint():
        return DEFAULT_OUT_ROOT / f"{config.name}-{config.fingerprint()[:8]}"
    fallback = config.for_float32_fallback().fingerprint()
    if fallback != plain.for_float32_fallback().fingerprint():
        # a variant of the float32 schedule alone: named by what it trains there (by the
        # bfloat16 fingerprint, every such variant shared the plain config's hash; an audit)
        return DEFAULT_OUT_ROOT / f"{config.name}-{fallback[:8]}"
    return DEFAULT_OUT_ROOT / config.name


def results_folder(
    out: Path,
    target: str,
    config_name: str,
    overrides: Sequence[str] = (),
    eval_fingerprint: str | None = None,
    eval_split: str = "test",
) -> Path:
    """Where a run writes its results: `<out>/<target>`, a variant `<out>/<target>-<fp>`; scored
    on another dataset (`--eval-data`), `-eval-<its fingerprint>` after either, and on the val
    split (`--eval-split val`), `-val` last."""
    name = target
    changed = get_config(config_name, overrides).settings_fingerprint()
    if overrides and changed != get_config(config_name).settings_fingerprint():
        name += f"-{changed[:8]}"  # (an override that repeats the config's value is none)
    if eval_fingerprint is not None:
        name += f"-eval-{eval_fingerprint[:8]}"
    if eval_split != "test":
        name += f"-{eval_split}"
    return Path(out) / name


def eval_fingerprint(
    eval_data: str | Path | None, version: str | None, data_fingerprint: str
) -> str | None:
    """The fingerprint of the `--eval-data` dataset that names a run's results folder, or None
    where there is none or it is the training dataset (`data_fingerprint`)."""
    from benchmark.cache import dataset_fingerprint
    from v2xsim.constants import DEFAULT_VERSION

    if eval_data is None:
        return None
    scored = dataset_fingerprint(Path(eval_data), version or DEFAULT_VERSION)
    return None if scored == data_fingerprint else scored


def open_eval_dataset(
    eval_data: str | Path, version: str, data_fingerprint: str, split: str = "test"
):
    """(reader, fingerprint) of the `--eval-data` dataset, or None where it is the training
    dataset itself; ValueError naming it where it is missing, invalid or has no `split` scenes."""
    try:
        ds = open_dataset(Path(eval_data), version, flag="--eval-data")
    except ValueError as exc:
        raise ValueError(f"--eval-data {eval_data}: {exc}") from None
    if not ds.split_scenes(split):
        raise ValueError(f"--eval-data {eval_data}: its {split} split has no scenes")
    fingerprint = eval_fingerprint(eval_data, version, data_fingerprint)
    return None if fingerprint is None else (ds, fingerprint)


@dataclass(frozen=True)
class BenchData:
    """The datasets of one bench run: the one it trains on and, with `--eval-data` naming
    another, the one it scores."""

    root: Path
    reader: DatasetReader
    fingerprint: str
    eval_split: str = "test"
    eval_root: Path | None = None  #: the `--eval-data` dataset, where it is another one
    eval_reader: DatasetReader | None = None
    eval_fingerprint: str | None = None

    @property
    def scored_reader(self) -> DatasetReader:
        return self.reader if self.eval_root is None else self.eval_reader

    @property
    def scored_fingerprint(self) -> str:
        return self.fingerprint if self.eval_fingerprint is None else self.eval_fingerprint

    def scored_on(self) -> str:
        """The frames scored, as the budget line says it."""
        where = f" of {self.eval_root}" if self.eval_root is not None else ""
        return f"{self.eval_split} frames{where}"


def open_bench_data(
    dataroot: Path, version: str, eval_data: str | Path | None = None, eval_split: str = "test"
) -> BenchData:
    """The datasets a run needs, each checked before anything is cached or trained; ValueError
    naming the dataset where one is missing, invalid, or lacks the split it is used for."""
    from benchmark.cache import dataset_fingerprint

    ds = open_dataset(dataroot, version)  # a missing dataset: its one-line error, nothing else
    empty = [split for split in ("train", "test") if not ds.split_scenes(split)]
    if empty:  # before caching anything: a held-out set can be all test scenes
        raise ValueError(
            f"dataset {dataroot} has no {' and no '.join(empty)} scenes; the benchmark needs "
            "both (a dataset from `v2xsim generate --split test` is a held-out set: score "
            "networks trained on another dataset on it with `v2xsim bench --eval-data`)"
        )
    if eval_split not in EVAL_SPLITS:
        raise ValueError(f"--eval-split {eval_split!r}; allowed: {', '.join(EVAL_SPLITS)}")
    fingerprint = dataset_fingerprint(dataroot, version)
    data = BenchData(dataroot, ds, fingerprint, eval_split)
    held_out = None
    if eval_data is not None:
        held_out = open_eval_dataset(eval_data, version, fingerprint, eval_split)
    if held_out is not None:
        reader, scored = held_out
        return dataclasses.replace(
            data, eval_root=Path(eval_data), eval_reader=reader, eval_fingerprint=scored
        )
    if not ds.split_scenes(eval_split):
        raise ValueError(f"dataset {dataroot} has no {eval_split} scenes to score")
    return data


@dataclass(frozen=True)
class FrameSets:
    """The frames one run trains on and scores, read from the BEV cache."""

    cache: BevCache  #: the training dataset's cache
    train: FrameDataset  #: the train split
    scored: FrameDataset  #: the split scored (test, val, or `--eval-data`'s)
    #: the cache the scored frames come from: `cache`, or that split's own (`--eval-split val`,
    #: `--eval-data`), which the log and results.json named as `cache` before (a config audit)
    scored_cache: BevCache


def _cache_on_main(
    reader: DatasetReader,
    data_fingerprint: str,
    config: BenchConfig,
    cache_root: Path,
    splits: Sequence[str],
    progress: bool,
    info,
) -> BevCache:
    """The cache, written by the main process alone while the others wait (torchrun)."""
    from benchmark.cache import build_cache
    from benchmark.train import barrier

    if info.is_main:
        built = build_cache(reader, data_fingerprint, config, cache_root, splits, progress)
    barrier(info)
    if not info.is_main:
        built = build_cache(reader, data_fingerprint, config, cache_root, splits, False)
    return built


def frame_sets(
    data: BenchData, config: BenchConfig, cache_root: Path, info, progress: bool = True
) -> FrameSets:
    """The train and scored frame sets (building what the cache lacks); ValueError where the
    dataset yields no training or no test frames."""
    from benchmark.cache import CACHED_SPLITS, anchors_khw5
    from benchmark.data import FrameDataset

    cache = _cache_on_main(
        data.reader, data.fingerprint, config, cache_root, CACHED_SPLITS, progress, info
    )
    anchors = anchors_khw5(config)
    grid, agents = config.grid, config.data.max_agents
    train_set = FrameDataset(cache, "train", grid, anchors, agents, config.data.max_train_frames)
    test_set = FrameDataset(cache, "test", grid, anchors, agents, config.data.max_test_frames)
    if len(train_set) == 0 or len(test_set) == 0:
        raise ValueError(
            f"dataset {data.root} has {len(train_set)} training and {len(test_set)} test frames; "
            "the benchmark needs both (generate more scenes)"
        )
    if data.eval_root is not None or data.eval_split != "test":  # its own cache key: that split
        scored_cache = _cache_on_main(
            data.scored_reader,
            data.scored_fingerprint,
            config,
            cache_root,
            (data.eval_split,),
            progress,
            info,
        )
        test_set = FrameDataset(scored_cache, data.eval_split, grid, anchors, agents)
        return FrameSets(cache, train_set, test_set, scored_cache)
    return FrameSets(cache, train_set, test_set, cache)


def _announce_config(
    say: Callable[[str], None],
    target: str,
    asked: BenchConfig,
    config: BenchConfig,
    precision: str,
    plugins: Sequence[str],
    added: Sequence[str],
) -> None:
    """The config printed as it trains here (`asked`: as named, before the float32 schedule)."""
    say(f"bench {target}: config {config.name!r} ({config.description})")
    if plugins:
        say(f"plugins {', '.join(plugins)}: methods {', '.join(added) or 'none new'}")
        if added and target in SUITES:  # a suite trained the paper's rows alone, silently
            say(
                f"  ({target} trains the paper's rows only: bench {added[0]} alone with the same "
                "--out, and `v2xsim seeds` puts both in one table)"
            )
    if line := float32_schedule_line(asked, config):
        say(line)
    say(f"config {config.name}:")
    for line in config.settings_lines():
        say(line)
    layout = (
        ", channels_last" if config.train.channels_last and "channels_last" not in precision else ""
    )
    say(f"  (the train fields are what the config asks; here it trains in {precision}{layout})")


def _plan(
    target: str, config: BenchConfig, fingerprint: str, out: Path, seed: int, resume: bool = True
):
    """(rows, training order) of a target; ValueError, before anything trains, on a checkpoint
    of another config, dataset or network in `out`, and (without `resume`) on unfinished ones:
    found in its turn, that refusal came after the networks before it had trained, or beside
    those other workers had started (session 63)."""
    from benchmark.train import checkpoint_path, load_checkpoint

    tc = config.train
    if target == "ablation-fusion" and (not tc.kd_layers or tc.lambda_kd == 0):
        # its "w/ KD" rows were the no-KD networks (or trained as them): a gain of ±0
        what = "train.kd_layers=()" if not tc.kd_layers else "train.lambda_kd=0"
        raise ValueError(
            f"ablation-fusion trains each strategy without and with KD, and {what} distils "
            "nothing; give the layers and a weight, e.g. --set train.kd_layers=M1,M2,M3"
        )
    rows = plan_rows(target, JobFactory(config, fingerprint))
    order = training_order(rows)
    unfinished = []
    for job in order:
        path = checkpoint_path(out, job.run_name)
        if path.is_file():
            epoch = load_checkpoint(path, config, job, seed)["epoch"]
            if epoch < config.train.epochs:
                unfinished.append(f"{job.run_name} ({epoch}/{config.train.epochs} epochs)")
    if unfinished and not resume:
        raise ValueError(
            f"{out} holds unfinished trainings: {', '.join(unfinished)}; rerun with --resume "
            "to continue them, or delete their checkpoints"
        )
    return rows, order


def _announce_networks(
    say: Callable[[str], None], order: Sequence, at_once: int, threads: int
) -> None:
    """The networks to train, how many at once, and the settings a method pins."""
    from models.registry import overridden_settings

    each = f"{threads} thread{'s' * (threads > 1)} each"
    how = f"{at_once} at a time, {each}" if at_once > 1 else f"in turn, {each}"
    say("networks: " + ", ".join(j.run_name for j in order) + f" ({how})")
    for job in order:
        pinned = overridden_settings(job.method, job.model_config)
        if pinned:
            say(f"  {job.run_name} ignores the config here: " + ", ".join(pinned))


def _write_report(
    target: str,
    results: list,
    results_dir: Path,
    config: BenchConfig,
    meta: dict,
    data: BenchData,
    scored_frames: int,
    say: Callable[[str], None],
) -> None:
    """results.json and results.md, with the target's own section (Table 1's ordering, the
    ablations' gains, the compression curve) and where the scored frames came from."""
    from benchmark.report import (
        compression_section,
        kd_gain_table,
        kd_layers_gain_table,
        ordering_section,
        results_table,
        write_results,
    )

    sections = {
        "all": ordering_section,
        "ablation-fusion": kd_gain_table,
        "ablation-kd": kd_layers_gain_table,
        "compression": compression_section,
    }
    section = sections[target](results) if target in sections else ""
    scored_line = ""
    if data.eval_root is not None:
        scored_line = (
            f"Scored on the {scored_frames} {data.eval_split} frames of `{data.eval_root}` "
            f"(`--eval-data`, dataset {data.eval_fingerprint}); the networks trained on "
            f"`{data.root}` ({data.fingerprint})."
        )
    elif data.eval_split != "test":
        scored_line = f"Scored on the {scored_frames} {data.eval_split} frames, not on test."
    json_path, md_path = write_results(
        results,
        results_dir,
        config_name=config.name,
        config=config.to_dict(),
        title=results_title(target),
        meta=meta,
        sections=[scored_line, section],
    )
    say(results_table(results))
    if target in ("all", "compression"):  # on the screen too; the ablations' stay in the file
        say(section)
    say(f"wrote {json_path} and {md_path}")


def run_bench(
    target: str,
    config_name: str,
    dataroot: str | Path | None = None,
    version: str | None = None,
    out_dir: str | Path | None = None,
    seed: int = 0,
    resume: bool = False,
    log: Callable[[str], None] | None = None,
    progress: bool = True,
    overrides: Sequence[str] = (),
    jobs: int | None = None,
    cache_root: str | Path | None = None,
    keep_epochs: bool = False,
    eval_data: str | Path | None = None,
    eval_split: str = "test",
    plugins: Sequence[str] = (),
) -> int:
    """Train what `target` needs (reusing finished checkpoints), score it, write results + plots.

    `plugins`: modules imported first (`benchmark.plugins`), whose methods can be the target.
    `eval_split`: "val" scores the val scenes (every `data.stride("val")`-th key frame), e.g. to
    choose a setting without looking at test, into `results_folder(..., eval_split="val")`.
    `eval_data`: score on that dataset's test scenes (every `frame_stride`-th key frame, not
    capped by `max_test_frames`) instead of the training dataset's, into
    `results_folder(..., eval_fingerprint)`; the networks train on `dataroot` as always.

    `jobs`: networks trained at once (`benchmark.scheduler`; None: 2 on a CPU with 2+ cores).
    `keep_epochs`: the networks trained here keep each epoch's weights for a learning curve
    (`benchmarks/val_curve.py`); scores and checkpoints are the same either way.

    `overrides` ("train.lambda_kd=1", ...) change the named config (`configs.with_overrides`).
    A variant's results go to `<out>/<target>-<settings fingerprint>`, never over the plain
    config's; without `out_dir`, a variant that trains differently gets its own folder.
    `cache_root`: where the BEV cache lives (default `<out>/cache`; seeds share one).
    """
    from models.registry import METHODS

    log = log or (lambda s: None)
    check_seed(seed)
    config = get_config(config_name, overrides)
    added = load_plugins(plugins)
    if target not in METHODS and target not in SUITES:
        hint = OWN_METHOD_HINT
        if plugins and not added:  # else it read as if --plugin had been forgotten
            hint = f"--plugin {', '.join(plugins)} registered no method; {hint}"
        raise ValueError(
            f"unknown method {target!r}; allowed: {', '.join([*METHODS, *SUITES])} ({hint})"
        )

    import torch

    from benchmark.hardware import FLOAT32_CHANNELS_LAST, describe_precision, training_precision
    from benchmark.scheduler import (
        check_jobs,
        default_jobs,
        effective_jobs,
        threads_per_job,
        train_all,
    )
    from benchmark.train import barrier, setup_distributed, wait_for_main
    from benchmark.visibility import seen_by_self
    from v2xsim.constants import DEFAULT_DATAROOT, DEFAULT_VERSION
    from v2xsim.provenance import package_version, source_revision

    dataroot = Path(dataroot) if dataroot is not None else DEFAULT_DATAROOT
    version = version or DEFAULT_VERSION
    out = Path(out_dir) if out_dir is not None else default_out_dir(config_name, overrides)
    cache_root = Path(cache_root) if cache_root is not None else out / "cache"
    info = setup_distributed()
    at_once = default_jobs(info) if jobs is None else check_jobs(jobs)
    if at_once > 1 and info.world_size > 1:
        raise ValueError(f"--jobs {at_once}: under torchrun every process trains the same network")
    say = log if info.is_main else (lambda s: None)
    data = open_bench_data(dataroot, version, eval_data, eval_split)
    if Path(out).exists() and not Path(out).is_dir():
        raise ValueError(f"--out {out} is a file; give a folder for the results")
    results_dir = results_folder(
        out, target, config_name, overrides, data.eval_fingerprint, eval_split
    )
    if results_dir.exists() and not results_dir.is_dir():  # found after training, before
        raise ValueError(f"{results_dir} is a file, where the results folder goes; move it")
    asked = config
    precision = training_precision(config.train.autocast_bf16, info.device)
    if precision == FLOAT32_CHANNELS_LAST:
        config = config.for_float32_fallback()  # the same budget in float32: fewer steps
    _announce_config(say, target, asked, config, precision, plugins, added)
    rows, order = _plan(target, config, data.fingerprint, out, seed, resume)
    make_output_dir(out)  # after the user's input is checked: a mistake leaves no empty folder

    t0 = time.perf_counter()
    frames = frame_sets(data, config, cache_root, info, progress)
    scored_elsewhere = frames.scored_cache.folder != frames.cache.folder
    elsewhere = f"; the scored frames' {frames.scored_cache.folder}" if scored_elsewhere else ""
    say(f"cache {frames.cache.folder}{elsewhere} ({time.perf_counter() - t0:.1f} s)")
    say(_describe_budget(config, len(frames.train), len(frames.scored), data.scored_on()))
    at_once = effective_jobs(order, config, out, at_once)
    threads = threads_per_job(at_once) if at_once > 1 else torch.get_num_threads()
    _announce_networks(say, order, at_once, threads)
    say(describe_precision(config.train.autocast_bf16, info.device))

    def report(job, result) -> None:
        state = result.describe()
        losses = ", ".join(f"{x:.4g}" for x in result.epoch_losses)
        say(f"  {job.run_name}: {state}; epoch losses [{losses}]")

    trained = train_all(
        order,
        config,
        frames.train,
        out,
        seed=seed,
        resume=resume,
        progress=progress,
        jobs=at_once,
        dist_info=info,
        on_done=report,
        keep_epochs=keep_epochs,
    )
    # what the scored networks were trained with, read back from their checkpoints for
    # networks reused here (so a rescoring run reports the training it scores, not itself)
    train_seconds = {name: r.recorded_seconds for name, r in trained.items()}  # None: unknown
    network_threads = {name: r.threads for name, r in trained.items()}
    if len(set(network_threads.values())) == 1 and None not in network_threads.values():
        threads = next(iter(network_threads.values()))
    if not info.is_main:
        wait_for_main(info)  # rank 0 scores alone: leave (or start the next seed) with it
        return 0

    test_set = frames.scored
    labels = [test_set.frame_labels(i) for i in range(len(test_set))]
    others_only = [~seen for seen in seen_by_self(data.scored_reader, labels, config)]
    results = score_rows(
        rows,
        config,
        test_set,
        out,
        results_dir,
        seed=seed,
        train_seconds=train_seconds,
        log=say,
        progress=progress,
        others_only=others_only,
    )
    meta = {
        "command": " ".join(sys.argv),
        "target": target,
        "dataset": str(dataroot),
        "version": version,
        "dataset_fingerprint": data.fingerprint,
        # the dataset scored, where it is not the one trained on (--eval-data)
        "eval_dataset": None if data.eval_root is None else str(eval_data),
        "eval_dataset_fingerprint": data.eval_fingerprint,
        "eval_split": eval_split,
        "cache": str(frames.cache.folder),
        "scored_cache": str(frames.scored_cache.folder),
        "seed": seed,
        "train_frames": len(frames.train),
        "test_frames": len(test_set),
        "train_seconds": train_seconds,
        "jobs": at_once,
        "threads_per_job": threads,
        "network_threads": network_threads,
        # what each network was trained with and on (None: an older checkpoint)
        "network_precision": {name: r.precision for name, r in trained.items()},
        "network_machine": {name: r.machine for name, r in trained.items()},
        "network_revision": {name: r.revision for name, r in trained.items()},
        "torch": torch.__version__,
        # the code that trained (where it trained here) and scored, `v2xsim.provenance`
        "v2xsim": package_version(),
        "source_revision": source_revision(),
        "plugins": plugin_sources(plugins),
        "total_seconds": time.perf_counter() - t0,
    }
    _write_report(target, results, results_dir, config, meta, data, len(test_set), say)
    barrier(info)
    return 0


def results_title(target: str) -> str:
    """The heading of a target's results.md."""
    titles = {
        "all": "detection comparison (paper Table 1)",
        "ablation-fusion": "collaboration strategies without and with KD (paper Table 3)",
        "ablation-kd": "which layers to distil (paper Table 2)",
        "compression": "DiscoNet's message compressed, AP against bandwidth (paper Fig. 5)",
    }
    return "v2xsim benchmark: " + titles.get(target, f"{target}")


def run_bench_seeds(
    target: str,
    config_name: str,
    seeds: Sequence[int],
    out_dir: str | Path | None = None,
    overrides: Sequence[str] = (),
    log: Callable[[str], None] | None = None,
    **options,
) -> int:
    """`run_bench` once per seed into `<out>/seed-<n>` (one shared BEV cache), then the
    summary over seeds (`benchmark.seeds`) in `<out>/<target>/seeds.{json,md}`.

    A finished seed is reused like any finished network, so a killed run continues with
    `--resume` where it stopped. `options` go to `run_bench` (dataroot, jobs, resume, ...).
    """
    from benchmark.seeds import summarize_seeds, summary_markdown, write_seed_summary
    from benchmark.train import setup_distributed

    log = log or (lambda s: None)
    seeds = check_seeds(seeds)
    out = Path(out_dir) if out_dir is not None else default_out_dir(config_name, overrides)
    from benchmark.cache import dataset_fingerprint
    from v2xsim.constants import DEFAULT_DATAROOT, DEFAULT_VERSION

    folders = []
    scored = None
    for k, seed in enumerate(seeds, 1):
        log(f"seed {seed} ({k} of {len(seeds)}): {out / f'seed-{seed}'}")
        run_bench(
            target,
            config_name,
            out_dir=out / f"seed-{seed}",
            seed=seed,
            overrides=overrides,
            log=log,
            cache_root=out / "cache",
            **options,
        )
        if k == 1 and options.get("eval_data") is not None:  # checked by the first run
            version = options.get("version") or DEFAULT_VERSION
            trained = dataset_fingerprint(options.get("dataroot") or DEFAULT_DATAROOT, version)
            scored = eval_fingerprint(options.get("eval_data"), version, trained)
        split = options.get("eval_split", "test")
        folders.append(
            results_folder(out / f"seed-{seed}", target, config_name, overrides, scored, split)
        )
    if not setup_distributed().is_main:
        return 0
    summary = summarize_seeds(folders)
    json_path, md_path, png_path = write_seed_summary(
        summary, results_folder(out, target, config_name, overrides, scored, split)
    )
    log(summary_markdown(summary))
    log(f"wrote {json_path}, {md_path} and {png_path}")
    return 0


#: seeds are below this: torch would wrap -1 to 2**64 - 1, and the data order's generator
#: (seed + epoch) overflowed at 1e20 after the cache was built
SEED_LIMIT = 2**32


def check_seed(seed: int) -> int:
    """A seed in [0, SEED_LIMIT), as `--seeds` takes them; ValueError else."""
    if not 0 <= seed < SEED_LIMIT:
        raise ValueError(f"--seed {seed}: expected a whole number in [0, 2**32), e.g. 0")
    return seed


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    """Distinct seeds in [0, SEED_LIMIT), as given; ValueError naming the bad list otherwise."""
    seeds = tuple(seeds)
    if not seeds or len(set(seeds)) != len(seeds) or any(not 0 <= s < SEED_LIMIT for s in seeds):
        shown = ",".join(map(str, seeds))
        raise ValueError(
            f"--seeds {shown}: expected distinct whole numbers in [0, 2**32), e.g. 0,1,2"
        )
    return seeds


def open_dataset(dataroot: Path, version: str, flag: str = "--data"):
    """The reader of a dataset that exists and passes validation; ValueError otherwise (a
    missing folder: naming `flag`, the option that takes another)."""
    from v2xsim import V2XSim
    from v2xsim.errors import UserError

    if not Path(dataroot).is_dir():
        raise ValueError(
            f"no dataset at {dataroot}; generate one with `v2xsim generate` or pass {flag} DIR"
        )
    try:
        from v2xsim.validation import validate_dataset
    except ImportError:  # validator not available: the reader's own checks still apply
        validate_dataset = None
    try:
        if validate_dataset is not None:
            problems = validate_dataset(Path(dataroot), version, check_points=False)
            if problems:
                more = f" (and {problems.total - 1} more)" if problems.total > 1 else ""
                raise ValueError(f"dataset {dataroot} fails validation: {problems[0]}{more}")
        return V2XSim(version=version, dataroot=dataroot)
    except UserError as exc:
        raise ValueError(str(exc)) from None
