"""`v2xsim generate`: simulate a town and write a nuScenes-format multi-agent dataset."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from v2xsim.constants import (
    DEFAULT_ANNOTATION_RANGE_M,
    DEFAULT_DATAROOT,
    DEFAULT_VERSION,
    MAX_AGENT_INDEX,
    SPLIT_NAMES,
)
from v2xsim.errors import UserError
from v2xsim.files import read_json
from v2xsim.generation import BACKENDS, GenerateOptions, generate_dataset
from v2xsim.sources import SimSource

if TYPE_CHECKING:
    from sim.config import SimConfig


def parse_agent_range(text: str) -> tuple[int, int]:
    """'2-5' -> (2, 5); '3' -> (3, 3); within 1..5 and low <= high, else a UserError."""
    parts = text.split("-")
    try:
        low, high = (int(parts[0]), int(parts[-1])) if len(parts) in (1, 2) else (0, -1)
    except ValueError:
        raise UserError(f"--agents {text!r}: expected LOW-HIGH such as 2-5") from None
    if len(parts) not in (1, 2):
        raise UserError(f"--agents {text!r}: expected LOW-HIGH such as 2-5")
    if low > high:
        raise UserError(f"--agents {text}: low ({low}) must not exceed high ({high})")
    if low < 1 or high > MAX_AGENT_INDEX:
        raise UserError(f"--agents {text}: agents must be within 1-{MAX_AGENT_INDEX}")
    return low, high


#: flag -> (config section, field, type, help); None defaults mean "keep the config's value"
SIM_FLAGS: tuple[tuple[str, str, str, type, str], ...] = (
    ("--blocks-x", "town", "blocks_x", int, "junctions along x (default 5)"),
    ("--blocks-y", "town", "blocks_y", int, "junctions along y (default 5)"),
    ("--block-length-m", "town", "block_length_m", float, "junction spacing (default 100)"),
    ("--lanes", "town", "lanes_per_direction", int, "lanes per direction (default 2)"),
    ("--vehicles", "traffic", "vehicles", int, "vehicles in the town (default 300)"),
    ("--warmup-s", "traffic", "warmup_s", float, "traffic warm-up before a scene (default 10)"),
    ("--route-source", "traffic", "route_source", str, "randomtrips (default) or random-walk"),
    ("--lidar-channels", "lidar", "channels", int, "LiDAR beams (default 32)"),
    ("--lidar-range-m", "lidar", "range_m", float, "LiDAR range (default 70)"),
    ("--lidar-points-per-second", "lidar", "points_per_second", int, "(default 250000)"),
    ("--lidar-noise-m", "lidar", "noise_stddev_m", float, "range noise std (default 0 = off)"),
    ("--lidar-dropoff", "lidar", "dropoff_general_rate", float, "random drop rate (default 0)"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--town", default="grid", help="town to simulate (default grid)")
    parser.add_argument("--scenes", type=int, default=100, help="scenes to generate (default 100)")
    parser.add_argument("--frames", type=int, default=None, help="key frames a scene (default 100)")
    parser.add_argument("--agents", default=None, help="agents a scene, LOW-HIGH (default 2-5)")
    parser.add_argument("--seed", type=int, default=None, help="seed of everything (default 0)")
    parser.add_argument(
        "--first-scene",
        type=int,
        default=0,
        help="index of the first scene (default 0): --first-scene 100 gives new scenes of the "
        "same town, none of those of a --scenes 100 dataset with the same seed",
    )
    parser.add_argument(
        "--split",
        choices=SPLIT_NAMES,
        default=None,
        help="put every scene in this split, e.g. test for a held-out set (default: about "
        "80/9/11 %% train/val/test)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_DATAROOT,
        help=f"dataset folder (default {DEFAULT_DATAROOT})",
    )
    parser.add_argument(
        "--version", default=DEFAULT_VERSION, help=f"table folder name (default {DEFAULT_VERSION})"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="scene jobs run in parallel as local processes (default 1; with --backend ray, Ray "
        "runs one job per CPU of its cluster instead)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local processes, or Ray tasks (optional extra v2xsim[ray]; ray.init() joins the "
        "cluster RAY_ADDRESS names; --out must then be storage every node sees)",
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue an interrupted run")
    mode.add_argument("--overwrite", action="store_true", help="replace a dataset in --out")
    parser.add_argument(
        "--config", type=Path, default=None, help="SimConfig JSON (flags given override it)"
    )
    parser.add_argument(
        "--annotation-range-m",
        type=float,
        default=DEFAULT_ANNOTATION_RANGE_M,
        help="annotate vehicles within this distance of an agent (default 70)",
    )
    parser.add_argument(
        "--no-buildings", action="store_true", help="an open town (no buildings, no occlusion)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    group = parser.add_argument_group("town / traffic / LiDAR options")
    for flag, _, _, kind, help_text in SIM_FLAGS:
        group.add_argument(flag, type=kind, default=None, help=help_text)


def sim_config_from_args(args: argparse.Namespace) -> SimConfig:
    """The SimConfig the flags describe (ValueError from sim names any bad value)."""
    from sim.config import SimConfig

    base = SimConfig()
    if args.config:
        try:
            base = SimConfig.from_dict(read_json(args.config))
        except (TypeError, ValueError) as exc:
            raise UserError(f"--config {args.config}: {exc}") from None
    changes: dict[str, dict[str, object]] = {"town": {}, "traffic": {}, "lidar": {}, "scene": {}}
    for flag, section, name, _, _ in SIM_FLAGS:
        value = getattr(args, flag.lstrip("-").replace("-", "_"))
        if value is not None:
            changes[section][name] = value
    if args.no_buildings:
        changes["town"]["buildings"] = False
    if args.frames is not None:
        changes["scene"]["frames"] = args.frames
    if args.agents is not None:
        low, high = parse_agent_range(args.agents)
        changes["scene"]["agents_min"], changes["scene"]["agents_max"] = low, high
    top: dict[str, object] = {
        section: dataclasses.replace(getattr(base, section), **values)
        for section, values in changes.items()
        if values
    }
    if args.seed is not None:
        top["seed"] = args.seed
    top["town_name"] = args.town
    return dataclasses.replace(base, **top)


def generate_options(args: argparse.Namespace, out_dir: Path) -> GenerateOptions:
    """The run options the flags describe, writing to `out_dir`."""
    return GenerateOptions(
        out_dir=out_dir,
        scenes=args.scenes,
        version=args.version,
        annotation_range_m=args.annotation_range_m,
        workers=args.workers,
        backend=args.backend,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
        first_scene=args.first_scene,
        only_split=args.split,
    )


def run(args: argparse.Namespace) -> int:
    if args.agents is not None:
        parse_agent_range(args.agents)  # a bad range fails before anything is built
    source = SimSource(sim_config_from_args(args))
    result = generate_dataset(source, generate_options(args, args.out))
    m = result.marker
    print(
        f"wrote {m['scenes']} scenes, {m['frames']} frames, {m['scans']} scans, "
        f"{m['annotations']} annotations to {result.out_dir} "
        f"({result.scenes_generated} scenes simulated in {result.seconds:.1f} s)",
        file=sys.stderr,
    )
    return 0
