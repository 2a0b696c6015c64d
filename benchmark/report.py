"""Benchmark results on disk: `results.json` (everything, machine-readable) and `results.md`
(paper Table 1's layout), both written atomically.

AP values are fractions in [0, 1] in memory and in JSON, percentages in the Markdown table (as
the paper prints them). NaN (no ground truth) is stored as JSON null and shown as "n/a".
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from benchmark.nms import MAX_DETECTIONS
from v2xsim.files import write_bytes_atomic

RESULTS_JSON = "results.json"
RESULTS_MD = "results.md"
FORMAT = "v2xsim-bench-results/1"

#: How every number in a results file was scored (stored with it; docs/evaluation.md has more).
SCORING: dict[str, Any] = {
    "metric": "average precision, car class, BEV rotated-box IoU",
    "iou_thresholds": [0.5, 0.7],
    "interpolation": "area under the all-point interpolated precision-recall curve (VOC 2010+)",
    "pooling": "one ranking over every agent of every test frame; entries without detections "
    "count their ground truth as misses",
    "matching": "greedy by descending score; each detection goes to the ground-truth box of its "
    "own (frame, agent) with the highest IoU; TP if IoU >= threshold and that box is not taken "
    "yet, else FP",
    "ground_truth": "vehicles whose centre is in the agent's BEV crop and that at least one LiDAR "
    "point of any agent hits",
    "post_processing": "score > 0.7, rotated NMS at IoU 0.01 (the reference's; a results file "
    "states its config's, `scoring_rules`)",
    "bandwidth": "bytes one agent sends per frame: early = its points, late = its boxes, "
    "intermediate = its message map x rounds (float32 unless the method quantizes)",
}


def scoring_rules(config: dict) -> dict[str, Any]:
    """`SCORING` with the post-processing and IoU thresholds of `config["eval"]` (a
    `BenchConfig.to_dict()`), the settings the numbers beside it were scored with."""
    ev = config.get("eval")
    if not ev:
        return dict(SCORING)
    nms = f"rotated NMS at IoU {ev['nms_iou']:g}"
    if ev.get("merge_iou") is not None:
        nms = (
            f"weighted {nms} (each kept box becomes the score-weighted mean of the candidates "
            f"overlapping it at IoU >= {ev['merge_iou']:g}; its score stays the highest)"
        )
    kept = f"score > {ev['score_threshold']:g}"
    cap = ev.get("max_candidates", 1000)  # every config capped at 1,000 until session 57
    if cap is not None:
        kept += f" (an agent's {cap:,} best)"
    return {
        **SCORING,
        "iou_thresholds": list(ev["iou_thresholds"]),
        "post_processing": f"{kept}, {nms}, at most {MAX_DETECTIONS} boxes an agent; late "
        "fusion: one more global NMS in the ego frame over all agents' boxes",
    }


@dataclass(frozen=True)
class MethodResult:
    """One row of Table 1: a method, its collaboration approach, its APs (fractions) and bandwidth."""

    method: str  # registry name, e.g. "disconet"
    label: str  # as printed, e.g. "DiscoNet(16)"
    early: bool
    intermediate: bool
    late: bool
    ap_50: float  # AP at IoU 0.5, in [0, 1] (NaN when undefined)
    ap_70: float  # AP at IoU 0.7, in [0, 1]
    bytes_per_frame: int  # what one agent sends per frame
    extra: dict = field(default_factory=dict)  # anything else worth keeping (epochs, seed, ...)


def human_bytes(num_bytes: int) -> str:
    """'512 B', '1.50 KiB', '25.6 KiB', '256 KiB', '4.00 MiB' (binary prefixes)."""
    if num_bytes < 0:
        raise ValueError(f"num_bytes must be >= 0, got {num_bytes}")
    if num_bytes < 1024:
        return f"{num_bytes} B"
    value = float(num_bytes)
    for unit in ("KiB", "MiB", "GiB", "TiB"):
        value /= 1024
        if value < 1024 or unit == "TiB":
            break
    decimals = 2 if value < 10 else 1 if value < 100 else 0
    return f"{value:.{decimals}f} {unit}"


def _percent(ap: float) -> str:
    return "n/a" if ap is None or math.isnan(ap) else f"{100.0 * ap:.1f}"


def _mark(flag: bool) -> str:
    return "✓" if flag else "✗"


def json_safe(value: Any) -> Any:
    """NaN/inf -> None, tuples -> lists, other odd objects -> str, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    if hasattr(value, "item"):  # numpy scalars
        return json_safe(value.item())
    return str(value)


