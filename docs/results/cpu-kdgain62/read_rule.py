"""The rules of prereg.md read off `v2xsim seeds`' summary, made with the pairs asked for:

    v2xsim seeds runs/kdgain62-view-s{7..14} --compare disconet,discograph \
        --compare discograph,v2vnet --compare disconet,v2vnet --out docs/results/cpu-kdgain62/series-7-14
    python docs/results/cpu-kdgain62/read_rule.py docs/results/cpu-kdgain62/series-7-14

DiscoNet − the DiscoGraph without KD (the KD gain, primary) and the DiscoGraph without KD −
V2VNet (secondary), each mean with its 95 % t-interval to three decimals (the summary's own
tables round to one), at AP@0.5 and AP@0.7.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

#: (a, b) -> (the rule, the reading above zero, the reading below zero); other pairs are reported
RULES = {
    ("disconet", "discograph"): ("primary: the KD gain", "pays", "costs"),
    ("discograph", "v2vnet"): ("secondary", "holds", "behind"),
}


def main() -> None:
    summary = json.loads((Path(sys.argv[1]) / "seeds.json").read_text())
    rows = {r["key"]: r for r in summary["rows"]}
    print(f"seeds {summary['seeds']}; AP in points")
    for key in ("disconet", "v2vnet", "discograph"):
        print(f"  {key}: {rows[key]['bytes_per_frame']} B a frame")
    for metric in ("ap_50", "ap_70"):
        print(f"\n{metric}:" + ("" if metric == "ap_50" else " (the rules read AP@0.5 only)"))
        nokd = [100 * v for v in rows["discograph"][metric]]
        print(f"  discograph per seed: {', '.join(f'{v:.1f}' for v in nokd)}")
        for pair in summary["comparisons"]:
            a, b = pair["upper"], pair["lower"]
            diffs = [100 * d for d in pair[metric]]
            mean = sum(diffs) / len(diffs)
            low, high = (100 * v for v in pair[f"{metric}_interval"])
            rule, above, below = RULES.get((a, b), ("", "", ""))
            reading = above if low > 0 else below if high < 0 else "level"
            print(
                f"  {a} - {b}: {', '.join(f'{d:+.1f}' for d in diffs)}; {mean:+.3f} "
                f"[{low:+.3f}, {high:+.3f}], ahead on {pair[f'{metric}_holds']}/{len(diffs)}"
                + (f" -> {reading} ({rule})" if rule and metric == "ap_50" else "")
            )


if __name__ == "__main__":
    main()
