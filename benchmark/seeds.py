"""Several training seeds of one target: each row's mean and spread, and the paper's ordering
seed by seed.

On the `cpu` benchmark one seed moves a network by about as much as neighbouring methods
differ (docs/results.md), so "DiscoNet beats V2VNet" is a claim about several seeds, not one
table. This module reads the `results.json` of runs that differ only in `--seed` (same
table, config and dataset; `v2xsim bench --seeds` makes them, `v2xsim seeds` summarises any
set on disk, a seed trained one `bench METHOD` at a time included) and reports, per row, the
mean, sample standard deviation and range over seeds, and, per link of the paper's chain
(upper-bound >= DiscoNet >= V2VNet >= When2com* >= lower-bound), the difference on each
seed, its mean, a 95 % t-interval of that mean over seeds, and on how many seeds it holds;
and the same for any pair of rows asked for (`--compare disconet,v2vnet`: your method against
DiscoNet, DiscoNet(16) against V2VNet).
The interval answers "is the mean gap over seeds above zero, not only these seeds'?" (one new
seed can still fall below it; the test-set bootstrap of `benchmark.significance` answers it
for new test frames).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from benchmark.configs import settings_as_trained
from benchmark.report import (
    PAPER_CHAIN,
    RESULTS_JSON,
    MethodResult,
    json_safe,
    others_only_ap,
    read_results_document,
    row_key,
    signed_points,
    write_text_atomic,
)
from v2xsim.files import make_output_dir

SEEDS_JSON = "seeds.json"
SEEDS_MD = "seeds.md"
SEEDS_PNG = "ap_vs_bandwidth.png"
SEEDS_FORMAT = "v2xsim-bench-seeds/1"
THRESHOLDS: tuple[str, ...] = ("ap_50", "ap_70")
#: AP on the cars only other agents see (results.json rows' `extra["ap_others_only"]`)
OTHERS_ONLY: tuple[str, ...] = ("ap_50_others_only", "ap_70_others_only")
SEED_INTERVAL_LEVEL = 0.95


@dataclass(frozen=True)
class RowOverSeeds:
    """One results row on every seed (AP as fractions, in the order of `SeedSummary.seeds`)."""

    key: str
    label: str
    bytes_per_frame: int  #: the mean over runs (late fusion's varies with the boxes sent)
    ap_50: tuple[float, ...]
    ap_70: tuple[float, ...]
    ap_50_others_only: tuple[float, ...] = ()  #: NaN on a run scored without the split
    ap_70_others_only: tuple[float, ...] = ()

    def mean(self, threshold: str) -> float:
        return float(np.mean(getattr(self, threshold)))

    def std(self, threshold: str) -> float:
        """Sample standard deviation (ddof 1); NaN for a single seed."""
        values = getattr(self, threshold)
        return float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")


@dataclass(frozen=True)
class ChainLink:
    """`upper` >= `lower` on each seed? The per-seed differences upper - lower (fractions).
    A link of the paper's chain, or a pair of rows asked for (`SeedSummary.comparisons`)."""

    upper: str
    lower: str
    upper_label: str
    lower_label: str
    ap_50: tuple[float, ...]
    ap_70: tuple[float, ...]
    ap_50_others_only: tuple[float, ...] = ()
    ap_70_others_only: tuple[float, ...] = ()

    def holds(self, threshold: str) -> int:
        """On how many seeds upper >= lower."""
        return int(sum(d >= 0 for d in getattr(self, threshold)))

    def interval(self, threshold: str, level: float = SEED_INTERVAL_LEVEL) -> tuple[float, float]:
        """Student-t interval of the mean difference over seeds: mean ± t(n-1) sd / sqrt(n).

        Treats each seed as one independent draw of the gap; (NaN, NaN) for fewer than two.
        """
        diffs = np.asarray(getattr(self, threshold), dtype=float)
        if diffs.size < 2 or not np.all(np.isfinite(diffs)):
            return float("nan"), float("nan")
        mean = float(diffs.mean())
        half = float(stats.t.ppf(0.5 + level / 2, diffs.size - 1)) * float(
            diffs.std(ddof=1) / math.sqrt(diffs.size)
        )
        return mean - half, mean + half