def write_text_atomic(path: Path, text: str) -> None:
    """Write `text` through a temp file beside `path`, then rename: a killed run never leaves
    half a file (`v2xsim.files.atomic_output`)."""
    write_bytes_atomic(path, text.encode("utf-8"))


def others_only_ap(result: MethodResult, threshold: float) -> float:
    """The row's AP on the cars only other agents see (`extra["ap_others_only"]`), NaN if absent."""
    value = (result.extra.get("ap_others_only") or {}).get(str(float(threshold)))
    return float("nan") if value is None else float(value)


#: the IoU thresholds of the paper's tables: Table 1 and the AP-against-bandwidth picture show
#: the ones a run was scored at (`eval.iou_thresholds`); the ablation tables and `v2xsim seeds`
#: keep these two (n/a where one was not scored)
PAPER_IOU_THRESHOLDS: tuple[float, ...] = (0.5, 0.7)


def ap_at(result: MethodResult, threshold: float) -> float:
    """The row's AP at IoU `threshold`: `ap_50` / `ap_70` at 0.5 / 0.7, else `extra["ap"]`
    (every threshold the row was scored at); NaN where it was not scored there."""
    t = float(threshold)
    if t == 0.5:
        return result.ap_50
    if t == 0.7:
        return result.ap_70
    value = (result.extra.get("ap") or {}).get(str(t))
    return float("nan") if value is None else float(value)


def scored_thresholds(results: Sequence[MethodResult]) -> tuple[float, ...]:
    """The IoU thresholds `results` were scored at (the keys of their `extra["ap"]`, ascending),
    or the paper's two for rows that do not say (hand-made rows, `v2xsim seeds`' means)."""
    found = set()
    for r in results:
        for key in r.extra.get("ap") or {}:
            try:
                found.add(float(key))
            except ValueError:
                continue
    return tuple(sorted(found)) or PAPER_IOU_THRESHOLDS


def iou_names(thresholds: Sequence[float]) -> str:
    """'0.5 / 0.7' for (0.5, 0.7): how the tables' headings name the thresholds."""
    return " / ".join(f"{t:g}" for t in thresholds)


def results_table(results: Sequence[MethodResult]) -> str:
    """Table 1 as Markdown: method, early/intermediate/late, AP (%) at each IoU threshold the rows
    were scored at (`scored_thresholds`: AP@0.5, AP@0.7 by default), bytes per frame; plus the
    same APs on the cars only other agents see, when the results have them."""
    thresholds = scored_thresholds(results)
    hidden = any("ap_others_only" in r.extra for r in results)
    head = "| Method | Early | Intermediate | Late |" + "".join(f" AP@{t:g} |" for t in thresholds)
    rule = "|---|:-:|:-:|:-:|" + "--:|" * len(thresholds)
    if hidden:
        head += "".join(f" Others only AP@{t:g} |" for t in thresholds)
        rule += "--:|" * len(thresholds)
    lines = [head + " Bytes per frame |", rule + "--:|"]
    for r in results:
        size = (
            f"{r.bytes_per_frame:,}"
            if r.bytes_per_frame == 0
            else (f"{r.bytes_per_frame:,} ({human_bytes(r.bytes_per_frame)})")
        )
        cells = [_percent(ap_at(r, t)) for t in thresholds]
        if hidden:
            cells += [_percent(others_only_ap(r, t)) for t in thresholds]
        lines.append(
            f"| {r.label} | {_mark(r.early)} | {_mark(r.intermediate)} | {_mark(r.late)} | "
            + " | ".join(cells)
            + f" | {size} |"
        )
    if hidden:
        cars = next(r.extra.get("others_only_cars") for r in results if "ap_others_only" in r.extra)
        lines += [
            "",
            f"Others only: the{'' if cars is None else f' {cars:,}'} ground-truth cars that none "
            "of the agent's own points hit, "
            "only its partners' (`benchmark.visibility`); detections of the other cars are left "
            "out of that ranking (`evaluate.subset_matches`). Collaboration has to pay here.",
        ]
    return "\n".join(lines) + "\n"


#: Table 1's rows in the paper's order of AP (issue 5; paper §4): each link is "left >= right"
PAPER_CHAIN: tuple[str, ...] = (
    "upper-bound",
    "disconet",
    "v2vnet",
    "when2com-pose-aware",
    "lower-bound",
)
#: the share of the lower-bound -> upper-bound AP@0.5 gap that DiscoNet closes in the paper
PAPER_GAP_CLOSED_AP50 = 0.83


