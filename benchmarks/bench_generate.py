"""Times `v2xsim generate` and the reader's table load.

    python benchmarks/bench_generate.py --scenes 4 --workers 2 [any `v2xsim generate` flag]

1. Generates N scenes with the given flags into a temporary folder (or --out), and prints the
   wall time, seconds a scene, scans/s, frames/s and the disk size.
2. Builds a synthetic table set of --table-scenes x --table-frames key frames (default 100 x 100
   = 10,000, the paper size) with --table-vehicles annotated vehicles a frame (no point files
   are needed to load tables) and times `V2XSim(...)` loading it (target <= 5 s).
Timings on a shared machine are noisy; run twice.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from script_args import at_least, script_parser

from v2xsim import V2XSim
from v2xsim.commands import generate as generate_cmd
from v2xsim.constants import COMPLETE_MARKER, SPLITS_FILE, TABLE_NAMES
from v2xsim.errors import UserError
from v2xsim.files import write_bytes_atomic, write_json_atomic
from v2xsim.generation import generate_dataset
from v2xsim.sources import SimSource, SyntheticSource
from v2xsim.summary import disk_bytes, summarise
from v2xsim.tables import SceneTables, assign_splits, merge_tables


def build_synthetic_tables(out: Path, scenes: int, frames: int, vehicles: int) -> float:
    """Write the 13 tables (+ splits, marker) of a synthetic dataset; returns seconds taken."""
    start = time.perf_counter()
    source = SyntheticSource(
        seed=0,
        frames=frames,
        vehicles=vehicles,
        agents_min=2,
        agents_max=5,
        points_per_vehicle=1,
        ground_points=1,
        range_m=1e9,
    )
    fragments = []
    for i in range(scenes):
        info, frame_iter = source.scene(i)
        builder = SceneTables(info, source.town, annotation_range_m=1e9)
        for frame in frame_iter:
            builder.add_frame(frame)
        fragments.append(builder.finish())
    names = [f["scene"][0]["name"] for f in fragments]
    splits = assign_splits(names, 0)
    tables = merge_tables(fragments, source.town, splits, source.town_raster())
    root = out / "v1.0-trainval"
    for name in TABLE_NAMES:
        write_json_atomic(root / f"{name}.json", tables[name])
    write_json_atomic(root / SPLITS_FILE, splits)
    write_bytes_atomic(root / COMPLETE_MARKER, b'{"complete": true, "synthetic": true}')
    return time.perf_counter() - start


def generate_and_time(args: argparse.Namespace) -> None:
    """Generate with the `v2xsim generate` flags given and print the figures."""
    source = SimSource(generate_cmd.sim_config_from_args(args))  # bad flags fail here, first
    out = args.out
    if out is None:
        out = Path(tempfile.mkdtemp(prefix="bench_generate_data_")) / "v2xsim"
    options = generate_cmd.generate_options(args, out)
    try:
        t0 = time.perf_counter()
        result = generate_dataset(source, options)
        seconds = time.perf_counter() - t0
        m = result.marker
        ran_on = "Ray" if args.backend == "ray" else f"workers {args.workers}"  # Ray: its CPUs
        print(
            f"generate: {m['scenes']} scenes, {m['frames']} frames, {m['scans']} scans, "
            f"{ran_on}: {seconds:.1f} s ({seconds / m['scenes']:.2f} s/scene, "
            f"{m['scans'] / seconds:.1f} scans/s, {m['frames'] / seconds:.1f} frames/s), "
            f"disk {disk_bytes(out) / 2**20:.1f} MiB"
        )
        t0 = time.perf_counter()
        ds = V2XSim(args.version, out)
        print(f"reader: loaded {len(ds.sample)} samples in {time.perf_counter() - t0:.2f} s")
        print("\n".join(summarise(ds).lines()))
    finally:
        if args.out is None:
            if args.keep:
                print(f"kept the dataset in {out}")
            else:
                shutil.rmtree(out.parent, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = script_parser(__doc__)
    generate_cmd.add_arguments(parser)
    parser.add_argument("--keep", action="store_true", help="keep the generated dataset")
    parser.add_argument("--skip-generate", action="store_true")
    parser.add_argument("--table-scenes", type=at_least(1), default=100)
    parser.add_argument("--table-frames", type=at_least(1), default=100)
    parser.add_argument("--table-vehicles", type=at_least(0), default=50)
    parser.set_defaults(scenes=2, out=None)
    for action in parser._actions:  # the defaults differ from `v2xsim generate`'s
        if action.dest == "scenes":
            action.help = "scenes to generate (default 2)"
        elif action.dest == "out":
            action.help = "dataset folder (default: a temporary one, removed unless --keep)"
    args = parser.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_generate_"))
    try:
        if not args.skip_generate:
            generate_and_time(args)
        tables = tmp / "tables"
        build_s = build_synthetic_tables(
            tables, args.table_scenes, args.table_frames, args.table_vehicles
        )
        size = disk_bytes(tables)
        t0 = time.perf_counter()
        ds = V2XSim("v1.0-trainval", tables)
        load_s = time.perf_counter() - t0
        print(
            f"tables: synthetic {len(ds.sample)} samples, {len(ds.sample_data)} sample_data, "
            f"{len(ds.sample_annotation)} annotations, {size / 2**20:.0f} MiB JSON "
            f"(built in {build_s:.1f} s); V2XSim load {load_s:.2f} s (target <= 5 s)"
        )
    except (UserError, ValueError) as exc:  # a bad flag value, as `v2xsim generate` says it
        parser.error(str(exc))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