@dataclass(frozen=True)
class SeedSummary:
    target: str
    config_name: str
    seeds: tuple[int, ...]
    sources: tuple[str, ...]  #: the results.json of each seed
    rows: tuple[RowOverSeeds, ...]
    chain: tuple[ChainLink, ...]
    comparisons: tuple[ChainLink, ...] = ()  #: the pairs of `summarize_seeds(compare=...)`
    #: the runs whose scored frames hold no car that only other agents see (their others-only
    #: AP is n/a: the split was scored, but empty); seeds.md's wording only, not in seeds.json
    empty_split: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Run:
    """One seed's results: a `results.json`, or a folder of one `bench METHOD` run per method."""

    path: Path  #: the results.json, or the seed's folder
    doc: dict  #: its document (for a folder: the first method's, with the others' meta merged)
    rows: dict  #: row key -> MethodResult
    table: str  #: which table the rows are rows of (`_table`)


def _table(target: object) -> str:
    """Table 1's rows come from `bench all` or from one `bench METHOD` per method (the same
    networks, trained alike); the ablation suites' rows are rows of their own tables."""
    from benchmark.command import SUITES

    return str(target) if target in SUITES else "all"


def _read_one(path: Path) -> _Run:
    """A results.json (or the folder holding it); read_results_document's one-line errors."""
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_JSON
    doc, results = read_results_document(p)
    rows = {row_key(r): r for r in results}
    return _Run(p, doc, rows, _table(doc.get("meta", {}).get("target")))


def _same_ap(a: MethodResult, b: MethodResult) -> bool:
    return all(
        x == y or (math.isnan(x) and math.isnan(y))
        for x, y in ((a.ap_50, b.ap_50), (a.ap_70, b.ap_70))
    )


def _merge_methods(folder: Path, parts: list[Path]) -> _Run:
    """One seed trained as one `v2xsim bench METHOD --out FOLDER` per method: their rows as one
    table. Every part must be the same seed and thread count, config and dataset;
    a row in two parts (e.g. `all/` beside the methods) must have the same AP in both."""
    runs = [_read_one(p) for p in parts]
    first = runs[0]
    seed0, how0, _ = _draw(first.doc)
    rows: dict = {}
    where: dict = {}
    for run in runs:
        seed, how, _ = _draw(run.doc)
        what = _mismatch(run, first) or (
            "seed" if seed != seed0 else "thread count" if how != how0 else None
        )
        if what:
            raise ValueError(
                f"{run.path} has another {what} than {first.path}; a seed's folder must hold "
                "one draw of one config scored on one split; pass the results folders you mean"
            )
        for key, row in run.rows.items():
            if key in rows and not _same_ap(rows[key], row):
                raise ValueError(
                    f"row {key!r} differs between {where[key]} and {run.path}; pass the "
                    "results.json you mean"
                )
            rows.setdefault(key, row)
            where.setdefault(key, run.path)
    targets = list(dict.fromkeys(str(r.doc.get("meta", {}).get("target")) for r in runs))
    precisions: dict = {}
    for run in runs:
        precisions.update(run.doc.get("meta", {}).get("network_precision") or {})
    doc = {
        **first.doc,
        "meta": {
            **first.doc.get("meta", {}),
            "target": "+".join(targets),
            "network_precision": precisions,
        },
    }
    return _Run(folder, doc, rows, first.table)


def _scored(run: _Run) -> tuple[str, object]:
    """The split and the dataset (its fingerprint; None: the training dataset's) a run scored;
    results from before `--eval-split` / `--eval-data` scored the training dataset's test split."""
    meta = run.doc.get("meta", {})
    return str(meta.get("eval_split") or "test"), meta.get("eval_dataset_fingerprint")


def _mismatch(run: _Run, first: _Run) -> str | None:
    """What `run` does not share with `first` among what every run of a summary must share:
    its table ("target"), config, dataset and what it scored; None when it fits."""
    for what, value, expected in (
        ("split scored (--eval-split)", _scored(run)[0], _scored(first)[0]),
        ("dataset scored (--eval-data)", _scored(run)[1], _scored(first)[1]),
        ("target", run.table, first.table),
        (
            "config",
            settings_as_trained(run.doc.get("config")),
            settings_as_trained(first.doc.get("config")),
        ),
        (
            "dataset",
            run.doc.get("meta", {}).get("dataset_fingerprint"),
            first.doc.get("meta", {}).get("dataset_fingerprint"),
        ),
    ):
        if value != expected:
            return what
    return None


def _load(path: str | Path) -> _Run:
    """A results.json, the folder holding one, or a seed's folder whose subfolders each hold
    one (`v2xsim bench METHOD --seed N --out FOLDER` for each method)."""
    p = Path(path)
    if p.is_dir() and not (p / RESULTS_JSON).is_file():
        parts = sorted(q.parent for q in p.glob(f"*/{RESULTS_JSON}"))
        if parts:
            return _merge_methods(p, parts)
    return _read_one(p)