def row_key(result: MethodResult) -> str:
    """The row's name in its table ("upper-bound+late", "disconet-r16", ...; else the method)."""
    return str(result.extra.get("row", result.method))


def gap_closed(part: float, lower: float, upper: float) -> float:
    """The share of the lower -> upper gap that `part` closes (NaN without a gap)."""
    return (part - lower) / (upper - lower) if upper > lower else float("nan")


def ordering_section(results: Sequence[MethodResult], chain: Sequence[str] = PAPER_CHAIN) -> str:
    """Markdown: each link of the paper's ordering this table has (the difference in points, and
    whether it holds), and the share of the lower -> upper gap DiscoNet closes; "" without two
    rows of the chain. One run is one draw: `v2xsim seeds` judges the order over several."""
    by_key = {row_key(r): r for r in results}
    present = [by_key[k] for k in chain if k in by_key]
    if len(present) < 2:
        return ""
    thresholds = scored_thresholds(results)
    lines = [
        "## The paper's ordering on this run",
        "",
        "| Link |" + "".join(f" AP@{t:g} | holds |" for t in thresholds),
        "|---|" + "--:|:-:|" * len(thresholds),
    ]
    for upper, lower in zip(present, present[1:], strict=False):
        cells = []
        for t in thresholds:
            a, b = ap_at(upper, t), ap_at(lower, t)
            cells += [signed_points(_gain(a, b)), _mark(a >= b) if not math.isnan(a - b) else "n/a"]
        lines.append(f"| {upper.label} ≥ {lower.label} | " + " | ".join(cells) + " |")
    ends = [by_key.get(k) for k in ("disconet", "lower-bound", "upper-bound")]
    if all(ends):
        disco, low, up = ends
        phrases = []
        for k, t in enumerate(thresholds):
            share = _share(gap_closed(ap_at(disco, t), ap_at(low, t), ap_at(up, t)))
            gap = " of the lower-bound → upper-bound gap" if k == 0 else ""
            paper = f" (the paper: {_share(PAPER_GAP_CLOSED_AP50)})" if t == 0.5 else ""
            phrases.append(f"{share}{gap} at AP@{t:g}{paper}")
        lines += ["", f"DiscoNet closes {_and_list(phrases)}."]
    lines += [
        "",
        "One run is one draw of every network: `v2xsim seeds` gives the order over several "
        "seeds, `benchmarks/bootstrap_ap.py` its test-set intervals.",
    ]
    return "\n".join(lines) + "\n"


def compression_section(results: Sequence[MethodResult]) -> str:
    """Markdown: DiscoNet at each compression ratio against the uncompressed DiscoNet and
    V2VNet (the paper: DiscoNet(64) sends 192x less than V2VNet and still beats it); "" without
    a compressed row. Rows `disconet-r<r>` are the compressed ones."""
    by_key = {row_key(r): r for r in results}
    plain, v2v = by_key.get("disconet"), by_key.get("v2vnet")
    ratios = {
        k: int(k.removeprefix("disconet-r"))
        for k in by_key
        if k.startswith("disconet-r") and k.removeprefix("disconet-r").isdigit()
    }
    compressed = [by_key[k] for k in sorted(ratios, key=ratios.get)]
    if not compressed:
        return ""
    head = "| Row | Bytes per frame | AP@0.5 | AP@0.7 |"
    rule = "|---|--:|--:|--:|"
    if plain is not None:
        head += " AP@0.5 / 0.7 against DiscoNet |"
        rule += "--:|"
    if v2v is not None:
        head += " V2VNet's bytes / these | AP@0.5 / 0.7 against V2VNet |"
        rule += "--:|--:|"
    lines = ["## DiscoNet's message compressed", "", head, rule]
    for r in ([plain] if plain is not None else []) + compressed:
        cells = [r.label, f"{r.bytes_per_frame:,}", _percent(r.ap_50), _percent(r.ap_70)]
        if plain is not None:
            cells.append(
                "—"
                if r is plain
                else f"{signed_points(_gain(r.ap_50, plain.ap_50))} / "
                f"{signed_points(_gain(r.ap_70, plain.ap_70))}"
            )
        if v2v is not None:
            ratio = v2v.bytes_per_frame / r.bytes_per_frame if r.bytes_per_frame else math.nan
            held = [a >= b for a, b in ((r.ap_50, v2v.ap_50), (r.ap_70, v2v.ap_70))]
            cells += [
                f"{ratio:.0f}x",
                f"{signed_points(_gain(r.ap_50, v2v.ap_50))} {_mark(held[0])} / "
                f"{signed_points(_gain(r.ap_70, v2v.ap_70))} {_mark(held[1])}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "The paper: DiscoNet(64) sends 192x less than V2VNet and still scores above it "
        "(Fig. 5). A ✓ marks a compressed DiscoNet at or above V2VNet.",
    ]
    return "\n".join(lines) + "\n"


