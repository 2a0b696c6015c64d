"""The rule of prereg.md read off `v2xsim seeds`' summary: DiscoNet(16) - V2VNet over seeds
7-14 with its 95 % t-interval, and DiscoNet(16) - DiscoNet, at AP@0.5 and AP@0.7, with each
row's bytes a frame.

    python docs/results/cpu-compress61/read_rule.py docs/results/cpu-compress61/series-7-14
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

R16 = "disconet-16x"
PAIRS = ((R16, "v2vnet"), (R16, "disconet"), ("disconet", "v2vnet"))


def interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    m = float(np.mean(x))
    half = stats.t.ppf(0.5 + level / 2, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x))
    return m, m - half, m + half


def main() -> None:
    summary = json.loads((Path(sys.argv[1]) / "seeds.json").read_text())
    rows = {r["key"]: r for r in summary["rows"]}
    print(f"seeds {summary['seeds']}, test split; AP in points")
    for key in ("disconet", "v2vnet", R16):
        print(f"  {key}: {rows[key].get('bytes_per_frame')} B a frame")
    for metric in ("ap_50", "ap_70"):
        print(f"\n{metric}:" + ("" if metric == "ap_50" else " (the rule reads AP@0.5 only)"))
        r16 = 100 * np.asarray(rows[R16][metric])
        print(
            f"  {R16} per seed: " + ", ".join(f"{v:.1f}" for v in r16) + f"; mean {r16.mean():.1f}"
        )
        for a, b in PAIRS:
            d = 100 * (np.asarray(rows[a][metric]) - np.asarray(rows[b][metric]))
            m, lo, hi = interval(d)
            reading = "holds" if lo > 0 else "behind" if hi < 0 else "level"
            ruled = metric == "ap_50" and (a, b) == PAIRS[0]
            print(
                f"  {a} - {b}: "
                + ", ".join(f"{v:+.1f}" for v in d)
                + f"; {m:+.3f} [{lo:+.3f}, {hi:+.3f}], ahead on {int((d >= 0).sum())}/{len(d)}"
                + (f" -> {reading}" if ruled else "")
            )


if __name__ == "__main__":
    main()