def _draw(doc: dict) -> tuple[int, object, object]:
    """What makes two runs different networks: the seed, the thread count and the precision
    they were trained with (a network's last digits depend on both; how many trained at once
    does not). Results written before the thread count was recorded are told apart by `jobs`
    instead; those from before the precision was recorded count as one precision."""
    meta = doc.get("meta", {})
    threads = meta.get("threads_per_job")
    how = ("threads", threads) if threads is not None else ("jobs", int(meta.get("jobs") or 1))
    precisions = tuple(sorted({str(p) for p in (meta.get("network_precision") or {}).values()}))
    return int(meta.get("seed", 0)), how, precisions


def _link(by_key: dict[str, RowOverSeeds], a: str, b: str) -> ChainLink:
    """Row `a` - row `b` on each seed."""
    return ChainLink(
        upper=a,
        lower=b,
        upper_label=by_key[a].label,
        lower_label=by_key[b].label,
        **{
            t: tuple(
                x - y for x, y in zip(getattr(by_key[a], t), getattr(by_key[b], t), strict=True)
            )
            for t in THRESHOLDS + OTHERS_ONLY
        },
    )


def _check_pairs(compare: Sequence[tuple[str, str]], keys: Sequence[str]) -> None:
    """ValueError naming the first pair of `compare` that is not two different rows of `keys`."""
    for a, b in compare:
        for key in (a, b):
            if key not in keys:
                raise ValueError(
                    f"--compare {a},{b}: no row {key!r} in every run; the rows: {', '.join(keys)}"
                )
        if a == b:
            raise ValueError(f"--compare {a},{b}: a row against itself; name two rows")


def summarize_seeds(
    paths: Sequence[str | Path],
    chain: Sequence[str] = PAPER_CHAIN,
    compare: Sequence[tuple[str, str]] = (),
) -> SeedSummary:
    """Read the results of runs that differ only in their seed; ValueError names the first
    file that does not fit (another target, config or dataset, or the same seed twice).
    `compare`: pairs of row keys (a, b) whose difference a - b is summarised like a link of
    the chain (ValueError for a key that is not a row of every run)."""
    if not paths:
        raise ValueError("no results given; pass the results.json (or its folder) of each seed")
    docs = [_load(p) for p in paths]
    first_run = docs[0]
    first_path, first = first_run.path, first_run.doc
    seen: dict[tuple[int, object], Path] = {}
    for run in docs:
        p, doc = run.path, run.doc
        what = _mismatch(run, first_run)
        if what:
            raise ValueError(
                f"{p} has another {what} than {first_path}; only runs that differ in "
                "their seed can be summarised together"
            )
        draw = _draw(doc)
        if draw in seen:
            raise ValueError(
                f"{p} is seed {draw[0]} again, trained as {seen[draw]}; give each seed once "
                "(one seed's `bench METHOD` results go in as one argument: the folder that "
                "holds them)"
            )
        seen[draw] = p
    tables = [run.rows for run in docs]
    keys = [k for k in tables[0] if all(k in t for t in tables[1:])]
    if not keys:
        raise ValueError(f"{first_path} and the others have no results row in common")
    rows = tuple(
        RowOverSeeds(
            key=k,
            label=tables[0][k].label,
            bytes_per_frame=int(round(np.mean([t[k].bytes_per_frame for t in tables]))),
            ap_50=tuple(t[k].ap_50 for t in tables),
            ap_70=tuple(t[k].ap_70 for t in tables),
            ap_50_others_only=tuple(others_only_ap(t[k], 0.5) for t in tables),
            ap_70_others_only=tuple(others_only_ap(t[k], 0.7) for t in tables),
        )
        for k in keys
    )
    by_key = {r.key: r for r in rows}
    _check_pairs(compare, keys)
    present = [k for k in chain if k in by_key]
    links = tuple(_link(by_key, a, b) for a, b in zip(present, present[1:], strict=False))
    return SeedSummary(
        target=", ".join(
            dict.fromkeys(str(r.doc.get("meta", {}).get("target", "?")) for r in docs)
        ),
        config_name=str(first.get("config_name", "?")),
        seeds=tuple(_draw(run.doc)[0] for run in docs),
        sources=tuple(str(run.path) for run in docs),
        rows=rows,
        chain=links,
        comparisons=tuple(_link(by_key, a, b) for a, b in compare),
        empty_split=tuple(
            str(run.path)
            for run in docs
            if any(r.extra.get("others_only_cars") == 0 for r in run.rows.values())
        ),
    )


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.1f}"


