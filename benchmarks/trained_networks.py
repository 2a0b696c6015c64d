"""A library module of the other benchmarks/ scripts, not a script itself.

Shared by the scripts that score trained networks (select_on_val.py, bootstrap_ap.py, ...): the
ROW@RUN_DIR arguments, the dataset they name, and each argument's row (a row key of Table 1, of
an ablation suite, e.g. `sum-kd`, or a method `v2xsim bench` trains alone, e.g.
`v2vnet-zero-state`).

A network trained as a variant (`v2xsim bench ... --set train.kd_layers=()`) is named with its
training settings after further `@`s: `disconet@runs/nokd@train.kd_layers=()`. Only `train` and
`model` settings, and the training frames (`TRAINING_DATA_SETTINGS`), may differ between the
networks of one call: every network is scored with the same data, grid and post-processing (the
first network's config)."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import script_args  # noqa: F401  (first: it unsets an empty OMP_NUM_THREADS before torch loads)

from benchmark.command import add_set_argument
from benchmark.configs import BenchConfig, get_config, with_overrides
from benchmark.plan import SUITES, JobFactory, Row, plan_rows
from benchmark.plugins import add_plugin_argument, load_plugins
from benchmark.report import signed_points
from benchmark.runner import open_dataset
from benchmark.visibility import GROUND_CLEARANCE_M


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "networks", nargs="+", help="ROW@RUN_DIR[@SECTION.FIELD=VALUE...] (train/model only)"
    )
    parser.add_argument("--config", default="cpu")
    add_set_argument(
        parser,
        "change the config for every network, as `v2xsim bench --set` does (e.g. "
        "eval.merge_iou=None: the post-processing of a bench variant); repeatable",
    )
    parser.add_argument(
        "--data", type=Path, default=Path("data/v2xsim"), help="the dataset the networks trained on"
    )
    parser.add_argument("--version", default="v1.0-trainval")
    add_plugin_argument(parser, "a ROW may then be one of them, as in `v2xsim bench --plugin`")
    parser.add_argument(
        "--eval-data",
        type=Path,
        default=None,
        metavar="DIR",
        help="score on this dataset's frames instead, e.g. new scenes of the same town from "
        "`v2xsim generate --first-scene 100 --split test`: every frame_stride-th key frame of "
        "its test scenes, max_test_frames not applied; the networks are still checked against "
        "--data",
    )


def add_val_arguments(parser: argparse.ArgumentParser) -> None:
    """`--val-frame-stride` for the scripts that score val (`Networks.val_set`)."""
    parser.add_argument(
        "--val-frame-stride",
        default=None,
        metavar="N",
        help="score every N-th key frame of the val scenes (default: the config's frame_stride, "
        "5 on cpu = 180 frames; 1 = all 900); the networks are the same whatever N",
    )


def _val_frame_stride(text: str) -> int:
    """The --val-frame-stride value; SystemExit with one line unless a whole number >= 1."""
    value = int(text) if text.strip().isdigit() else 0
    if value < 1:
        raise SystemExit(f"--val-frame-stride {text!r}: must be a whole number >= 1")
    return value


@dataclass(frozen=True)
class Networks:
    config: BenchConfig
    dataset: object  #: the opened v2xsim reader of the dataset scored
    fingerprint: str  #: of the dataset scored
    rows: list[tuple[Row, Path]]  #: (row, the run folder holding its checkpoint)
    configs: list[BenchConfig]  #: each network's training config (`config` + its overrides)
    #: the dataset scored when it is not the one the networks trained on (--eval-data), else None
    held_out: Path | None = None

    def networks(self) -> list[tuple[Row, Path, BenchConfig]]:
        """(row, run folder, the config it was trained with) of every network, in order."""
        return [(row, run, c) for (row, run), c in zip(self.rows, self.configs, strict=True)]

    def val_set(self):
        """The VAL frames (never scored by `v2xsim bench`; every `data.stride("val")`-th key
        frame), cached under the first run's `val-cache` (built if missing, with a progress
        bar)."""
        return self._frames("val", "val-cache", splits=("val",), progress=True)

    def train_set(self, max_frames: int | None = None):
        """`max_frames` evenly spread of the TRAIN frames the first network trained on (its
        config's `data.max_train_frames` of the cached ones; every network of a call trained on
        them, or on a superset), from the first run's cache. They were spread over every cached
        train frame, most of which a `max_train_frames` training never saw (session 63)."""
        from benchmark.data import spread_subset

        if self.held_out is not None:
            raise SystemExit(
                f"--eval-data {self.held_out}: its train frames are not the ones "
                "the networks trained on; leave --eval-data out"
            )
        trained = self.configs[0].data.max_train_frames
        frames = self._frames("train", "cache", trained, progress=True)
        frames.frame_ids = frames.frame_ids[spread_subset(len(frames.frame_ids), max_frames)]
        return frames

    def test_set(self):
        """The TEST frames `v2xsim bench` scores, from the first run's cache (built if missing);
        with `held_out`, every `frame_stride`-th key frame of that dataset's test scenes, not
        capped by `max_test_frames` (its size is the scenes generated), cached alone under their
        own key."""
        if self.held_out is not None:
            return self._frames("test", "cache", None, splits=("test",), progress=True)
        return self._frames("test", "cache", self.config.data.max_test_frames, progress=False)

    def _frames(self, split: str, folder: str, max_frames: int | None = None, **cache_options):
        from benchmark.cache import anchors_khw5, build_cache
        from benchmark.data import FrameDataset

        c = self.config
        cache_dir = self.rows[0][1] / folder
        if not self.dataset.split_scenes(split):
            where = self.held_out or "the dataset"
            raise SystemExit(f"{where}: its {split} split has no scenes")
        cache = build_cache(self.dataset, self.fingerprint, c, cache_dir, **cache_options)
        return FrameDataset(cache, split, c.grid, anchors_khw5(c), c.data.max_agents, max_frames)


def describe_val(val, config: BenchConfig) -> str:
    """ "val: 180 frames (every 5th key frame)", the line the val scripts print first."""
    n = config.data.stride("val")
    every = "every" if n == 1 else f"every {n}{_ordinal_suffix(n)}"
    return f"val: {len(val)} frames ({every} key frame)"


def _ordinal_suffix(n: int) -> str:
    if n % 100 in (11, 12, 13):
        return "th"
    return {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")


def _rows_by_key(config: BenchConfig, fingerprint: str) -> dict[str, Row]:
    """Every row of Table 1, then the ablation suites' other rows (e.g. sum-kd, disconet-nokd),
    then the row of each registered method that no suite has (`v2xsim bench METHOD`'s, e.g.
    v2vnet-zero-state)."""
    from models.registry import METHODS

    rows: dict[str, Row] = {}
    jobs = JobFactory(config, fingerprint)
    for target in (*SUITES, *METHODS):
        for row in plan_rows(target, jobs):
            rows.setdefault(row.key, row)
    return rows


#: data settings that choose only the frames a network trains on (not the frames it is scored on)
TRAINING_DATA_SETTINGS = ("data.train_frame_stride", "data.max_train_frames")


def _trains_only(assignment: str) -> bool:
    """Whether a SECTION.FIELD=VALUE changes only how a network trained, not how it is scored."""
    key = assignment.partition("=")[0].strip()
    return key.partition(".")[0] in ("train", "model") or key in TRAINING_DATA_SETTINGS


def parse_network(
    spec: str, config: BenchConfig, fingerprint: str
) -> tuple[Row, Path, BenchConfig]:
    """(row, run folder, training config) of one ROW@RUN_DIR[@SECTION.FIELD=VALUE...].

    SystemExit with a one-line message on an unknown row, a missing run folder part, a scoring
    setting (only train.*, model.* and the training frames may differ) or a bad assignment.
    """
    keys = list(_rows_by_key(config, fingerprint))
    key, at, rest = spec.partition("@")
    run, *overrides = rest.split("@")
    if not at or not run or key not in keys:
        raise SystemExit(
            f"bad network {spec!r}: expected ROW@RUN_DIR, ROW one of {', '.join(keys)}"
        )
    bad = [o for o in overrides if not _trains_only(o)]
    if bad:
        raise SystemExit(
            f"bad network {spec!r}: {bad[0]!r} changes how it is scored; only train.*, "
            f"model.* and {', '.join(TRAINING_DATA_SETTINGS)} may differ between networks"
        )
    try:
        trained_with = with_overrides(config, overrides)
    except ValueError as exc:
        raise SystemExit(f"bad network {spec!r}: {exc}") from None
    row = _rows_by_key(trained_with, fingerprint)[key]
    if overrides:  # told apart from the plain network in every printout
        row = dataclasses.replace(row, label=f"{row.label} [{', '.join(overrides)}]")
    return row, Path(run), trained_with


def load_network(row: Row, run: Path, trained_with: BenchConfig, epoch: int | None = None):
    """The trained network of `row` from `run` (eval mode, CPU), or its weights after `epoch`
    (a `--keep-epochs` snapshot), checked against `trained_with`; SystemExit with one line when
    it is missing or was trained otherwise (name a variant with its settings:
    ROW@RUN_DIR@train.FIELD=VALUE)."""
    from benchmark.scoring import load_row_network

    try:
        return load_row_network(row, trained_with, run, epoch)
    except ValueError as exc:
        fallback = trained_with.for_float32_fallback()  # trained where the CPU had no bf16?
        if fallback.fingerprint() != trained_with.fingerprint():
            try:
                return load_row_network(row, fallback, run, epoch)
            except ValueError:
                pass
        raise SystemExit(f"{row.key}@{run}: {exc}") from None


def shared_config(name: str, overrides: Sequence[str] = ()) -> BenchConfig:
    """The config every network is scored (and, unless it names its own, trained) with: `name`
    with the `--set` assignments; SystemExit with one line on a bad one."""
    try:
        return get_config(name, overrides)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None


def resolve(args: argparse.Namespace) -> Networks:
    """The config, dataset and (row, run folder) of every ROW@RUN_DIR; SystemExit on a bad one."""
    from benchmark.cache import dataset_fingerprint

    try:
        load_plugins(getattr(args, "plugins", []))
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    config = shared_config(args.config, getattr(args, "overrides", []))
    if getattr(args, "val_frame_stride", None) is not None:  # scoring only: no network changes
        stride = _val_frame_stride(args.val_frame_stride)
        data = dataclasses.replace(config.data, val_frame_stride=stride)
        config = dataclasses.replace(config, data=data)
    try:  # of the training dataset; a missing one was a traceback here (session 63)
        fingerprint = dataset_fingerprint(args.data, args.version)
    except ValueError as exc:
        raise SystemExit(f"--data {args.data}: {exc}") from None
    parsed = [parse_network(spec, config, fingerprint) for spec in args.networks]
    rows = [(row, run) for row, run, _ in parsed]
    configs = [trained_with for _, _, trained_with in parsed]
    held_out = getattr(args, "eval_data", None)
    if held_out is not None and Path(held_out).resolve() == Path(args.data).resolve():
        held_out = None  # the training dataset itself: nothing held out
    scored = held_out or args.data
    try:
        if held_out is not None:
            fingerprint = dataset_fingerprint(held_out, args.version)
        dataset = open_dataset(scored, args.version)
    except ValueError as exc:
        raise SystemExit(f"--eval-data {held_out}: {exc}" if held_out else str(exc)) from None
    return Networks(config, dataset, fingerprint, rows, configs, held_out)


def network_names(networks: list[tuple[Row, Path, BenchConfig]]) -> list[str]:
    """Each network's label, with its run folder where another network has the same label
    (the same row of two runs: two seeds, say)."""
    labels = [row.label for row, _, _ in networks]
    return [
        label if labels.count(label) == 1 else f"{label} @ {run}"
        for label, (_, run, _) in zip(labels, networks, strict=True)
    ]


def describe_frames(frames, split: str, nets: Networks) -> str:
    """ "test: 220 frames" or, with --eval-data, "test of data/held-out: 880 frames"."""
    where = f" of {nets.held_out}" if nets.held_out is not None else ""
    return f"{split}{where}: {len(frames)} frames"


SUBSETS = ("all", "seen by self", "others only")


def visibility_subsets(
    nets: Networks, test, min_points: int = 1, ground_clearance_m: float = GROUND_CLEARANCE_M
) -> dict[str, list]:
    """{subset: one bool mask per test entry} for SUBSETS: every car, the cars the agent's own
    points hit (`benchmark.visibility.seen_by_self`), and the cars only its partners' points hit."""
    import numpy as np

    from benchmark.visibility import seen_by_self

    frames = [test.frame_labels(i) for i in range(len(test))]
    seen = seen_by_self(nets.dataset, frames, nets.config, min_points, ground_clearance_m)
    return {
        "all": [np.ones_like(m) for m in seen],
        "seen by self": seen,
        "others only": [~m for m in seen],
    }


