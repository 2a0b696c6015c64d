"""Score trained networks on the VAL split (never used by `v2xsim bench`, which scores test) under
plain and weighted NMS: how the `cpu` config's merge IoU and lambda_kd were chosen.

    .venv/bin/python benchmarks/select_on_val.py upper-bound@runs/cpu-all-12ep \
        lower-bound@runs/cpu-all-12ep --merge none,0.3,0.5,0.7
    .venv/bin/python benchmarks/select_on_val.py disconet@runs/cpu-150 \
        disconet@runs/kd3@train.lambda_kd=3 v2vnet@runs/cpu-150 --merge 0.5

Each argument is ROW@RUN_DIR: a row key of Table 1 or an ablation suite (e.g. `disconet`,
`sum-kd`) and the `--out` folder of the run that trained it, with a variant's training settings
after more `@`s (`disconet@runs/kd3@train.lambda_kd=3`): its checkpoint must match them. Prints AP@0.5 / AP@0.7
(%; each of `eval.iou_thresholds`) per network and post-processing. The val grids are cached under the first run's folder.
"""

from __future__ import annotations

import dataclasses

import trained_networks
from script_args import script_parser


def parse_merges(text: str) -> list[float | None]:
    """`--merge`'s comma list: each "none" (plain NMS) or a merge IoU in (0, 1]; ValueError
    naming the bad item (it was a traceback after the val cache was built; session 63)."""
    merges: list[float | None] = []
    for item in text.split(","):
        if item.strip().lower() == "none":
            merges.append(None)
            continue
        try:
            value = float(item)
        except ValueError:
            value = float("nan")
        if not 0.0 < value <= 1.0:
            raise ValueError(f"--merge {text!r}: {item!r} is neither none nor an IoU in (0, 1]")
        merges.append(value)
    return merges


def main() -> None:
    parser = script_parser(__doc__)
    trained_networks.add_arguments(parser)
    trained_networks.add_val_arguments(parser)
    parser.add_argument("--merge", default="none,0.5", help="comma list of merge IoUs or none")
    args = parser.parse_args()
    try:
        merges = parse_merges(args.merge)
    except ValueError as exc:
        parser.error(str(exc))
    nets = trained_networks.resolve(args)
    config = nets.config
    val = nets.val_set()
    print(trained_networks.describe_val(val, config))
    for row, run, trained_with in nets.networks():
        model = trained_networks.load_network(row, run, trained_with)
        figures = []
        for merge in merges:
            post = dataclasses.replace(config.eval, merge_iou=merge)
            ap = trained_networks.ap_percent(model, row, val, config, post)
            name = "plain NMS" if merge is None else f"merge {merge}"
            figures.append(f"{name}: " + " / ".join(f"{a:.1f}" for a in ap))
        print(f"{row.key} @ {run}: " + " | ".join(figures), flush=True)


if __name__ == "__main__":
    main()
