"""The rules of prereg.md: DiscoNet at T (this series) against the committed rows, paired by seed.

    .venv/bin/python docs/results/cpu-temp65/read_rule.py runs/t65-s{7..14} > docs/results/cpu-temp65/rule.txt

Each folder holds `disconet-<variant>/results.json` of `v2xsim bench disconet --set
train.kd_temperature=T` (DiscoNet at T and its teacher, scored together). The other rows are the
committed per-seed values of `../cpu-seeds56/series-7-14/seeds.json` (DiscoNet at T = 1, V2VNet,
the upper-bound) and `../cpu-kdgain62/series-7-14/seeds.json` (the DiscoGraph without KD). A
seed pairs only if its teacher here scores the committed upper-bound's AP@0.5 and AP@0.7 to 1e-9
(prereg.md's pairing check); the rules read the seeds that pair. Means with their 95 % Student-t
intervals (`benchmark.seeds.ChainLink.interval`, as `v2xsim seeds`), in points, to three decimals.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from benchmark.seeds import ChainLink

HERE = Path(__file__).resolve().parent
COMMITTED = {
    "disconet": HERE.parent / "cpu-seeds56/series-7-14/seeds.json",
    "v2vnet": HERE.parent / "cpu-seeds56/series-7-14/seeds.json",
    "upper-bound": HERE.parent / "cpu-seeds56/series-7-14/seeds.json",
    "discograph": HERE.parent / "cpu-kdgain62/series-7-14/seeds.json",
}
#: (the other row, the rule, the reading above zero, below zero)
RULES = (
    ("v2vnet", "primary: DiscoNet(T) >= V2VNet", "holds", "behind"),
    ("disconet", "secondary: the temperature's effect", "pays", "costs"),
    ("discograph", "secondary: the KD gain at T", "pays", "costs"),
)
METRICS = ("ap_50", "ap_70", "ap_50_others_only", "ap_70_others_only")


def committed_rows() -> dict[str, dict[int, dict[str, float]]]:
    """{row key: {seed: {metric: AP}}} of the committed summaries."""
    out: dict[str, dict[int, dict[str, float]]] = {}
    for key, path in COMMITTED.items():
        doc = json.loads(path.read_text())
        row = next(r for r in doc["rows"] if r["key"] == key)
        out[key] = {seed: {m: row[m][i] for m in METRICS} for i, seed in enumerate(doc["seeds"])}
    return out


def this_series(folder: Path) -> tuple[int, float, dict[str, dict[str, float]]]:
    """(seed, T, {"disconet" | "upper-bound": {metric: AP}}) of one seed's folder."""
    (path,) = folder.glob("disconet*/results.json")  # disconet-<variant> under --set
    doc = json.loads(path.read_text())
    rows = {}
    for r in doc["results"]:
        extra = r["extra"]
        rows[r["method"]] = {
            "ap_50": extra["ap"]["0.5"],
            "ap_70": extra["ap"]["0.7"],
            "ap_50_others_only": extra["ap_others_only"]["0.5"],
            "ap_70_others_only": extra["ap_others_only"]["0.7"],
        }
    seeds = {r["extra"]["seed"] for r in doc["results"]}
    if len(seeds) != 1:
        raise SystemExit(f"{folder}: rows of seeds {sorted(seeds)}")
    return seeds.pop(), float(doc["config"]["train"]["kd_temperature"]), rows


def interval(diffs: list[float]) -> tuple[float, float, float]:
    """(mean, low, high): the mean with `v2xsim seeds`' 95 % Student-t interval."""
    low, high = ChainLink("a", "b", "a", "b", ap_50=tuple(diffs), ap_70=()).interval("ap_50")
    return sum(diffs) / len(diffs), low, high


def main() -> None:
    old = committed_rows()
    series = sorted(this_series(Path(f)) for f in sys.argv[1:])
    temps = {t for _, t, _ in series}
    print(f"DiscoNet at T = {', '.join(f'{t:g}' for t in sorted(temps))}; AP in points")
    paired = []
    for seed, _, rows in series:
        same = all(
            abs(rows["upper-bound"][m] - old["upper-bound"][seed][m]) <= 1e-9
            for m in ("ap_50", "ap_70")
        )
        print(
            f"  seed {seed}: teacher {100 * rows['upper-bound']['ap_50']:.4f} here, "
            f"{100 * old['upper-bound'][seed]['ap_50']:.4f} committed -> "
            + ("pairs" if same else "DOES NOT PAIR")
        )
        if same:
            paired.append((seed, rows["disconet"]))
    seeds = [s for s, _ in paired]
    print(f"seeds read: {seeds}" + ("" if len(seeds) == 8 else " (not the eight: not ruled)"))
    for metric in METRICS:
        ruled = metric == "ap_50" and len(seeds) == 8
        print(f"\n{metric}:" + ("" if metric == "ap_50" else " (the rules read AP@0.5 only)"))
        mine = [100 * r[metric] for _, r in paired]
        print(f"  disconet(T) per seed: {', '.join(f'{v:.1f}' for v in mine)}")
        for other, rule, above, below in RULES:
            diffs = [100 * (r[metric] - old[other][s][metric]) for s, r in paired]
            mean, low, high = interval(diffs)
            reading = above if low > 0 else below if high < 0 else "level"
            ahead = sum(d > 0 for d in diffs)
            print(
                f"  disconet(T) - {other}: {', '.join(f'{d:+.1f}' for d in diffs)}; "
                f"{mean:+.3f} [{low:+.3f}, {high:+.3f}], ahead on {ahead}/{len(diffs)}"
                + (f" -> {reading} ({rule})" if ruled else "")
            )


if __name__ == "__main__":
    main()