def ap_percent(model, row: Row, frames, config: BenchConfig, post=None) -> tuple[float, ...]:
    """AP (%) at each of `config.eval.iou_thresholds` of `row`'s network on `frames`, predicted
    and scored as `v2xsim bench` scores test (`post`: other post-processing than config.eval)."""
    from benchmark.inference import score
    from benchmark.scoring import predict_row

    ec = config.eval
    preds = predict_row(model, row, frames, config, post, progress=False)
    s = score(preds, frames, tuple(ec.iou_thresholds), row.late, ec.nms_iou)
    return tuple(100 * s.ap[t] for t in ec.iou_thresholds)


def score_by_subset(model, row: Row, nets: Networks, test, masks: dict[str, list]):
    """Predict `row`'s network on `test` as bench does and score it on every subset of `masks`:
    (the test frame of each detection entry, for the bootstrap; {(subset, IoU threshold):
    (DetectionMatches, PrecisionRecall)} from `benchmark.evaluate.subset_matches`)."""
    import numpy as np

    from benchmark.evaluate import subset_matches
    from benchmark.inference import entries
    from benchmark.scoring import predict_row

    ec = nets.config.eval
    preds = predict_row(model, row, test, nets.config, progress=False)
    dets, gts = entries(preds, test, row.late, ec.nms_iou)
    entry_frame = np.concatenate([np.full(len(p.boxes), p.dataset_index) for p in preds])
    scored = {
        (subset, t): result
        for subset, subset_masks in masks.items()
        for t, result in subset_matches(dets, gts, subset_masks, ec.iou_thresholds).items()
    }
    return entry_frame, scored


def difference_lines(names: list[str], boot: dict, every_pair: bool = False) -> list[str]:
    """One line per neighbouring pair of `names` (`every_pair`: per pair, each name against
    every later one): AP(a) - AP(b), its 95 % interval and how often a is ahead, at each IoU
    threshold; `boot` is {threshold: [BootstrapAP per name]}."""
    from itertools import combinations

    from benchmark.significance import difference_summary

    n = len(names)
    pairs = combinations(range(n), 2) if every_pair else [(k, k + 1) for k in range(n - 1)]
    lines = []
    for k, j in pairs:
        cells = []
        for t, per_name in boot.items():
            d = difference_summary(per_name[k], per_name[j])
            cells.append(
                f"AP@{t}: {signed_points(d['difference'], scale=100)} [{signed_points(d['low'], scale=100)}, "
                f"{signed_points(d['high'], scale=100)}], ahead in {100 * d['fraction_a_better']:.1f} %"
            )
        lines.append(f"{names[k]} - {names[j]}: " + "   ".join(cells))
    return lines
