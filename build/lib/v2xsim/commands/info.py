"""`v2xsim info DIR`: scenes, frames, agents, annotations, points per scan, disk size."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from v2xsim.commands import damage_as_user_error
from v2xsim.constants import DEFAULT_DATAROOT, DEFAULT_VERSION
from v2xsim.reader import V2XSim
from v2xsim.summary import summarise


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataroot", type=Path, nargs="?", default=DEFAULT_DATAROOT)
    parser.add_argument("--version", default=DEFAULT_VERSION)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    with damage_as_user_error(args.dataroot, args.version):
        summary = summarise(V2XSim(version=args.version, dataroot=args.dataroot))
    if args.json:
        print(json.dumps(summary.to_dict(), indent=1))
    else:
        print("\n".join(summary.lines()))
    return 0
