"""`v2xsim bench` orchestration: which networks a target needs, in which order, and its rows.

Targets: one registered method, `all` (paper Table 1), `ablation-fusion` (Table 3: fusion
strategies with / without KD), `ablation-kd` (Table 2: KD layer sets) and `compression` (Fig. 5:
DiscoNet's message compressed at each ratio). Every network is a
`TrainJob` with a stable run name, so its checkpoint `<out>/checkpoints/<run>.pt` is shared by
every target that needs it (`bench disconet` then `bench all` trains the teacher once).
Results go to `<out>/<target>/results.{json,md}` with the pictures beside them.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.configs import BenchConfig, EvalConfig, get_config, model_config_for
from benchmark.plugins import load_plugins
from benchmark.train import INPUT_OWN, INPUT_TEACHER, TrainJob
from models.backbone import post_collaboration_maps
from models.registry import RESERVED_NAMES
from v2xsim.files import make_output_dir

#: the targets that are not a single method (no method may take their names)
SUITES: tuple[str, ...] = RESERVED_NAMES
#: the splits `run_bench` can score (`--eval-split`); train is what it trains on
EVAL_SPLITS: tuple[str, ...] = ("test", "val")
DEFAULT_OUT_ROOT = Path("data/bench")
#: Table 3's strategies ("no" = the lower-bound network)
FUSION_STRATEGIES: tuple[str, ...] = (
    "lower-bound",
    "sum",
    "mean",
    "weighted-average",
    "max",
    "cat",
    "disconet",
)


def kd_layer_sets(collab_level: int) -> tuple[tuple[str, ...], ...]:
    """Table 2's KD layer sets: none, H, H+M1, ..., H+M1..Mk, M1..Mk, where M1..Mk are the
    decoder maps after collaboration (k = 4 with the paper's message level, 3 on `cpu`)."""
    decoded = [name for name in post_collaboration_maps(collab_level) if name != "H"]
    sets = [(), ("H",)]
    sets += [("H", *decoded[:n]) for n in range(1, len(decoded) + 1)]
    return (*sets, tuple(decoded))


#: methods scored with another method's trained weights (same architecture, other inference)
SHARED_WEIGHTS: dict[str, str] = {
    "who2com": "when2com",
    "who2com-pose-aware": "when2com-pose-aware",
}


@dataclass(frozen=True)
class Row:
    """One results row: a network's weights, run as `method`, optionally late-fused."""

    key: str  #: unique in a table, e.g. "disconet-r16", "upper-bound+late"
    label: str  #: as printed, e.g. "DiscoNet(16)"
    method: str  #: registry name of the network built for inference (and bandwidth)
    job: TrainJob  #: whose trained weights it loads
    late: bool = False


class JobFactory:
    """The `TrainJob`s of one config + dataset, with stable run names."""

    def __init__(self, config: BenchConfig, data_fingerprint: str) -> None:
        self.config = config
        self.data = data_fingerprint
        self.model_config = model_config_for(config)

    def _job(self, run_name: str, method: str, **kw) -> TrainJob:
        from models.registry import METHODS

        spec = METHODS[method]
        grid = INPUT_TEACHER if spec.input_view == "holistic" else INPUT_OWN
        mc = kw.pop("model_config", self.model_config)
        return TrainJob(run_name, method, mc, input_grid=grid, data_fingerprint=self.data, **kw)

    def teacher(self) -> TrainJob:
        return self._job("upper-bound", "upper-bound")

    def plain(self, method: str) -> TrainJob:
        """The default network of a method (DiscoNet: with KD from the teacher)."""
        from models.registry import METHODS

        method = SHARED_WEIGHTS.get(method, method)
        if method == "upper-bound":
            return self.teacher()
        if METHODS[method].uses_kd_default:
            return self.with_kd(method, self.config.train.kd_layers, run_name=method)
        return self._job(method, method)

    def with_kd(
        self, method: str, layers: tuple[str, ...], run_name: str | None = None
    ) -> TrainJob:
        if not layers:
            return self._job(run_name or f"{method}-nokd", method)
        name = run_name or f"{method}-kd"
        return self._job(name, method, teacher=self.teacher(), kd_layers=tuple(layers))

    def compressed(self, method: str, ratio: int) -> TrainJob:
        mc = dataclasses.replace(self.model_config, compression_ratio=ratio)
        return self._job(
            f"{method}-r{ratio}",
            method,
            model_config=mc,
            teacher=self.teacher(),
            kd_layers=self.config.train.kd_layers,
        )


def compression_ratios(config: BenchConfig) -> tuple[int, ...]:
    """The message compression ratios of the `compression` suite (paper Fig. 5): every allowed
    ratio above 1 that divides the message's channels (up to 32 on `cpu`, 64 on `paper`)."""
    from models.config import COMPRESSION_RATIOS

    channels = model_config_for(config).backbone.collab_channels
    return tuple(r for r in COMPRESSION_RATIOS if r > 1 and channels % r == 0)


def _compressed_disconet(jobs: JobFactory, ratio: int) -> Row:
    """DiscoNet(r), keyed by its run name "disconet-r<r>" (what `report.compression_section`
    reads), in Table 1 and in the compression suite alike."""
    job = jobs.compressed("disconet", ratio)
    return Row(job.run_name, f"DiscoNet({ratio})", "disconet", job)


def _label(method: str) -> str:
    from models.registry import METHODS

    return METHODS[method].label


def plan_rows(target: str, jobs: JobFactory) -> list[Row]:
    """The rows of a target, in table order."""
    from models.registry import METHODS

    if target == "all":
        r16 = jobs.config.model.compression_ratio_disconet16
        return [
            Row("upper-bound", "Upper-bound", "upper-bound", jobs.teacher()),
            Row("upper-bound+late", "Upper-bound + late", "upper-bound", jobs.teacher(), late=True),
            Row(
                "when2com-pose-aware",
                "When2com*",
                "when2com-pose-aware",
                jobs.plain("when2com-pose-aware"),
            ),
            Row("when2com", "When2com", "when2com", jobs.plain("when2com")),
            Row(
                "who2com-pose-aware",
                "Who2com*",
                "who2com-pose-aware",
                jobs.plain("who2com-pose-aware"),
            ),
            Row("who2com", "Who2com", "who2com", jobs.plain("who2com")),
            Row("v2vnet", "V2VNet", "v2vnet", jobs.plain("v2vnet")),
            Row("disconet", "DiscoNet", "disconet", jobs.plain("disconet")),
            _compressed_disconet(jobs, r16),
            Row(
                "lower-bound+late",
                "Lower-bound + late",
                "lower-bound",
                jobs.plain("lower-bound"),
                late=True,
            ),
            Row("lower-bound", "Lower-bound", "lower-bound", jobs.plain("lower-bound")),
        ]
    if target == "compression":
        compressed = [_compressed_disconet(jobs, r) for r in compression_ratios(jobs.config)]
        return [
            Row("upper-bound", "Upper-bound", "upper-bound", jobs.teacher()),
            Row("v2vnet", "V2VNet", "v2vnet", jobs.plain("v2vnet")),
            Row("disconet", "DiscoNet", "disconet", jobs.plain("disconet")),
            *compressed,
            Row("lower-bound", "Lower-bound", "lower-bound", jobs.plain("lower-bound")),
        ]
    if target == "ablation-fusion":
        rows = []
        for kd in (False, True):
            for m in FUSION_STRATEGIES:
                if kd:
                    job = (
                        jobs.plain(m)
                        if m == "disconet"
                        else jobs.with_kd(m, jobs.config.train.kd_layers)
                    )
                else:
                    job = jobs.plain(m) if m == "lower-bound" else jobs.with_kd(m, ())
                name = "No fusion" if m == "lower-bound" else _label(m)
                rows.append(
                    Row(
                        f"{m}-{'kd' if kd else 'nokd'}",
                        f"{name} {'w/' if kd else 'w/o'} KD",
                        m,
                        job,
                    )
                )
        return rows
    if target == "ablation-kd":
        rows = []
        for layers in kd_layer_sets(jobs.config.model.collab_level):
            if tuple(layers) == tuple(jobs.config.train.kd_layers):
                job = jobs.plain("disconet")
            elif layers:
                job = jobs.with_kd("disconet", layers, run_name="disconet-kd-" + "+".join(layers))
            else:
                job = jobs.with_kd("disconet", ())
            label = "DiscoNet KD " + ("+".join(layers) if layers else "none")
            rows.append(Row(job.run_name if layers else "disconet-nokd", label, "disconet", job))
        return rows
    if target not in METHODS:
        allowed = ", ".join([*METHODS, *SUITES])
        raise ValueError(f"unknown method {target!r}; allowed: {allowed}")
    job = jobs.plain(target)
    rows = [Row(target, _label(target), target, job)]
    if job.teacher is not None:  # trained for it anyway: scored beside it, as in Table 1
        rows.insert(0, Row("upper-bound", _label("upper-bound"), "upper-bound", job.teacher))
    if target in ("lower-bound", "upper-bound"):
        rows.append(
            Row(f"{target}+late", f"{_label(target)} + late", target, jobs.plain(target), late=True)
        )
    return rows


def training_order(rows: list[Row]) -> list[TrainJob]:
    """Distinct jobs of the rows, each teacher before its students."""
    order: list[TrainJob] = []
    seen: set[str] = set()

    def add(job: TrainJob) -> None:
        if job.teacher is not None:
            add(job.teacher)
        if job.run_name not in seen:
            seen.add(job.run_name)
            order.append(job)

    for r in rows:
        add(r.job)
    return order


def _describe_budget(
    config: BenchConfig, train_frames: int, test_frames: int, scored_on: str = "test frames"
) -> str:
    tc = config.train
    steps_full = int(np.ceil(train_frames / tc.batch_frames))
    steps = steps_full if tc.steps_per_epoch is None else min(steps_full, tc.steps_per_epoch)
    warmup = f" (ramped over {tc.kd_warmup_epochs} epochs)" if tc.kd_warmup_epochs else ""
    if tc.kd_car_weight != 1.0:
        warmup += f", car cells weighing {tc.kd_car_weight:g}x"
    return (
        f"training budget per network: {tc.epochs} epochs x {steps} steps x {tc.batch_frames} frames "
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
    if config.fingerprint() != plain.fingerprint() or (
        config.for_float32_fallback().fingerprint() != plain.for_float32_fallback().fingerprint()
    ):
        return DEFAULT_OUT_ROOT / f"{config.name}-{config.fingerprint()[:8]}"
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
    from models.registry import METHODS, overridden_settings

    log = log or (lambda s: None)
    check_seed(seed)
    config = get_config(config_name, overrides)
    added = load_plugins(plugins)
    if target not in METHODS and target not in SUITES:
        raise ValueError(f"unknown method {target!r}; allowed: {', '.join([*METHODS, *SUITES])}")

    import torch

    from benchmark.cache import CACHED_SPLITS, anchors_khw5, build_cache, dataset_fingerprint
    from benchmark.data import FrameDataset
    from benchmark.hardware import FLOAT32_CHANNELS_LAST, describe_precision, training_precision
    from benchmark.scheduler import (
        check_jobs,
        default_jobs,
        effective_jobs,
        threads_per_job,
        train_all,
    )
    from benchmark.train import checkpoint_path, load_checkpoint, setup_distributed
    from v2xsim.constants import DEFAULT_DATAROOT, DEFAULT_VERSION

    dataroot = Path(dataroot) if dataroot is not None else DEFAULT_DATAROOT
    version = version or DEFAULT_VERSION
    out = Path(out_dir) if out_dir is not None else default_out_dir(config_name, overrides)
    cache_root = Path(cache_root) if cache_root is not None else out / "cache"
    info = setup_distributed()
    at_once = default_jobs(info) if jobs is None else check_jobs(jobs)
    if at_once > 1 and info.world_size > 1:
        raise ValueError(f"--jobs {at_once}: under torchrun every process trains the same network")
    say = log if info.is_main else (lambda s: None)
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
    held_out = None
    if eval_data is not None:
        held_out = open_eval_dataset(eval_data, version, fingerprint, eval_split)
    if held_out is None and not ds.split_scenes(eval_split):
        raise ValueError(f"dataset {dataroot} has no {eval_split} scenes to score")
    if Path(out).exists() and not Path(out).is_dir():
        raise ValueError(f"--out {out} is a file; give a folder for the results")
    asked = config
    precision = training_precision(config.train.autocast_bf16, info.device)
    if precision == FLOAT32_CHANNELS_LAST:
        config = config.for_float32_fallback()  # the same budget in float32: fewer steps
    say(f"bench {target}: config {config.name!r} ({config.description})")
    if plugins:
        say(f"plugins {', '.join(plugins)}: methods {', '.join(added) or 'none new'}")
    if line := float32_schedule_line(asked, config):
        say(line)
    say(f"config {config.name}:")
    for line in config.settings_lines():
        say(line)
    layout = (
        ", channels_last" if config.train.channels_last and "channels_last" not in precision else ""
    )
    say(f"  (the train fields are what the config asks; here it trains in {precision}{layout})")
    make_output_dir(out)  # after the user's input is checked: a mistake leaves no empty folder
    jobs = JobFactory(config, fingerprint)
    rows = plan_rows(target, jobs)
    order = training_order(rows)
    for job in order:  # fail fast on a checkpoint of another config / dataset / network
        path = checkpoint_path(out, job.run_name)
        if path.is_file():
            load_checkpoint(path, config, job, seed)
    t0 = time.perf_counter()

    def cached(reader, data_fingerprint: str, splits: Sequence[str] = CACHED_SPLITS):
        """The cache, written by the main process alone while the others wait (torchrun)."""
        if info.is_main:
            built = build_cache(reader, data_fingerprint, config, cache_root, splits, progress)
        if info.world_size > 1:
            import torch.distributed as dist

            dist.barrier()
        if not info.is_main:
            built = build_cache(reader, data_fingerprint, config, cache_root, splits, False)
        return built

    cache = cached(ds, fingerprint)
    say(f"cache {cache.folder} ({time.perf_counter() - t0:.1f} s)")
    anchors = anchors_khw5(config)
    train_set = FrameDataset(
        cache, "train", config.grid, anchors, config.data.max_agents, config.data.max_train_frames
    )
    test_set = FrameDataset(
        cache, "test", config.grid, anchors, config.data.max_agents, config.data.max_test_frames
    )
    if len(train_set) == 0 or len(test_set) == 0:
        raise ValueError(
            f"dataset {dataroot} has {len(train_set)} training and {len(test_set)} test frames; "
            "the benchmark needs both (generate more scenes)"
        )
    scored_ds, scored_fp = held_out if held_out is not None else (ds, fingerprint)
    scored_on = f"{eval_split} frames" + (f" of {eval_data}" if held_out is not None else "")
    if held_out is not None or eval_split != "test":  # a cache key of its own: that split alone
        eval_cache = cached(scored_ds, scored_fp, (eval_split,))
        test_set = FrameDataset(
            eval_cache, eval_split, config.grid, anchors, config.data.max_agents
        )
    say(_describe_budget(config, len(train_set), len(test_set), scored_on))

    at_once = effective_jobs(order, config, out, at_once)
    threads = threads_per_job(at_once) if at_once > 1 else torch.get_num_threads()
    each = f"{threads} thread{'s' * (threads > 1)} each"
    how = f"{at_once} at a time, {each}" if at_once > 1 else f"in turn, {each}"
    say("networks: " + ", ".join(j.run_name for j in order) + f" ({how})")
    for job in order:
        pinned = overridden_settings(job.method, job.model_config)
        if pinned:
            say(f"  {job.run_name} ignores the config here: " + ", ".join(pinned))
    say(describe_precision(config.train.autocast_bf16, info.device))

    def report(job, result) -> None:
        state = result.describe()
        losses = ", ".join(f"{x:.4g}" for x in result.epoch_losses)
        say(f"  {job.run_name}: {state}; epoch losses [{losses}]")

    trained = train_all(
        order,
        config,
        train_set,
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
        return 0

    eval_fp = held_out[1] if held_out is not None else None
    results_dir = results_folder(out, target, config_name, overrides, eval_fp, eval_split)
    from benchmark.visibility import seen_by_self

    frames = [test_set.frame_labels(i) for i in range(len(test_set))]
    others_only = [~seen for seen in seen_by_self(scored_ds, frames, config)]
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
        "dataset_fingerprint": fingerprint,
        # the dataset scored, where it is not the one trained on (--eval-data)
        "eval_dataset": None if held_out is None else str(eval_data),
        "eval_dataset_fingerprint": eval_fp,
        "eval_split": eval_split,
        "cache": str(cache.folder),
        "seed": seed,
        "train_frames": len(train_set),
        "test_frames": len(test_set),
        "train_seconds": train_seconds,
        "jobs": at_once,
        "threads_per_job": threads,
        "network_threads": network_threads,
        # what each network was trained with and on (None: an older checkpoint)
        "network_precision": {name: r.precision for name, r in trained.items()},
        "network_machine": {name: r.machine for name, r in trained.items()},
        "torch": torch.__version__,
        "total_seconds": time.perf_counter() - t0,
    }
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
    if held_out is not None:
        scored_line = (
            f"Scored on the {len(test_set)} {eval_split} frames of `{eval_data}` (`--eval-data`, "
            f"dataset {eval_fp}); the networks trained on `{dataroot}` ({fingerprint})."
        )
    elif eval_split != "test":
        scored_line = f"Scored on the {len(test_set)} {eval_split} frames, not on test."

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
    json_path, md_path = write_seed_summary(
        summary, results_folder(out, target, config_name, overrides, scored, split)
    )
    log(summary_markdown(summary))
    log(f"wrote {json_path} and {md_path}")
    return 0


def check_seed(seed: int) -> int:
    """A seed >= 0, as `--seeds` takes them (torch would wrap -1 to 2**64 - 1); ValueError else."""
    if not seed >= 0:
        raise ValueError(f"--seed {seed}: expected a whole number >= 0, e.g. 0")
    return seed


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    """Distinct non-negative seeds, as given; ValueError naming the bad list otherwise."""
    seeds = tuple(seeds)
    if not seeds or len(set(seeds)) != len(seeds) or any(s < 0 for s in seeds):
        shown = ",".join(map(str, seeds))
        raise ValueError(f"--seeds {shown}: expected distinct whole numbers >= 0, e.g. 0,1,2")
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


def load_row_network(row: Row, config: BenchConfig, out: Path, epoch: int | None = None):
    """The network `row.method` with the trained weights of `row.job` (eval mode, CPU), or its
    weights after `epoch` (a `--keep-epochs` snapshot); ValueError when the checkpoint is
    missing or was trained with another config."""
    from benchmark.train import load_trained

    return load_trained(out, config, row.job, method=row.method, epoch=epoch)


def predict_row(
    model, row: Row, dataset, config: BenchConfig, eval_config: EvalConfig | None = None, **options
) -> list:
    """`inference.predict` of a row's network as a bench run scores it: the row's input grid,
    the config's post-processing (`eval_config`, default `config.eval`) and batch size.
    `options` go to `predict` (device, progress, ...)."""
    from benchmark.inference import predict

    ec = eval_config or config.eval
    return predict(
        model,
        dataset,
        row.job.input_grid,
        ec.score_threshold,
        ec.nms_iou,
        batch_frames=config.train.batch_frames,
        merge_iou=ec.merge_iou,
        **options,
    )


def _showcase_frame(test_set, limit: int = 50) -> int:
    """Index of the early test frame whose first agent has the most ground-truth boxes."""
    best, best_n = 0, -1
    for i in range(min(limit, len(test_set))):
        n = len(test_set.frame_labels(i).boxes_of(0))
        if n > best_n:
            best, best_n = i, n
    return best


def score_rows(
    rows: list[Row],
    config: BenchConfig,
    test_set,
    out: Path,
    results_dir: Path,
    seed: int = 0,
    train_seconds: dict[str, float] | None = None,
    log: Callable[[str], None] | None = None,
    progress: bool = True,
    others_only: list[np.ndarray] | None = None,
) -> list:
    """A `MethodResult` per row (AP pooled over every agent of every test frame) + pictures.

    With `others_only` (per entry, the ground truth only other agents see) each row also gets
    the AP on those cars alone (`extra["ap_others_only"]`), where collaboration has to pay.
    """
    import torch

    from benchmark.bev import unpack_dense
    from benchmark.detections_file import detections_path, write_detections
    from benchmark.inference import entry_keys, score
    from benchmark.plots import (
        plot_ap_vs_bandwidth,
        plot_edge_weights,
        plot_kd_gain,
        render_bev_detections,
    )
    from benchmark.report import MethodResult, kd_pairs, others_only_ap
    from models.bandwidth import message_bytes_per_frame
    from models.registry import METHODS

    log = log or (lambda s: None)
    ec = config.eval
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    points = [test_set.frame_labels(i).num_points for i in range(len(test_set))]
    mean_points = float(np.mean(np.concatenate(points))) if points else 0.0
    preds_by_net: dict[tuple[str, str], list] = {}
    keys_by_net: dict[tuple[str, str], list[tuple[str, int]]] = {}  # rows of a network share them
    results = []
    showcase = _showcase_frame(test_set)
    results_dir.mkdir(parents=True, exist_ok=True)
    for row in rows:
        key = (row.job.run_name, row.method)
        if key not in preds_by_net:
            model = load_row_network(row, config, out)
            preds_by_net[key] = predict_row(
                model,
                row,
                test_set,
                config,
                device=device,
                keep_edge_weights=showcase + 1,  # the pictures show that frame's weights
                progress=progress,
                desc=f"scoring {row.key}",
            )
            keys_by_net[key] = entry_keys(preds_by_net[key], test_set)
        preds = preds_by_net[key]
        s = score(preds, test_set, tuple(ec.iou_thresholds), row.late, ec.nms_iou, others_only)
        write_detections(
            detections_path(results_dir, row.key),
            row=row.key,
            label=row.label,
            keys=keys_by_net[key],
            detections=s.detections,
            ground_truths=s.ground_truths,
            others_only=others_only,
            meta={"seed": seed, "network": row.job.describe(), "config": config.name},
        )
        spec = METHODS[row.method]
        mc = row.job.model_config
        # early fusion sends points; "+ late" adds its boxes on top (upper-bound + late sends
        # both: the points for the holistic grid, then the boxes for the global NMS)
        if spec.collaboration == "early":
            nbytes = message_bytes_per_frame(
                row.method, config=mc, num_points=int(round(mean_points))
            )
        elif not row.late:
            nbytes = message_bytes_per_frame(row.method, config=mc)
        else:
            nbytes = 0
        if row.late:
            nbytes += message_bytes_per_frame(
                row.method, config=mc, late=True, num_boxes=int(round(s.boxes_sent_per_agent))
            )
        result = MethodResult(
            method=row.method,
            label=row.label,
            early=spec.collaboration == "early",
            intermediate=spec.collaboration == "intermediate",
            late=row.late,
            ap_50=float(s.ap.get(0.5, float("nan"))),
            ap_70=float(s.ap.get(0.7, float("nan"))),
            bytes_per_frame=int(nbytes),
            extra={
                "row": row.key,
                "network": row.job.describe(),
                "seed": seed,
                "entries": s.entries,
                "mean_boxes_per_agent": s.boxes_sent_per_agent,
                "train_seconds": (train_seconds or {}).get(row.job.run_name),
                "ap": {str(k): v for k, v in s.ap.items()},
            },
        )
        hidden = ""
        if "ap_others_only" in s.extra:
            result.extra["ap_others_only"] = {
                str(k): v for k, v in s.extra["ap_others_only"].items()
            }
            result.extra["others_only_cars"] = s.extra["others_only_cars"]
            hidden = (
                f"others only {100 * others_only_ap(result, 0.5):.1f} / "
                f"{100 * others_only_ap(result, 0.7):.1f}, "
            )
        results.append(result)
        log(
            f"  {row.label}: AP@0.5 {100 * result.ap_50:.1f}, AP@0.7 {100 * result.ap_70:.1f}, "
            f"{hidden}{nbytes} B/frame"
        )
        if not row.late and len(preds) > showcase:
            p = preds[showcase]
            on_teacher = row.job.input_grid == "teacher"
            frame = test_set.cached_frame(p.dataset_index, teacher=on_teacher)
            packed = frame.teacher_packed if on_teacher else frame.occupancy_packed
            render_bev_detections(
                results_dir / f"bev_{row.key}.png",
                gt_boxes=frame.boxes_of(0),
                pred_boxes=p.boxes[0],
                pred_scores=p.scores[0],
                occupancy=unpack_dense(packed[:1], config.grid)[0],
                extent_m=config.grid.x_half_range_m,
                title=f"{row.label}: test frame {p.dataset_index}, agent {int(frame.agent_indices[0])}",
            )
            if p.edge_weights is not None:
                plot_edge_weights(
                    results_dir / f"edge_weights_{row.key}.png",
                    p.edge_weights[0],
                    agent_labels=[str(int(k)) for k in frame.agent_indices],
                    ego_label=str(int(frame.agent_indices[0])),
                    extent_m=config.grid.x_half_range_m,
                    title=f"{row.label}: W_(j->i) of agent {int(frame.agent_indices[0])}, test frame {p.dataset_index}",
                )
    plot_ap_vs_bandwidth(results, results_dir / "ap_vs_bandwidth.png")
    if kd_pairs(results):  # Table 3: the strategies send the same bytes; bars tell them apart
        plot_kd_gain(results, results_dir / "kd_gain.png")
    return results
