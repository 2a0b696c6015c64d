"""`v2xsim validate DIR`: check a dataset's tables, tokens and files; non-zero exit on problems."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from v2xsim.constants import DEFAULT_DATAROOT, DEFAULT_VERSION
from v2xsim.validation import validate_dataset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataroot", type=Path, nargs="?", default=DEFAULT_DATAROOT)
    parser.add_argument("--version", default=DEFAULT_VERSION)
    parser.add_argument(
        "--no-points", action="store_true", help="check point file sizes only, not their values"
    )


def run(args: argparse.Namespace) -> int:
    problems = validate_dataset(args.dataroot, args.version, check_points=not args.no_points)
    for line in problems:
        print(line)
    if problems:
        n = problems.total
        print(f"{args.dataroot}: {n} problem{'' if n == 1 else 's'}", file=sys.stderr)
        return 1
    print(f"{args.dataroot}: valid")
    return 0
