"""`v2xsim bench`: train and score DiscoNet and the baselines (paper Tables 1-3).

Thin layer over `benchmark.runner`; heavy imports happen inside `run` so that every other
`v2xsim` subcommand stays fast (the CLI imports this module to build its parser).
"""

from __future__ import annotations

import argparse

from benchmark.plugins import add_plugin_argument

#: targets that are not a single registered method (`models.registry.RESERVED_NAMES`)
SUITES = ("all", "ablation-fusion", "ablation-kd", "compression")
CONFIG_NAMES = ("smoke", "demo", "cpu", "paper")
#: the splits `--eval-split` scores (`benchmark.runner.EVAL_SPLITS`)
EVAL_SPLITS = ("test", "val")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "target",
        metavar="METHOD",
        help="a registered method (e.g. disconet, v2vnet, lower-bound) or one of: "
        + ", ".join(SUITES),
    )
    parser.add_argument(
        "--config",
        default="cpu",
        help="benchmark config: " + " | ".join(CONFIG_NAMES) + " (default: cpu)",
    )
    parser.add_argument(
        "--data", default=None, help="dataset root (default: v2xsim's default dataroot)"
    )
    parser.add_argument("--version", default=None, help="dataset version (default: v1.0-trainval)")
    parser.add_argument("--out", default=None, help="output folder (default: data/bench/<config>)")
    add_plugin_argument(parser, "repeatable (docs/models.md)")
    parser.add_argument(
        "--eval-data",
        default=None,
        metavar="DIR",
        help="score on this dataset's test scenes instead of --data's (e.g. 100 new scenes "
        "from `v2xsim generate --first-scene 100 --split test`); the networks still train on "
        "--data, and the results go to <out>/<target>-eval-<its fingerprint>",
    )
    parser.add_argument(
        "--eval-split",
        choices=EVAL_SPLITS,
        default="test",
        help="the split scored (default test); val, to choose a setting without looking at test, "
        "writes <out>/<target>-val",
    )
    parser.add_argument(
        "--seed", type=int, default=None, help="seed for weights and data order (default 0)"
    )
    parser.add_argument(
        "--seeds",
        type=_seed_list,
        default=None,
        metavar="LIST",
        help="train and score once per seed (e.g. 0,1,2) into <out>/seed-<n>, then write the "
        "mean, spread and the paper's ordering per seed to <out>/<target>/seeds.md",
    )
    add_set_argument(
        parser,
        "change one field of the config, e.g. --set train.lambda_kd=1 --set "
        "train.kd_layers=M1,M2 (repeatable; the variant's checkpoints need their own --out, "
        "which defaults to data/bench/<config>-<fingerprint>)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="networks trained at once, each in its own process with cores/N threads "
        "(default: 2 on a CPU with 2+ cores, 1 on a GPU or under torchrun)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="resume interrupted trainings from their last checkpoint",
    )
    parser.add_argument(
        "--keep-epochs",
        action="store_true",
        help="keep each epoch's weights of the networks trained here, under "
        "<out>/checkpoints/epochs/ (for a learning curve: benchmarks/val_curve.py)",
    )


def add_set_argument(parser: argparse.ArgumentParser, help_text: str) -> None:
    """`--set SECTION.FIELD=VALUE` (repeatable) into `args.overrides`, as `v2xsim bench` takes
    it (`benchmark.configs.with_overrides`)."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help=help_text,
    )


def _seed_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected whole numbers separated by commas, e.g. 0,1,2"
        ) from None


def run(args: argparse.Namespace) -> int:
    from benchmark.runner import run_bench, run_bench_seeds
    from benchmark.train import teardown_distributed

    options = dict(
        target=args.target,
        config_name=args.config,
        dataroot=args.data,
        version=args.version,
        out_dir=args.out,
        resume=args.resume,
        log=lambda line: print(line, flush=True),
        overrides=args.overrides,
        jobs=args.jobs,
        keep_epochs=args.keep_epochs,
        eval_data=args.eval_data,
        eval_split=args.eval_split,
        plugins=args.plugins,
    )
    if args.seeds is not None and args.seed is not None:
        raise ValueError("--seed and --seeds: give one of them")
    if args.seeds is not None:
        rc = run_bench_seeds(seeds=args.seeds, **options)
    else:
        rc = run_bench(seed=0 if args.seed is None else args.seed, **options)
    teardown_distributed()  # under torchrun, after a run that ended well (not on an error)
    return rc
