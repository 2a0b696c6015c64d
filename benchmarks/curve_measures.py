"""The pre-registered reading of val curves (docs/results/cpu-kd1-val-curves/prereg.md): is a
network still improving at the end of its schedule (undertrained), or does it jump about from
epoch to epoch (unstable)? Why a script: the measures and the rule are fixed before the curves
are scored, so the reading must be a computation, not a judgement made while looking at them.

    .venv/bin/python benchmarks/curve_measures.py docs/results/cpu-kd1-val-curves/seed-{8,7} \
        --out docs/results/cpu-kd1-val-curves/measures.md

Each argument is a folder that `benchmarks/val_curve.py --out` wrote (its curve.json), one per
seed, named `seed-<n>`. Over the last epochs (default 10-12, the low learning-rate phase of
`cpu`), per network and seed: the late gain G = AP(last) - AP(first), the jitter J = the sample
sd of AP, and how many of those epochs the student scores at least the baseline. Then:
(a) undertrained if the student's G >= 0.5 on both of two seeds (on 3 of 4) and its mean G leads
the baseline's by >= 0.5; (b) unstable if the student's mean J >= 0.5 and >= 2x the baseline's.
Where a sibling `<folder>-avg/curve.json` exists (`val_curve.py --average`), its weight averages
are listed beside the last epoch, for a look that decides nothing.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from script_args import script_parser

from benchmark.report import PAPER_IOU_THRESHOLDS, signed
from v2xsim.files import write_bytes_atomic

MIN_GAIN = 0.5  #: AP@0.5 points of late gain that count as "still improving"
MIN_GAIN_LEAD = 0.5  #: how far the student's mean gain must lead the baseline's
MIN_JITTER = 0.5  #: AP@0.5 sd over the last epochs that counts as "jumps about"
JITTER_RATIO = 2.0  #: ... and how many times the baseline's it must be
#: seeds scored -> seeds whose gain must reach MIN_GAIN (the pre-registered counts)
GAIN_SEEDS_NEEDED = {2: 2, 4: 3}


@dataclass(frozen=True)
class LateCurve:
    """One network's AP@0.5 over the last epochs of one seed."""

    seed: str
    network: str
    epochs: tuple[int, ...]
    ap: tuple[float, ...]

    @property
    def gain(self) -> float:
        return self.ap[-1] - self.ap[0]

    @property
    def jitter(self) -> float:
        return float(np.std(self.ap, ddof=1))


def seed_label(folder: Path) -> str:
    """The seed of a folder named seed-8 or w-20-seed-8 ("8"); any other name is kept as it is."""
    m = re.search(r"seed-(\d+)$", folder.name)
    return m.group(1) if m else folder.name


def read_curves(folder: Path) -> dict[str, dict[str, tuple[float, float]]]:
    """network -> epoch (or "avg ..") -> (AP@0.5, AP@0.7) from `folder`/curve.json, picked by
    the file's `iou_thresholds` (files from before it was written: [0.5, 0.7]). A curve scored
    without 0.5 or 0.7 is refused in one line: its first two APs read as AP@0.5 / AP@0.7."""
    path = folder / "curve.json"
    if not path.is_file():
        raise SystemExit(f"{folder}: no curve.json (write it with benchmarks/val_curve.py --out)")
    record = json.loads(path.read_text())
    thresholds = [float(t) for t in record.get("iou_thresholds", PAPER_IOU_THRESHOLDS)]
    if 0.5 not in thresholds or 0.7 not in thresholds:
        shown = ", ".join(f"{t:g}" for t in thresholds)
        raise SystemExit(
            f"{path}: scored at IoU {shown}; these measures read AP@0.5 and AP@0.7 (score it "
            "with val_curve.py at the default eval.iou_thresholds)"
        )
    at = (thresholds.index(0.5), thresholds.index(0.7))
    return {
        n: {e: (ap[at[0]], ap[at[1]]) for e, ap in c.items()} for n, c in record["networks"].items()
    }


def find_network(curves: dict, seed: str, network: str) -> str:
    """The key of `network` in a seed's curves: the name itself, else the one network scored as
    `network@RUN_DIR[@...]` (val_curve.py names each network as it was typed, so a variant's
    settings tell it apart). SystemExit with one line when there is none or more than one."""
    if network in curves:
        return network
    typed = [name for name in curves if name.split("@", 1)[0] == network]
    if len(typed) == 1:
        return typed[0]
    what = "no network" if not typed else "more than one network scored as"
    raise SystemExit(f"seed {seed}: {what} {network!r}; scored: {', '.join(curves)}")


def late_curve(curves: dict, seed: str, network: str, epochs: tuple[int, ...]) -> LateCurve:
    scores = curves[find_network(curves, seed, network)]
    missing = [e for e in epochs if str(e) not in scores]
    if missing:
        raise SystemExit(f"seed {seed}: {network} has no score for epoch {missing[0]}")
    return LateCurve(seed, network, epochs, tuple(scores[str(e)][0] for e in epochs))


@dataclass(frozen=True)
class Reading:
    undertrained: bool | None  #: None: no rule was fixed for this many seeds
    unstable: bool
    gain_seeds: int
    gain_seeds_needed: int | None
    mean_gain: tuple[float, float]  #: student, baseline
    mean_jitter: tuple[float, float]


