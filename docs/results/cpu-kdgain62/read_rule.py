"""The rules of prereg.md read off `v2xsim seeds`' summary: DiscoNet − the DiscoGraph without KD
(the KD gain, primary) and the DiscoGraph without KD − V2VNet (secondary) over seeds 7-14, each
with its 95 % t-interval, at AP@0.5 and AP@0.7, with each row's bytes a frame.

    python docs/results/cpu-kdgain62/read_rule.py docs/results/cpu-kdgain62/series-7-14
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

NOKD = "discograph"
#: (a, b, the rule's name ("" where the pair is only reported), reading above 0, below 0)
PAIRS = (
    ("disconet", NOKD, "primary: the KD gain", "pays", "costs"),
    (NOKD, "v2vnet", "secondary", "holds", "behind"),
    ("disconet", "v2vnet", "", "", ""),
)


def interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    m = float(np.mean(x))
    half = stats.t.ppf(0.5 + level / 2, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x))
    return m, m - half, m + half


def main() -> None:
    summary = json.loads((Path(sys.argv[1]) / "seeds.json").read_text())
    rows = {r["key"]: r for r in summary["rows"]}
    print(f"seeds {summary['seeds']}; AP in points")
    for key in ("disconet", "v2vnet", NOKD):
        print(f"  {key}: {rows[key].get('bytes_per_frame')} B a frame")
    for metric in ("ap_50", "ap_70"):
        print(f"\n{metric}:" + ("" if metric == "ap_50" else " (the rules read AP@0.5 only)"))
        nokd = 100 * np.asarray(rows[NOKD][metric])
        print(
            f"  {NOKD} per seed: "
            + ", ".join(f"{v:.1f}" for v in nokd)
            + f"; mean {nokd.mean():.1f}"
        )
        for a, b, rule, above, below in PAIRS:
            d = 100 * (np.asarray(rows[a][metric]) - np.asarray(rows[b][metric]))
            m, lo, hi = interval(d)
            reading = above if lo > 0 else below if hi < 0 else "level"
            ruled = metric == "ap_50" and rule
            print(
                f"  {a} - {b}: "
                + ", ".join(f"{v:+.1f}" for v in d)
                + f"; {m:+.3f} [{lo:+.3f}, {hi:+.3f}], ahead on {int((d >= 0).sum())}/{len(d)}"
                + (f" -> {reading} ({rule})" if ruled else "")
            )


if __name__ == "__main__":
    main()
