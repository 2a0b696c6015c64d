"""AP split by who sees the car: the agent itself, or only its partners (TEST frames).

    .venv/bin/python benchmarks/ap_by_visibility.py upper-bound@runs/cpu disconet@runs/cpu \
        v2vnet@runs/cpu when2com-pose-aware@runs/cpu lower-bound@runs/cpu

Arguments as in bootstrap_ap.py (ROW@RUN_DIR[@SECTION.FIELD=VALUE...]). Every test entry's
ground truth is split in two (`benchmark.visibility`): cars that at least one of the agent's
own points hits ("seen by self"), and cars only other agents' points hit ("others only"; the
lower-bound can find these only by luck, collaboration is what finds them). Each subset is
scored KITTI-style (`benchmark.evaluate.subset_matches`: detections of the other subset's cars
are left out). Prints, per network and subset, AP@0.5 / AP@0.7 (%) with a 95 % interval over
`--samples` resamples of test frames and the recall at the end of the ranking, then each
neighbouring pair's paired difference per subset (`benchmark.significance`).
"""

from __future__ import annotations

import trained_networks
from script_args import at_least, non_negative_metres, script_parser

from benchmark.significance import bootstrap_ap
from benchmark.visibility import GROUND_CLEARANCE_M

SUBSETS = trained_networks.SUBSETS


def main() -> None:
    parser = script_parser(__doc__)
    trained_networks.add_arguments(parser)
    parser.add_argument("--samples", type=at_least(1), default=1000)
    parser.add_argument("--seed", type=at_least(0), default=0)
    parser.add_argument(
        "--min-points", type=at_least(1), default=1, help="own points that make 'seen'"
    )
    parser.add_argument(
        "--clearance",
        type=non_negative_metres,
        default=GROUND_CLEARANCE_M,
        help="count only points this many metres above a box's bottom (default: "
        "benchmark.visibility.GROUND_CLEARANCE_M, as bench)",
    )
    args = parser.parse_args()
    nets = trained_networks.resolve(args)
    ec = nets.config.eval
    test = nets.test_set()
    masks = trained_networks.visibility_subsets(nets, test, args.min_points, args.clearance)
    seen = masks["seen by self"]
    counts = {name: int(sum(m.sum() for m in ms)) for name, ms in masks.items()}
    print(
        f"{trained_networks.describe_frames(test, 'test', nets)}, {len(seen)} entries; ground "
        "truth: "
        + ", ".join(f"{name} {counts[name]:,}" for name in SUBSETS)
        + f" ({100 * counts['others only'] / max(1, counts['all']):.1f} % others only; seen ="
        f" >= {args.min_points} own point(s) more than {args.clearance:g} m above the box's bottom); "
        f"{args.samples} resamples",
        flush=True,
    )
    networks = nets.networks()
    # recall was keyed by the label: the same row of two runs showed the last one's (session 63)
    names = trained_networks.network_names(networks)
    matches = {(s, t): [] for s in SUBSETS for t in ec.iou_thresholds}
    recall = {}
    for k, (row, run, trained_with) in enumerate(networks):
        model = trained_networks.load_network(row, run, trained_with)
        entry_frame, scored = trained_networks.score_by_subset(model, row, nets, test, masks)
        for (subset, t), (m, curve) in scored.items():
            matches[(subset, t)].append(m)
            recall[(k, subset, t)] = float(curve.recall[-1]) if curve.recall.size else 0.0
    boot = {
        key: bootstrap_ap(ms, entry_frame, args.samples, args.seed) for key, ms in matches.items()
    }
    width = max(22, *map(len, names))
    for subset in SUBSETS:
        print(f"\n{subset} ({counts[subset]:,} cars)")
        for k, name in enumerate(names):
            cells = []
            for t in ec.iou_thresholds:
                b = boot[(subset, t)][k]
                lo, hi = b.interval()
                cells.append(
                    f"AP@{t}: {100 * b.ap:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] "
                    f"recall {100 * recall[(k, subset, t)]:.1f}"
                )
            print(f"  {name:{width}s} " + "   ".join(cells))
        per_threshold = {t: boot[(subset, t)] for t in ec.iou_thresholds}
        for line in trained_networks.difference_lines(names, per_threshold):
            print(f"  {line}", flush=True)


if __name__ == "__main__":
    main()
