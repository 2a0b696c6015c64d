"""Shared by the scripts that score trained networks (select_on_val.py, bootstrap_ap.py): the
ROW@RUN_DIR arguments, the dataset they name, and each argument's Table 1 row."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from benchmark.configs import BenchConfig, get_config
from benchmark.runner import JobFactory, Row, open_dataset, plan_rows


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("networks", nargs="+", help="ROW@RUN_DIR")
    parser.add_argument("--config", default="cpu")
    parser.add_argument("--data", type=Path, default=Path("data/v2xsim"))
    parser.add_argument("--version", default="v1.0-trainval")


@dataclass(frozen=True)
class Networks:
    config: BenchConfig
    dataset: object  #: the opened v2xsim reader
    fingerprint: str  #: of the dataset
    rows: list[tuple[Row, Path]]  #: (Table 1 row, the run folder holding its checkpoint)


def resolve(args: argparse.Namespace) -> Networks:
    """The config, dataset and (row, run folder) of every ROW@RUN_DIR; SystemExit on a bad one."""
    from benchmark.cache import dataset_fingerprint

    config = get_config(args.config)
    fingerprint = dataset_fingerprint(args.data, args.version)
    by_key = {r.key: r for r in plan_rows("all", JobFactory(config, fingerprint))}
    rows = []
    for spec in args.networks:
        key, at, run = spec.partition("@")
        if not at or key not in by_key:
            raise SystemExit(
                f"bad network {spec!r}: expected ROW@RUN_DIR, ROW one of {', '.join(by_key)}"
            )
        rows.append((by_key[key], Path(run)))
    return Networks(config, open_dataset(args.data, args.version), fingerprint, rows)