def signed_points(diff: float, scale: float = 1.0) -> str:
    """A difference (or an interval's end) in points to 0.1, or to 0.01 where 0.1 would hide its
    sign ("+0.0" beside a link that does not hold, or for an interval end just below zero)."""
    x = diff * scale
    return signed(x, 2) if abs(x) < 0.05 and x != 0 else signed(x)


def _and_list(items: Sequence[str]) -> str:
    """'a', 'a and b', 'a, b and c'."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _share(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100.0 * x:.0f} %"


def kd_pairs(results: Sequence[MethodResult]) -> list[tuple[MethodResult, MethodResult]]:
    """(without KD, with KD) for every network trained both ways: rows `<name>-nokd` and
    `<name>-kd`, in the order of the `-nokd` rows."""
    by_row = {r.extra.get("row"): r for r in results}
    pairs = []
    for r in results:
        key = str(r.extra.get("row", ""))
        if key.endswith("-nokd") and key.removesuffix("-nokd") + "-kd" in by_row:
            pairs.append((r, by_row[key.removesuffix("-nokd") + "-kd"]))
    return pairs


def _both(a: float, b: float, fmt) -> str:
    return f"{fmt(a)}/{fmt(b)}"


def _gain(new: float, old: float) -> float:
    """The difference of two APs (fractions) in points."""
    return 100.0 * (new - old)


def _gain_pct(new: float, old: float) -> float:
    return 100.0 * (new - old) / old if old else float("nan")


def signed(x: float | None, digits: int = 1, scale: float = 1.0) -> str:
    """`x * scale` with its sign to `digits` decimals: "+0.3", "-0.3", and "+0.0" for a
    difference that rounds to nothing (a bare f"{x:+.1f}" prints -0.04 as "-0.0", which reads as
    a loss that is not there); "n/a" for None or NaN."""
    if x is None or math.isnan(x):
        return "n/a"
    return f"{round(x * scale, digits) + 0.0:+.{digits}f}"


def kd_gain_table(results: Sequence[MethodResult]) -> str:
    """Paper Table 3's layout: one column per network of `kd_pairs`, AP@0.5/AP@0.7 (%) w/o KD,
    w/ KD, the gain in points and in % of the w/o-KD AP. '' when no network has both."""
    pairs = kd_pairs(results)
    if not pairs:
        return ""

    names = [off.label.removesuffix(" w/o KD") for off, _ in pairs]
    lines = [
        "| Collaboration strategy | " + " | ".join(names) + " |",
        "|---|" + "--:|" * len(pairs),
        "| w/o KD (AP@0.5/0.7) | "
        + " | ".join(_both(o.ap_50, o.ap_70, _percent) for o, _ in pairs)
        + " |",
        "| w/ KD (AP@0.5/0.7) | "
        + " | ".join(_both(k.ap_50, k.ap_70, _percent) for _, k in pairs)
        + " |",
        "| Gain (points) | "
        + " | ".join(
            _both(_gain(k.ap_50, o.ap_50), _gain(k.ap_70, o.ap_70), signed) for o, k in pairs
        )
        + " |",
        "| Gain (%) | "
        + " | ".join(
            _both(_gain_pct(k.ap_50, o.ap_50), _gain_pct(k.ap_70, o.ap_70), signed)
            for o, k in pairs
        )
        + " |",
    ]
    if all("ap_others_only" in r.extra for pair in pairs for r in pair):

        def hidden(r: MethodResult) -> tuple[float, float]:
            return others_only_ap(r, 0.5), others_only_ap(r, 0.7)

        lines += [
            "| Others only, w/o KD | "
            + " | ".join(_both(*hidden(o), _percent) for o, _ in pairs)
            + " |",
            "| Others only, w/ KD | "
            + " | ".join(_both(*hidden(k), _percent) for _, k in pairs)
            + " |",
            "| Others only, gain (points) | "
            + " | ".join(
                _both(*(_gain(a, b) for a, b in zip(hidden(k), hidden(o), strict=True)), signed)
                for o, k in pairs
            )
            + " |",
        ]
    return "\n".join(lines) + "\n"


def kd_layers_gain_table(results: Sequence[MethodResult], baseline: str = "disconet-nokd") -> str:
    """Paper Table 2 with a gain column: each KD layer set's AP@0.5 / AP@0.7 (%) and its
    difference in points from the same network trained without KD (row ``baseline``), so the
    table says at a glance whether distilling a layer set pays. '' without the baseline row."""
    base = next((r for r in results if r.extra.get("row") == baseline), None)
    if base is None:
        return ""
    lines = [
        "| KD layers | AP@0.5 | AP@0.7 | Gain over no KD (points, AP@0.5/0.7) |",
        "|---|--:|--:|--:|",
    ]
    for r in results:
        gain = (
            ""
            if r is base
            else _both(_gain(r.ap_50, base.ap_50), _gain(r.ap_70, base.ap_70), signed)
        )
        name = r.label.removeprefix("DiscoNet KD ")
        lines.append(f"| {name} | {_percent(r.ap_50)} | {_percent(r.ap_70)} | {gain} |")
    return "\n".join(lines) + "\n"


def write_results(
    results: Sequence[MethodResult],
    out_dir: Path,
    *,
    config_name: str,
    config: dict,
    title: str = "v2xsim benchmark: detection comparison (paper Table 1)",
    meta: dict | None = None,
    sections: Sequence[str] = (),
) -> tuple[Path, Path]:
    """Write `out_dir/results.json` and `out_dir/results.md`; returns (json path, md path).

    The JSON holds the config name and settings, the scoring rules (`scoring_rules`), `meta`
    (e.g. the command line, dataset, timings) and every `MethodResult` in order. `sections`
    (Markdown) follow the table in results.md, e.g. `kd_gain_table` for Table 3.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for r in results:
        if not isinstance(r, MethodResult):
            raise ValueError(f"results must be MethodResult rows, got {type(r).__name__}")
    doc = {
        "format": FORMAT,
        "title": title,
        "config_name": config_name,
        "config": json_safe(config),
        "scoring": scoring_rules(config),
        "meta": json_safe(meta or {}),
        "results": [json_safe(asdict(r)) for r in results],
    }
    json_path, md_path = out / RESULTS_JSON, out / RESULTS_MD
    write_text_atomic(json_path, json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    md = [
        f"# {title}",
        "",
        f"Config `{config_name}` (all settings in `{RESULTS_JSON}`). AP in %, BEV rotated-box IoU "
        f"{iou_names(scored_thresholds(results))}, all-point interpolation, pooled over every "
        "agent of every test frame; bytes per frame = what one agent sends per frame (see "
        "docs/evaluation.md).",
        "",
        results_table(results),
        *(f"{section}\n" for section in sections if section),
    ]
    write_text_atomic(md_path, "\n".join(md))
    return json_path, md_path


def read_results(path: Path) -> list[MethodResult]:
    """The rows of a `results.json` (or of the one inside the folder `path`), in file order."""
    return read_results_document(path)[1]


def read_results_document(path: Path) -> tuple[dict, list[MethodResult]]:
    """A `results.json` (or the one inside the folder `path`): its whole document (config,
    meta, scoring) and its rows, parsed once; a one-line ValueError for a missing or foreign file."""
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_JSON
    if not p.is_file():
        raise ValueError(f"no results file at {p}")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"{p} is not a {FORMAT} file")
    results = doc.get("results")
    if not isinstance(results, list) or not all(isinstance(row, dict) for row in results):
        # a truncated or hand-made file: a KeyError or TypeError traceback before (session 63)
        raise ValueError(f'{p}: its "results" is not a list of result rows')
    names = {f.name for f in fields(MethodResult)}
    rows = []
    for i, row in enumerate(results):
        missing = names - set(row) - {"extra"}
        if missing:
            raise ValueError(f"{p}: a result row lacks {sorted(missing)}")
        values = {k: row[k] for k in names if k in row}
        try:
            for key in ("ap_50", "ap_70"):
                values[key] = float("nan") if values[key] is None else float(values[key])
            values["bytes_per_frame"] = int(values["bytes_per_frame"])
        except (TypeError, ValueError):
            raise ValueError(
                f"{p}: result row {i} ({row.get('label')!r}): ap_50, ap_70 and bytes_per_frame "
                f"must be numbers, got {row.get('ap_50')!r}, {row.get('ap_70')!r}, "
                f"{row.get('bytes_per_frame')!r}"
            ) from None
        rows.append(MethodResult(**values))
    return doc, rows
