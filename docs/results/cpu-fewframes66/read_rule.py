"""The rules of prereg.md: the KD gain at 320 training frames (24 passes) against 1,600 (4.5).

    .venv/bin/python docs/results/cpu-fewframes66/read_rule.py runs/f66-s{7..10} > docs/results/cpu-fewframes66/rule.txt

Each folder holds `disconet-<variant>/results.json` (DiscoNet and its teacher, scored together)
and `discograph-<variant>/results.json` (the same network without KD) of this series. The
1,600-frame rows are the committed per-seed values of `../cpu-seeds56/series-7-14/seeds.json`
(DiscoNet, the upper-bound) and `../cpu-kdgain62/series-7-14/seeds.json` (the DiscoGraph without
KD). A seed is read only if both its students finished (prereg.md). The words are prereg.md's:
"pays" if ahead on every seed and the mean >= +1.0, "costs" if behind on every seed and the mean
<= -1.0, otherwise "level"; the 95 % Student-t interval (`benchmark.seeds.ChainLink.interval`, as
`v2xsim seeds`) is reported, not ruled, where 3+ seeds finished. Points, to one decimal.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from benchmark.seeds import ChainLink

HERE = Path(__file__).resolve().parent
COMMITTED = {
    "disconet": HERE.parent / "cpu-seeds56/series-7-14/seeds.json",
    "upper-bound": HERE.parent / "cpu-seeds56/series-7-14/seeds.json",
    "discograph": HERE.parent / "cpu-kdgain62/series-7-14/seeds.json",
}
METRICS = ("ap_50", "ap_70")
ROWS = ("upper-bound", "disconet", "discograph")


def committed_rows() -> dict[str, dict[int, dict[str, float]]]:
    """{row key: {seed: {metric: AP in points}}} of the committed 1,600-frame summaries."""
    out: dict[str, dict[int, dict[str, float]]] = {}
    for key, path in COMMITTED.items():
        doc = json.loads(path.read_text())
        row = next(r for r in doc["rows"] if r["key"] == key)
        out[key] = {
            seed: {m: 100 * row[m][i] for m in METRICS} for i, seed in enumerate(doc["seeds"])
        }
    return out


def this_series(folder: Path) -> tuple[int, dict[str, dict[str, float]]] | None:
    """(seed, {row: {metric: AP in points}}) of one seed's folder; None until both students
    have scored."""
    rows: dict[str, dict[str, float]] = {}
    seeds = set()
    for method in ("disconet", "discograph"):
        found = list(folder.glob(f"{method}-*/results.json"))
        if not found:
            return None
        (path,) = found
        doc = json.loads(path.read_text())
        frames = doc["config"]["data"]["train_frame_stride"]
        if frames != 25:
            raise SystemExit(f"{path}: train_frame_stride {frames}, not the series' 25")
        for r in doc["results"]:
            if r["late"]:  # a "+ late" row, not the network's own
                continue
            ap = r["extra"]["ap"]
            rows[r["method"]] = {"ap_50": 100 * ap["0.5"], "ap_70": 100 * ap["0.7"]}
            seeds.add(r["extra"]["seed"])
    if len(seeds) != 1:
        raise SystemExit(f"{folder}: rows of seeds {sorted(seeds)}")
    return seeds.pop(), rows


def reading(diffs: list[float]) -> str:
    mean = sum(diffs) / len(diffs)
    if all(d > 0 for d in diffs) and mean >= 1.0:
        return "pays"
    if all(d < 0 for d in diffs) and mean <= -1.0:
        return "costs"
    return "level"


def summary(diffs: list[float], ruled: bool) -> str:
    mean = sum(diffs) / len(diffs)
    text = f"{', '.join(f'{d:+.1f}' for d in diffs)}; mean {mean:+.2f}"
    if len(diffs) >= 3:
        link = ChainLink("a", "b", "a", "b", ap_50=tuple(diffs), ap_70=())
        low, high = link.interval("ap_50")
        text += f" [{low:+.2f}, {high:+.2f}]"
    text += f", ahead on {sum(d > 0 for d in diffs)}/{len(diffs)}"
    return text + (f" -> {reading(diffs)}" if ruled else "")


def main() -> None:
    old = committed_rows()
    series = sorted(s for s in (this_series(Path(f)) for f in sys.argv[1:]) if s is not None)
    seeds = [seed for seed, _ in series]
    print(f"seeds read (both students scored): {seeds}; AP in points")
    if len(seeds) < 2:
        print("fewer than 2 seeds: not ruled")
        if not seeds:
            return
    for metric in METRICS:
        ruled = metric == "ap_50" and len(seeds) >= 2
        print(f"\n{metric}:" + ("" if metric == "ap_50" else " (the rules read AP@0.5 only)"))
        for row in ROWS:
            here = [rows[row][metric] for _, rows in series]
            then = [old[row][s][metric] for s in seeds]
            print(
                f"  {row}: 320 frames {', '.join(f'{v:.1f}' for v in here)}; "
                f"1,600 frames {', '.join(f'{v:.1f}' for v in then)}"
            )
        gain = [rows["disconet"][metric] - rows["discograph"][metric] for _, rows in series]
        gain_then = [old["disconet"][s][metric] - old["discograph"][s][metric] for s in seeds]
        print(f"  KD gain at 320 frames (primary): {summary(gain, ruled)}")
        print(f"  KD gain at 1,600 frames (committed): {summary(gain_then, False)}")
        contrast = [a - b for a, b in zip(gain, gain_then, strict=True)]
        print(f"  320 - 1,600 (secondary): {summary(contrast, ruled)}")


if __name__ == "__main__":
    main()
