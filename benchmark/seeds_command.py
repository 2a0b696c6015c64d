"""`v2xsim seeds`: one table over runs that differ only in `--seed` (`benchmark.seeds`).

For results already on disk, e.g. `v2xsim bench all --seed 1 --out runs/s1` beside the seed-0
run, or a seed trained one `bench METHOD` at a time; `v2xsim bench --seeds 0,1,2` writes the
same summary itself.
"""

from __future__ import annotations

import argparse


def _row_pair(text: str) -> tuple[str, str]:
    """`--compare A,B`: two row keys of the results (e.g. disconet,v2vnet)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not two row keys joined by a comma (e.g. disconet,v2vnet)"
        )
    return parts[0], parts[1]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "results",
        nargs="+",
        metavar="RESULTS",
        help="a results.json of `v2xsim bench` (or the folder holding it), or a seed's folder "
        "of one `bench METHOD --out DIR` per method; one per seed",
    )
    parser.add_argument(
        "--compare",
        type=_row_pair,
        action="append",
        default=[],
        metavar="A,B",
        help="also summarise row A - row B seed by seed, like a link of the paper's chain "
        "(e.g. my-method,disconet); repeatable",
    )
    parser.add_argument(
        "--out",
        default=None,
        help="write seeds.json, seeds.md and ap_vs_bandwidth.png (mean ± sd) into this folder",
    )


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from benchmark.seeds import summarize_seeds, summary_markdown, write_seed_summary
    from v2xsim.files import make_output_dir

    if args.out is not None:  # a bad --out fails before the table, not after it
        make_output_dir(Path(args.out))
    summary = summarize_seeds(args.results, compare=args.compare)
    print(summary_markdown(summary), flush=True)
    if args.out is not None:
        json_path, md_path, png_path = write_seed_summary(summary, args.out)
        print(f"wrote {json_path}, {md_path} and {png_path}")
    return 0