def reading(student: list[LateCurve], baseline: list[LateCurve]) -> Reading:
    """The pre-registered rules (a) and (b) over the seeds scored."""
    n = len(student)
    gain_seeds = sum(c.gain >= MIN_GAIN for c in student)
    needed = GAIN_SEEDS_NEEDED.get(n)
    g = (float(np.mean([c.gain for c in student])), float(np.mean([c.gain for c in baseline])))
    j = (float(np.mean([c.jitter for c in student])), float(np.mean([c.jitter for c in baseline])))
    undertrained = None if needed is None else gain_seeds >= needed and g[0] - g[1] >= MIN_GAIN_LEAD
    unstable = j[0] >= MIN_JITTER and j[0] >= JITTER_RATIO * j[1]
    return Reading(undertrained, unstable, gain_seeds, needed, g, j)


def _verdict(holds: bool | None) -> str:
    return (
        "no rule fixed for this many seeds"
        if holds is None
        else ("holds" if holds else "does not hold")
    )


def measures_markdown(
    folders: list[Path], student: str, baseline: str, epochs: tuple[int, ...]
) -> str:
    """The per-seed measures, their means and the reading, as markdown."""
    span = f"{epochs[0]}-{epochs[-1]}"
    lines = [
        f"# Late val curves: {student} against {baseline}, epochs {span} (AP@0.5, %)",
        "",
        f"| seed | network | {' | '.join(f'ep {e}' for e in epochs)} | G | J (sd) |",
        "|--:|---|" + "--:|" * (len(epochs) + 2),
    ]
    ours, theirs, wins, averages = [], [], [], []
    for folder in folders:
        seed = seed_label(folder)
        curves = read_curves(folder)
        pair = [late_curve(curves, seed, name, epochs) for name in (student, baseline)]
        ours.append(pair[0])
        theirs.append(pair[1])
        wins.append(sum(a >= b for a, b in zip(pair[0].ap, pair[1].ap, strict=True)))
        for c in pair:
            aps = " | ".join(f"{a:.1f}" for a in c.ap)
            lines.append(f"| {seed} | {c.network} | {aps} | {signed(c.gain)} | {c.jitter:.2f} |")
        avg_path = folder.with_name(folder.name + "-avg")
        if (avg_path / "curve.json").is_file():
            averages.append((seed, read_curves(avg_path)))
    r = reading(ours, theirs)
    lines += [
        "",
        f"- Epochs of {span} where {student} ≥ {baseline}: "
        + ", ".join(f"seed {c.seed} {w}/{len(epochs)}" for c, w in zip(ours, wins, strict=True))
        + ".",
        f"- Mean G: {student} {signed(r.mean_gain[0], 2)}, {baseline} {signed(r.mean_gain[1], 2)}; "
        f"{student}'s G ≥ +{MIN_GAIN} on {r.gain_seeds} of {len(ours)} seeds.",
        f"- Mean J: {student} {r.mean_jitter[0]:.2f}, {baseline} {r.mean_jitter[1]:.2f}.",
        f"- (a) undertrained ({student}'s G ≥ +{MIN_GAIN} on "
        f"{r.gain_seeds_needed if r.gain_seeds_needed is not None else '?'} of {len(ours)} seeds "
        f"and its mean G ≥ {baseline}'s + {MIN_GAIN_LEAD}): **{_verdict(r.undertrained)}**.",
        f"- (b) unstable ({student}'s mean J ≥ {MIN_JITTER} and ≥ {JITTER_RATIO:g}× "
        f"{baseline}'s): **{_verdict(r.unstable)}**.",
    ]
    if averages:
        lines += ["", "Weight averages (exploratory, decides nothing):", ""]
        lines += [
            "| seed | network | last epoch | average | average − last |",
            "|--:|---|--:|--:|--:|",
        ]
        for seed, curves in averages:
            for name, c in curves.items():
                last = c.get(str(epochs[-1]))
                for key in (k for k in c if k.startswith("avg")):
                    if last is None:
                        continue
                    lines.append(
                        f"| {seed} | {name} ({key}) | {last[0]:.1f} / {last[1]:.1f} | "
                        f"{c[key][0]:.1f} / {c[key][1]:.1f} | "
                        f"{signed(c[key][0] - last[0])} / {signed(c[key][1] - last[1])} |"
                    )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = script_parser(__doc__)
    parser.add_argument("folders", nargs="+", type=Path, help="val_curve.py --out folders")
    parser.add_argument("--student", default="disconet", help="the network asked about")
    parser.add_argument("--baseline", default="v2vnet", help="the network it is read against")
    parser.add_argument("--epochs", default="10,11,12", help="the last epochs (comma list)")
    parser.add_argument("--out", type=Path, default=None, help="also write the markdown here")
    args = parser.parse_args()
    try:
        epochs = tuple(int(e) for e in args.epochs.split(","))
    except ValueError:
        epochs = ()
    if len(epochs) < 2:
        raise SystemExit(
            f"--epochs {args.epochs!r}: expected two or more whole numbers, e.g. 10,11,12"
        )
    text = measures_markdown(args.folders, args.student, args.baseline, epochs)
    print(text, end="")
    if args.out is not None:
        write_bytes_atomic(args.out, text.encode())


if __name__ == "__main__":
    main()
