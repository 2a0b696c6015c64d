"""Rule 1 of prereg.md: per seed, the mean over the five networks of AP(4 anchors) - AP(3 anchors).

Reads each seed's `results.json` of the two series and prints the per-network differences, d
per seed, its mean with a 95 % Student-t interval over the seeds, and the training times:

    python docs/results/cpu-isetta55/compare.py runs/ties54-s{N} runs/isetta55-s{N} 7 8 9 10
"""

import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

METHODS = ("disconet", "v2vnet", "when2com-pose-aware", "lower-bound")
ROWS = ("upper-bound", "disconet", "v2vnet", "when2com-pose-aware", "lower-bound")


def rows_of(seed_dir: Path) -> dict[str, dict]:
    """{row: results entry} of the four method folders of one seed (the teacher from disconet's)."""
    out = {}
    for method in METHODS:
        for entry in json.loads((seed_dir / method / "results.json").read_text())["results"]:
            out.setdefault(entry["method"], entry)
    return out


def interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and its 95 % Student-t interval."""
    a = np.asarray(values)
    half = stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / np.sqrt(len(a))
    return a.mean(), a.mean() - half, a.mean() + half


def main(old_pattern: str, new_pattern: str, seeds: list[str]) -> None:
    d = {"ap_50": [], "ap_70": []}
    for seed in seeds:
        old = rows_of(Path(old_pattern.format(N=seed)))
        new = rows_of(Path(new_pattern.format(N=seed)))
        for key in d:
            diffs = [100 * (new[r][key] - old[r][key]) for r in ROWS]
            d[key].append(float(np.mean(diffs)))
            cells = ", ".join(f"{r} {x:+.1f}" for r, x in zip(ROWS, diffs, strict=True))
            print(f"seed {seed} {key}: {cells}; d {d[key][-1]:+.2f}")
        times = ", ".join(
            f"{r} {new[r]['extra']['train_seconds']:.0f}/{old[r]['extra']['train_seconds']:.0f} s"
            for r in ROWS
        )
        print(f"seed {seed} train time, 4 anchors / 3 anchors: {times}")
    for key, values in d.items():
        mean, low, high = interval(values)
        print(f"d {key}: mean {mean:+.2f} [{low:+.2f}, {high:+.2f}] over seeds {', '.join(seeds)}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
