"""How much weight DiscoNet gives the ego's own map where a car is, by who sees the car (TEST).

    .venv/bin/python benchmarks/edge_weight_by_visibility.py disconet@runs/full-s0

Arguments as in bootstrap_ap.py (ROW@RUN_DIR[@SECTION.FIELD=VALUE...]), DiscoNet rows only.
For every ground-truth car of every test entry with at least one partner, reads the ego weight
W_{i->i} of the message-map cell under the car's centre, and the largest partner weight there.
A weighted average H_i = Σ_j W_{j->i} F_{j->i} can only carry a car the ego does not see when
the partner's weight is large; this prints the mean of both per subset ("seen by self", "others
only", `benchmark.visibility`) and the share of others-only cars where a partner outweighs
the ego, so one sees whether the graph learned to hand those cells to the partners.
"""

from __future__ import annotations

import numpy as np
import trained_networks
from script_args import script_parser

from benchmark.scoring import predict_row
from benchmark.visibility import GROUND_CLEARANCE_M


def main() -> None:
    parser = script_parser(__doc__)
    trained_networks.add_arguments(parser)
    args = parser.parse_args()
    nets = trained_networks.resolve(args)
    grid = nets.config.grid
    test = nets.test_set()
    masks = trained_networks.visibility_subsets(nets, test, 1, GROUND_CLEARANCE_M)
    seen = masks["seen by self"]
    for row, run, trained_with in nets.networks():
        model = trained_networks.load_network(row, run, trained_with)
        preds = predict_row(
            model, row, test, nets.config, progress=False, keep_edge_weights=len(test)
        )
        ego = {True: [], False: []}
        partner = {True: [], False: []}
        entry = 0
        for p in preds:
            if p.edge_weights is None:
                raise SystemExit(
                    f"{row.key}: the network gives no edge weights (DiscoNet rows only)"
                )
            frame, n = test.frame_labels(p.dataset_index), len(p.boxes)
            h, w = p.edge_weights.shape[-2:]
            for i in range(n):
                boxes, vis = frame.boxes_of(i), seen[entry]
                entry += 1
                if n < 2 or len(boxes) == 0:
                    continue
                # the grid's convention (models.bev_geometry) on the h x w message map
                cell_x = (grid.x_range_m[1] - grid.x_range_m[0]) / w
                cell_y = (grid.y_range_m[1] - grid.y_range_m[0]) / h
                col = np.floor((boxes[:, 0] - grid.x_range_m[0]) / cell_x)
                r = np.floor((boxes[:, 1] - grid.y_range_m[0]) / cell_y)
                col = np.clip(col.astype(int), 0, w - 1)
                r = np.clip(r.astype(int), 0, h - 1)
                wts = p.edge_weights[i][:, r, col]  # [n(j), G]
                others = np.delete(wts, i, axis=0).max(axis=0)
                for flag in (True, False):
                    ego[flag].append(wts[i, vis == flag])
                    partner[flag].append(others[vis == flag])
        print(f"{row.label} ({run}): entries with >= 1 partner; weight at the car's centre cell")
        for line in subset_lines(ego, partner):
            print(line)


def subset_lines(ego: dict[bool, list], partner: dict[bool, list]) -> list[str]:
    """A line per subset ("seen by self": True, "others only": False) of the ego weights and
    the largest partner weights gathered for it; "0 cars" for a subset with none (no entry with
    a partner, or no such car: `np.concatenate` of nothing failed; session 63)."""
    lines = []
    for flag, name in ((True, "seen by self"), (False, "others only")):
        e = np.concatenate([np.zeros(0), *ego[flag]])
        o = np.concatenate([np.zeros(0), *partner[flag]])
        if len(e) == 0:
            lines.append(f"  {name:13s} {0:6,d} cars")
            continue
        lines.append(
            f"  {name:13s} {len(e):6,d} cars: ego W_ii {e.mean():.3f} (median {np.median(e):.3f}),"
            f" largest partner W_ji {o.mean():.3f}; partner > ego on {100 * (o > e).mean():.1f} %"
        )
    return lines


if __name__ == "__main__":
    main()
