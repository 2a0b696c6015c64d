"""`v2xsim render DIR --sample TOKEN --out file.png`: BEV of every agent's points and the boxes."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from v2xsim.commands import damage_as_user_error
from v2xsim.constants import DEFAULT_DATAROOT, DEFAULT_VERSION
from v2xsim.errors import UserError
from v2xsim.files import check_output_dir
from v2xsim.reader import V2XSim
from v2xsim.rendering import render_sample_bev


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataroot", type=Path, nargs="?", default=DEFAULT_DATAROOT)
    parser.add_argument("--version", default=DEFAULT_VERSION)
    parser.add_argument(
        "--sample",
        default=None,
        help="sample token, or the sample's index in sample.json (default: 0, the first sample)",
    )
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument(
        "--agent", type=int, default=None, help="frame of this agent (default lowest)"
    )
    parser.add_argument("--range-m", type=float, default=50.0, help="half width of the picture")


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.range_m) and args.range_m > 0):  # inf reached matplotlib
        raise UserError(
            f"--range-m {args.range_m}: must be a finite number > 0 (metres from the agent to an "
            "edge)"
        )
    if args.out.is_dir():
        raise UserError(f"--out {args.out} is a folder; give the PNG file to write, e.g. bev.png")
    if args.out.suffix.lower() != ".png":
        raise UserError(f"--out {args.out}: the picture is a PNG; give a name ending in .png")
    check_output_dir(args.out.parent)  # a file in the way was a FileExistsError traceback
    with damage_as_user_error(args.dataroot, args.version):
        ds = V2XSim(version=args.version, dataroot=args.dataroot)
        token = args.sample or "0"
        if token.isdigit():  # an index: tokens are 32 hex digits
            if int(token) >= len(ds.sample):
                raise UserError(
                    f"--sample {token}: {args.dataroot} has {len(ds.sample)} samples "
                    f"(indices 0-{len(ds.sample) - 1})"
                )
            token = ds.sample[int(token)]["token"]
        if not ds.has_token("sample", token):
            raise UserError(f"no sample with token {token!r} in {args.dataroot}")
        out = render_sample_bev(
            ds, token, args.out, reference_agent=args.agent, range_m=args.range_m
        )
    print(out)
    return 0