def _signed(x: float) -> str:
    return signed_points(x, scale=100.0)


def _runs_without_split(summary: SeedSummary) -> list[str]:
    """The runs that did not score the others-only split (written before `v2xsim bench` had it)."""
    return [
        source
        for i, source in enumerate(summary.sources)
        if any(math.isnan(getattr(r, t)[i]) for r in summary.rows for t in OTHERS_ONLY)
    ]


def _has_split(summary: SeedSummary) -> bool:
    """Did every run score the others-only split?"""
    return bool(summary.rows) and not _runs_without_split(summary)


def _row_table(summary: SeedSummary, thresholds: tuple[str, str]) -> list[str]:
    lines = [
        "| Method | AP@0.5 | AP@0.5 range | AP@0.7 | AP@0.7 range | Bytes per frame |",
        "|---|--:|--:|--:|--:|--:|",
    ]
    for r in summary.rows:
        cells = []
        for t in thresholds:
            sd = r.std(t)
            spread = "" if math.isnan(sd) else f" ± {100 * sd:.1f}"
            values = getattr(r, t)
            # a NaN run (no ground truth at that IoU) makes the mean n/a, and the range with it:
            # Python's min/max kept or dropped the NaN by where it stood (session 63's audit)
            span = "n/a" if np.isnan(values).any() else f"{_pct(min(values))}–{_pct(max(values))}"
            cells += [f"{_pct(r.mean(t))}{spread}", span]
        lines.append(f"| {r.label} | " + " | ".join(cells) + f" | {r.bytes_per_frame:,} |")
    return lines


def _chain_table(
    summary: SeedSummary, thresholds: tuple[str, str], comparisons: bool = False
) -> list[str]:
    """The chain's links ("A ≥ B", "holds") or, with `comparisons`, the pairs asked for
    ("A − B", "ahead": on how many runs A - B ≥ 0)."""
    n = len(summary.seeds)
    if comparisons:
        first, count, links = "Pair", "ahead", summary.comparisons
    else:
        first, count, links = "Link", "holds", summary.chain
    lines = [
        f"| {first} | AP@0.5 per run | mean [interval] | {count} "
        f"| AP@0.7 per run | mean [interval] | {count} |",
        "|---|--:|--:|:-:|--:|--:|:-:|",
    ]
    for link in links:
        cells = []
        for t in thresholds:
            diffs = getattr(link, t)
            low, high = link.interval(t)
            bracket = "" if math.isnan(low) else f" [{_signed(low)}, {_signed(high)}]"
            cells += [
                ", ".join(signed_points(100.0 * d) for d in diffs),
                signed_points(100.0 * float(np.mean(diffs))) + bracket,
                f"{link.holds(t)}/{n}",
            ]
        relation = "−" if comparisons else "≥"
        lines.append(
            f"| {link.upper_label} {relation} {link.lower_label} | " + " | ".join(cells) + " |"
        )
    return lines


