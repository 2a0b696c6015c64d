"""The rule of prereg.md read off `v2xsim seeds`' summary of the held-out scorings: each link's
mean AP difference over seeds 7-14 with its 95 % t-interval, DiscoNet's share of the lower ->
upper gap, and the lower-bound + late row against DiscoNet.

    python docs/results/cpu-heldout57/read_rule.py docs/results/cpu-heldout57/series-7-14
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats


def interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    m = float(np.mean(x))
    half = stats.t.ppf(0.5 + level / 2, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x))
    return m, m - half, m + half


def verdict(lo: float, hi: float) -> str:
    return "holds" if lo > 0 else "behind" if hi < 0 else "level"


def main() -> None:
    summary = json.loads((Path(sys.argv[1]) / "seeds.json").read_text())
    print(f"seeds {summary['seeds']}, scored on the held-out scenes; AP in points")
    for metric in ("ap_50", "ap_70"):
        print(f"\n{metric}:" + ("" if metric == "ap_50" else " (the rule reads AP@0.5 only)"))
        for link in summary["chain"]:
            d = 100 * np.asarray(link[metric])
            m, lo, hi = interval(d)
            name = f"{link['upper_label']} >= {link['lower_label']}"
            print(
                f"  {name:28s} {m:+.2f} [{lo:+.2f}, {hi:+.2f}], ahead on "
                f"{int((d >= 0).sum())}/{len(d)} -> {verdict(lo, hi)}"
            )
    rows = {r["key"]: 100 * np.asarray(r["ap_50"]) for r in summary["rows"]}
    share = (rows["disconet"] - rows["lower-bound"]) / (rows["upper-bound"] - rows["lower-bound"])
    print("\nDiscoNet's share of the lower -> upper gap at AP@0.5, per seed:")
    print("  " + ", ".join(f"{s:.0%}" for s in share))
    m, lo, hi = interval(share)
    print(f"  mean {m:.1%} [{lo:.1%}, {hi:.1%}]")
    late = [k for k in rows if k.startswith("lower-bound") and k != "lower-bound"]
    for key in late:
        m, lo, hi = interval(rows[key] - rows["disconet"])
        print(f"\n{key} - DiscoNet at AP@0.5: {m:+.2f} [{lo:+.2f}, {hi:+.2f}]")


if __name__ == "__main__":
    main()
