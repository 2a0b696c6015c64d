"""Learning curves on the VAL split: each epoch's weights of networks trained with
`v2xsim bench ... --keep-epochs`, scored as `v2xsim bench` scores test. Why: whether a network
is still improving at the end of its schedule, or jumps about from epoch to epoch, cannot be
read from its last checkpoint, and must not be read from test.

    v2xsim bench disconet --config cpu --seed 8 --out runs/curve-s8 --keep-epochs
    .venv/bin/python benchmarks/val_curve.py disconet@runs/curve-s8 v2vnet@runs/curve-s8 \
        --out docs/results/curve-s8

Each argument is ROW@RUN_DIR[@SECTION.FIELD=VALUE...] as in select_on_val.py. `--epochs 10,11,12`
scores only those epochs (default: every kept one); `--average 10,11,12` also scores the mean of
those epochs' weights (`benchmark.train.average_state_dicts`, BatchNorm statistics averaged
too, not re-estimated), as the row "avg 10-12". Prints one line per epoch and network (AP at
each `eval.iou_thresholds`, %: AP@0.5 / AP@0.7 by default) with a progress bar; with `--out` it
also writes curve.json, curve.md and curve.png there (atomically).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import trained_networks
from script_args import script_parser
from tqdm import tqdm

from benchmark.report import PAPER_IOU_THRESHOLDS
from benchmark.train import average_state_dicts, kept_epochs
from v2xsim.files import write_bytes_atomic

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def parse_epochs(text: str | None, option: str = "--epochs") -> tuple[int, ...] | None:
    """`--epochs 10,11,12` -> (10, 11, 12); SystemExit with one line on anything else."""
    if text is None:
        return None
    try:
        epochs = tuple(int(part) for part in text.split(","))
    except ValueError:
        epochs = ()
    if not epochs or min(epochs) < 1:
        raise SystemExit(f"{option} {text!r}: expected whole numbers >= 1 separated by commas")
    return epochs


def average_label(epochs: tuple[int, ...]) -> str:
    """The row name of a weight average: "avg 10-12" for consecutive epochs, else "avg 4,8"."""
    consecutive = list(epochs) == list(range(epochs[0], epochs[0] + len(epochs)))
    if consecutive and len(epochs) > 1:
        return f"avg {epochs[0]}-{epochs[-1]}"
    return "avg " + ",".join(map(str, epochs))


#: network -> epoch or "avg .." -> AP (%) at each IoU threshold
Curves = dict[str, dict[int | str, tuple[float, ...]]]


def _row_order(key: int | str) -> tuple[bool, int | str]:
    return isinstance(key, str), key  # the epochs in order, then the weight averages


def curve_markdown(curves: Curves, title: str) -> str:
    """A table: one row per epoch (then per weight average), the APs (%) of each network in its
    column ("58.1 / 31.0" at IoU 0.5 / 0.7)."""
    names = list(curves)
    epochs = sorted({e for c in curves.values() for e in c}, key=_row_order)
    lines = [f"# {title}", "", "| epoch | " + " | ".join(names) + " |"]
    lines.append("|--:|" + "--:|" * len(names))
    for e in epochs:
        cells = [
            " / ".join(f"{ap:.1f}" for ap in curves[n][e]) if e in curves[n] else "-" for n in names
        ]
        lines.append(f"| {e} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def curve_figure(
    curves: Curves, title: str, thresholds: tuple[float, ...] = PAPER_IOU_THRESHOLDS
) -> Figure:
    """The matplotlib Figure of `plot_curves`: val AP against epoch, a panel for each IoU
    threshold (the curves' APs, in order), one line per network, a weight average as a dashed
    level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    width = 5 * len(thresholds)
    fig, axes = plt.subplots(1, len(thresholds), figsize=(width, 4), sharex=True, squeeze=False)
    axes = axes[0]
    for k, (ax, iou) in enumerate(zip(axes, thresholds, strict=True)):
        for name, curve in curves.items():
            epochs = sorted(e for e in curve if isinstance(e, int))
            (line,) = ax.plot(epochs, [curve[e][k] for e in epochs], marker="o", label=name)
            for e in (e for e in curve if isinstance(e, str)):
                ax.axhline(curve[e][k], color=line.get_color(), ls="--", lw=1, label=f"{e}")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # epochs, never 10.25
        ax.set_xlabel("epoch")
        ax.set_ylabel(f"val AP@{iou:g} (%)")
        ax.grid(alpha=0.3)
    # one legend for both plots, below them: inside a plot ("best") it hid the early epochs
    # of the lowest curve (session 37's seed-8 picture)
    handles, labels = axes[0].get_legend_handles_labels()
    rows = len(labels)
    bottom = min(0.5, 0.03 + 0.035 * rows)
    fig.set_size_inches(width, 4 / (1 - bottom))
    fig.legend(handles, labels, loc="lower center", fontsize=8, ncol=1, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    return fig


def plot_curves(
    curves: Curves, path: Path, title: str, thresholds: tuple[float, ...] = PAPER_IOU_THRESHOLDS
) -> None:
    """`curve_figure` written to `path` (PNG) through a temporary file."""
    import matplotlib.pyplot as plt

    fig = curve_figure(curves, title, thresholds)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def main() -> None:
    parser = script_parser(__doc__)
    trained_networks.add_arguments(parser)
    trained_networks.add_val_arguments(parser)
    parser.add_argument("--epochs", default=None, help="comma list of epochs (default: all kept)")
    parser.add_argument(
        "--average", default=None, help="comma list of epochs whose mean weights are scored too"
    )
    parser.add_argument("--out", type=Path, default=None, help="write curve.{json,md,png} here")
    args = parser.parse_args()
    wanted = parse_epochs(args.epochs)
    averaged = parse_epochs(args.average, "--average")
    nets = trained_networks.resolve(args)
    config = nets.config
    plan = []  # (name, row, run, trained_with, epoch)
    for spec, (row, run, trained_with) in zip(args.networks, nets.networks(), strict=True):
        kept = kept_epochs(run, row.job.run_name)
        if not kept:
            raise SystemExit(
                f"{row.key}@{run}: no epoch snapshots under {run}/checkpoints/epochs/ "
                "(train it with `v2xsim bench ... --keep-epochs`)"
            )
        missing = sorted(set(wanted or ()).union(averaged or ()) - set(kept))
        if missing:
            raise SystemExit(
                f"{row.key}@{run}: no snapshot of epoch {missing[0]}; kept: "
                + ", ".join(map(str, kept))
            )
        name = spec  # as typed: a variant's settings tell it apart
        plan += [(name, row, run, trained_with, e) for e in (wanted or kept)]
        if averaged:
            plan.append((name, row, run, trained_with, averaged))
    val = nets.val_set()
    print(trained_networks.describe_val(val, config), flush=True)
    curves: Curves = {}
    bar = tqdm(plan, unit="snapshot", desc="val curve", file=sys.stderr)
    for name, row, run, trained_with, epoch in bar:
        if isinstance(epoch, tuple):  # the mean of these epochs' weights
            states = [
                trained_networks.load_network(row, run, trained_with, epoch=e).state_dict()
                for e in epoch
            ]
            model = trained_networks.load_network(row, run, trained_with, epoch=epoch[-1])
            model.load_state_dict(average_state_dicts(states))
            epoch = average_label(epoch)
        else:
            model = trained_networks.load_network(row, run, trained_with, epoch=epoch)
        bar.set_postfix_str(f"{row.key} epoch {epoch}")
        ap = trained_networks.ap_percent(model, row, val, config)
        curves.setdefault(name, {})[epoch] = ap
        tqdm.write(f"{name} epoch {epoch}: " + " / ".join(f"{x:.1f}" for x in ap))
    thresholds = tuple(config.eval.iou_thresholds)
    names = " / ".join(f"AP@{t:g}" for t in thresholds)
    title = f"val {names} (%) by epoch, config {config.name}, {len(val)} val frames"
    print(curve_markdown(curves, title))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        record = {
            "title": title,
            "config": config.name,
            "val_frames": len(val),
            "val_frame_stride": config.data.stride("val"),
            "iou_thresholds": list(thresholds),
            "networks": {n: {str(e): list(ap) for e, ap in c.items()} for n, c in curves.items()},
        }
        text = json.dumps(record, indent=2) + "\n"
        write_bytes_atomic(args.out / "curve.json", text.encode())
        write_bytes_atomic(args.out / "curve.md", curve_markdown(curves, title).encode())
        plot_curves(curves, args.out / "curve.png", title, thresholds)
        print(f"wrote {args.out}/curve.json, curve.md and curve.png")


if __name__ == "__main__":
    main()
