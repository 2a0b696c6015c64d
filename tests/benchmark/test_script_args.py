"""The timing scripts under benchmarks/ refuse a bad value in one line (exit 2), as `v2xsim`
does: before session 58, `bench_evaluate.py --frames -5` printed "AP nan" and exit 0, and
`bench_models.py --methods nope` a 33-line traceback."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest
from bench_fixtures import SCRIPTS, benchmark_script


def test_at_least_takes_whole_numbers_from_the_minimum_up():
    with benchmark_script("script_args") as script_args:
        parse = script_args.at_least(1)
        assert parse("1") == 1 and parse("12") == 12
        for bad, says in (("0", "0; allowed: a whole number >= 1"), ("x", "'x' is not")):
            with pytest.raises(argparse.ArgumentTypeError, match=says):
                parse(bad)
        assert script_args.at_least(0)("0") == 0
        for bad in ("2.5", "1e3", ""):
            with pytest.raises(argparse.ArgumentTypeError, match="is not a whole number"):
                parse(bad)


def test_non_negative_metres_refuse_nan_inf_and_negatives():
    """`ap_by_visibility.py --clearance nan` made every car "others only" (session 63)."""
    with benchmark_script("script_args") as script_args:
        parse = script_args.non_negative_metres
        assert parse("0") == 0.0 and parse("0.3") == 0.3
        for bad, says in (("nan", "nan; allowed"), ("inf", "inf; allowed"), ("-1", "-1; allowed")):
            with pytest.raises(argparse.ArgumentTypeError, match=says):
                parse(bad)
        with pytest.raises(argparse.ArgumentTypeError, match="'x' is not a number"):
            parse("x")


def test_script_parser_describes_the_script_by_its_first_paragraph():
    with benchmark_script("script_args") as script_args:
        parser = script_args.script_parser("Time the thing.\n\nLonger story, not in --help.")
        assert parser.description == "Time the thing."
        assert script_args.script_parser(None).description == ""


@pytest.mark.parametrize(
    "argv, says",
    [
        (["bench_evaluate.py", "--frames", "-5"], "argument --frames: -5; allowed"),
        (["bench_postprocess.py", "--group", "0"], "argument --group: 0; allowed"),
        (["bench_sim.py", "--route-source", "bogus"], "invalid choice: 'bogus'"),
        (["bench_models.py", "--methods", "nope"], "unknown methods ['nope']; allowed: "),
        (["bench_generate.py", "--town", "town05"], "unknown town 'town05'; allowed: grid"),
        (["ap_by_visibility.py", "x@y", "--clearance", "nan"], "argument --clearance: nan;"),
    ],
)
def test_a_bad_value_is_one_line_and_exit_2(argv, says, tmp_path):
    line = _error_line(argv, tmp_path)
    assert says in line and line.startswith(f"{argv[0]}: error: ")


def _error_line(argv: list[str], cwd, **environ: str) -> str:
    """The one stderr line of benchmarks/ARGV[0] run with ARGV[1:], which must exit 2."""
    run = subprocess.run(
        [sys.executable, str(SCRIPTS / argv[0]), *argv[1:]],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
        env={**os.environ, **environ},
    )
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    return lines[0]


@pytest.mark.parametrize(
    "argv, says",
    [
        (["bench_bev.py", "--nosuch"], "unrecognized arguments: --nosuch"),  # via benchmark/
        (["feature_gap.py"], "arguments are required: networks"),  # imports torch itself
        (["ap_by_visibility.py", "x@y", "--clearance", "nan"], "--clearance: nan"),  # via trained_
    ],
)
def test_an_empty_thread_count_leaves_the_error_one_line(argv, says, tmp_path):
    """Under `OMP_NUM_THREADS=` libgomp printed "Invalid value for environment variable
    OMP_NUM_THREADS" when torch loaded, above the scripts' one-line errors (left alone in
    session 65, where `v2xsim` itself was fixed); `script_args` now unsets it first."""
    assert says in _error_line(argv, tmp_path, OMP_NUM_THREADS="")


@pytest.mark.parametrize(
    ("flags", "ran_on"), [(["--workers", "2"], "workers 2:"), (["--backend", "ray"], "Ray:")]
)
def test_bench_generate_says_where_the_scenes_ran(flags, ran_on):
    """Under --backend ray, Ray runs a job per CPU whatever --workers says: the line says Ray."""
    if "ray" in flags:
        pytest.importorskip("ray")
    run = subprocess.run(
        [
            sys.executable, str(SCRIPTS / "bench_generate.py"), "--scenes", "2", "--frames", "2",
            "--no-progress", "--table-scenes", "1", "--table-frames", "2", *flags,
        ],
        capture_output=True, text=True,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert "generate: 2 scenes, 4 frames, " in run.stdout and ran_on in run.stdout
