"""The rule of prereg.md read off `v2xsim seeds`' summaries: each link over seeds 7-14 (its 95 %
t-interval) and over seeds 11-14 alone (its mean), and DiscoNet's share of the lower -> upper gap.

    python docs/results/cpu-seeds56/read_rule.py docs/results/cpu-seeds56/series-7-14 \
        docs/results/cpu-seeds56/series-11-14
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


def main() -> None:
    pooled, new = (json.loads((Path(p) / "seeds.json").read_text()) for p in sys.argv[1:3])
    span = lambda d: f"{d['seeds'][0]}-{d['seeds'][-1]}"  # noqa: E731
    a, b = span(pooled), span(new)
    print(f"seeds {pooled['seeds']} (pooled) and {new['seeds']} (the new ones alone), AP in points")
    for metric in ("ap_50", "ap_70"):
        print(f"\n{metric}:")
        for link, link_new in zip(pooled["chain"], new["chain"], strict=True):
            d = 100 * np.asarray(link[metric])
            m, lo, hi = interval(d)
            m_new = 100 * float(np.mean(link_new[metric]))
            if lo > 0 and m_new > 0:
                verdict = "holds"
            elif hi < 0:
                verdict = "behind"
            else:
                verdict = "level"
            name = f"{link['upper_label']} >= {link['lower_label']}"
            print(
                f"  {name:28s} {a}: {m:+.2f} [{lo:+.2f}, {hi:+.2f}], ahead on "
                f"{int((d >= 0).sum())}/{len(d)}; {b} mean {m_new:+.2f} -> {verdict}"
                + ("" if metric == "ap_50" else " (the rule reads AP@0.5 only)")
            )
    rows = {r["key"]: 100 * np.asarray(r["ap_50"]) for r in pooled["rows"]}
    share = (rows["disconet"] - rows["lower-bound"]) / (rows["upper-bound"] - rows["lower-bound"])
    print("\nDiscoNet's share of the lower -> upper gap at AP@0.5, per seed:")
    print("  " + ", ".join(f"{s:.0%}" for s in share) + f"; mean {np.mean(share):.0%}")
    m, lo, hi = interval(share)
    print(f"  mean {m:.1%} [{lo:.1%}, {hi:.1%}]")


if __name__ == "__main__":
    main()