def summary_markdown(summary: SeedSummary) -> str:
    """The per-row table (mean ± sd, range) and the chain table, as Markdown; the same two for
    the cars only other agents see, when every run scored that split."""
    n = len(summary.seeds)
    seeds = ", ".join(map(str, summary.seeds))
    lines = [
        f"# `{summary.target}` over {n} run{'s' * (n != 1)} (seeds {seeds}), "
        f"config `{summary.config_name}`",
        "",
        "AP in %: mean ± sample standard deviation over the runs, then the lowest and highest.",
        "",
        *_row_table(summary, THRESHOLDS),
    ]
    if summary.chain:
        lines += [
            "",
            "## The paper's ordering, seed by seed",
            "",
            f"Each link's AP difference on each run (points; seeds {seeds}), its mean with a "
            f"{100 * SEED_INTERVAL_LEVEL:.0f} % Student-t interval over the runs (none for one run), "
            "and on how many runs it holds (≥ 0). An interval above zero says the mean gap over "
            "seeds is above zero, not only these seeds' (one new seed can still fall below; the "
            "test frames are the same for every run).",
            "",
            *_chain_table(summary, THRESHOLDS),
        ]
    if summary.comparisons:
        lines += [
            "",
            "## The pairs asked for (`--compare`)",
            "",
            "Each pair's AP difference A − B on each run (points), its mean with a "
            f"{100 * SEED_INTERVAL_LEVEL:.0f} % Student-t interval over the runs, and on how many "
            "runs A is ahead (≥ 0).",
            "",
            *_chain_table(summary, THRESHOLDS, comparisons=True),
        ]
    if _has_split(summary):
        lines += [
            "",
            "## Cars only other agents see",
            "",
            "AP on the ground truth that none of the agent's own points hit (`benchmark.visibility`;"
            " detections of the other cars left out), where collaboration has to pay.",
            "",
            *_row_table(summary, OTHERS_ONLY),
        ]
        if summary.chain:
            lines += ["", *_chain_table(summary, OTHERS_ONLY)]
        if summary.comparisons:
            lines += ["", *_chain_table(summary, OTHERS_ONLY, comparisons=True)]
    elif summary.rows:
        without = _runs_without_split(summary)
        empty = ", ".join(f"`{s}`" for s in without if s in summary.empty_split)
        missing = ", ".join(f"`{s}`" for s in without if s not in summary.empty_split)
        if empty:  # not "scored before that split existed" (session 63)
            lines += [
                "",
                "No section for the cars only other agents see: the frames these runs scored "
                f"hold none: {empty}.",
            ]
        if missing:
            lines += [
                "",
                "No section for the cars only other agents see: these runs were scored before "
                f"that split existed: {missing}. Rescore them with the same `v2xsim bench` "
                "command (finished networks are reused).",
            ]
    lines += ["", "From: " + ", ".join(f"`{s}`" for s in summary.sources), ""]
    return "\n".join(lines)


def plot_seed_summary(summary: SeedSummary, out_path: str | Path) -> Path:
    """AP against bytes a frame over the seeds (paper Fig. 5): each row's mean, with the
    standard deviation over seeds as its error bar (none for one seed)."""
    from benchmark.plots import plot_ap_vs_bandwidth

    rows = [
        MethodResult(
            method=r.key,
            label=r.label,
            early=False,
            intermediate=False,
            late=False,
            ap_50=r.mean("ap_50"),
            ap_70=r.mean("ap_70"),
            bytes_per_frame=int(round(r.bytes_per_frame)),
        )
        for r in summary.rows
    ]
    spread = [(r.std("ap_50"), r.std("ap_70")) for r in summary.rows]
    n = len(summary.seeds)
    note = f"mean ± sd over {n} seeds" if n > 1 else "one seed"
    return plot_ap_vs_bandwidth(rows, Path(out_path), spread, note)


def _link_document(link: ChainLink) -> dict:
    """A link (or a compared pair) as seeds.json holds it: the per-seed differences, and per
    threshold on how many seeds it holds and its interval."""
    return {
        **asdict(link),
        **{f"{t}_holds": link.holds(t) for t in THRESHOLDS + OTHERS_ONLY},
        **{f"{t}_interval": list(link.interval(t)) for t in THRESHOLDS + OTHERS_ONLY},
    }


def write_seed_summary(summary: SeedSummary, out_dir: str | Path) -> tuple[Path, Path, Path]:
    """`out_dir/seeds.json`, `out_dir/seeds.md` and the AP-against-bandwidth picture
    `out_dir/ap_vs_bandwidth.png`, written atomically."""
    out = Path(out_dir)
    make_output_dir(out)
    doc = {
        "format": SEEDS_FORMAT,
        **{
            k: v
            for k, v in asdict(summary).items()
            if k not in ("rows", "chain", "comparisons", "empty_split")
        },
        "rows": [
            {
                **asdict(r),
                **{f"{t}_mean": r.mean(t) for t in THRESHOLDS + OTHERS_ONLY},
                **{f"{t}_std": r.std(t) for t in THRESHOLDS + OTHERS_ONLY},
            }
            for r in summary.rows
        ],
        "chain": [_link_document(link) for link in summary.chain],
    }
    if summary.comparisons:  # only when asked for: earlier summaries rebuild byte for byte
        doc["comparisons"] = [_link_document(link) for link in summary.comparisons]
    doc["interval_level"] = SEED_INTERVAL_LEVEL
    json_path, md_path = out / SEEDS_JSON, out / SEEDS_MD
    write_text_atomic(json_path, json.dumps(json_safe(doc), indent=2, ensure_ascii=False) + "\n")
    write_text_atomic(md_path, summary_markdown(summary))
    return json_path, md_path, plot_seed_summary(summary, out / SEEDS_PNG)
