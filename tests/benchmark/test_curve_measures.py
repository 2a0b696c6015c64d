"""benchmarks/curve_measures.py: the pre-registered late-gain / jitter reading of val curves,
on hand-made curve.json files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from bench_fixtures import benchmark_script, write_val_curve


@pytest.fixture(scope="module")
def measures():
    with benchmark_script("curve_measures") as module:
        yield module


def write_seed(root: Path, name: str, curves: dict[str, list[float]], start: int = 10) -> Path:
    """A val_curve.py --out folder whose networks score `curves` (AP@0.5) from epoch `start`."""
    return write_val_curve(root / name, curves, start)


def test_a_student_still_climbing_is_undertrained(measures, tmp_path: Path) -> None:
    folders = [
        write_seed(tmp_path, f"seed-{s}", {"disconet": [85.0, 85.6, 86.2], "v2vnet": [86.0] * 3})
        for s in (8, 7)
    ]
    text = measures.measures_markdown(folders, "disconet", "v2vnet", (10, 11, 12))
    assert "| 8 | disconet | 85.0 | 85.6 | 86.2 | +1.2 | 0.60 |" in text
    assert "| 7 | v2vnet | 86.0 | 86.0 | 86.0 | +0.0 | 0.00 |" in text
    assert "seed 8 1/3, seed 7 1/3" in text  # only epoch 12's 86.2 >= 86.0
    assert "(a) undertrained" in text and "**holds**" in text.split("(a)")[1].split("\n")[0]
    # 0.60 >= 0.5 and >= 2 x 0: a steady climb also reads as jitter, which the note must say
    assert "**holds**" in text.split("(b)")[1]


def test_a_student_that_jumps_about_is_unstable_not_undertrained(measures, tmp_path) -> None:
    late = {"disconet": [85.0, 87.0, 85.2], "v2vnet": [86.0, 86.4, 86.2]}
    folders = [write_seed(tmp_path, f"seed-{s}", late) for s in (8, 7)]
    r = measures.reading(
        *[
            [measures.late_curve(measures.read_curves(f), "s", n, (10, 11, 12)) for f in folders]
            for n in ("disconet", "v2vnet")
        ]
    )
    assert r.undertrained is False and r.unstable is True
    assert r.gain_seeds == 0 and r.gain_seeds_needed == 2
    assert r.mean_gain == pytest.approx((0.2, 0.2))
    # the sample sd (ddof 1); ddof 0 would give 0.899
    assert r.mean_jitter[0] == pytest.approx(1.1015, abs=1e-4)


def test_three_of_four_seeds_suffice_and_three_seeds_have_no_rule(measures, tmp_path) -> None:
    climbing = {"disconet": [85.0, 85.5, 86.0], "v2vnet": [86.0] * 3}
    flat = {"disconet": [85.0, 85.0, 85.1], "v2vnet": [86.0] * 3}
    four = [write_seed(tmp_path, f"seed-{s}", climbing) for s in (8, 7, 9)]
    four.append(write_seed(tmp_path, "seed-10", flat))
    text = measures.measures_markdown(four, "disconet", "v2vnet", (10, 11, 12))
    assert "G ≥ +0.5 on 3 of 4 seeds" in text
    assert "**holds**" in text.split("(a)")[1].split("\n")[0]
    text = measures.measures_markdown(four[:3], "disconet", "v2vnet", (10, 11, 12))
    assert "no rule fixed for this many seeds" in text.split("(a)")[1].split("\n")[0]


def test_a_gain_that_rounds_to_nothing_prints_plus_zero(measures, tmp_path: Path) -> None:
    curves = {"disconet": [85.0, 85.2, 84.96], "v2vnet": [86.0, 86.0, 85.99]}
    folder = write_seed(tmp_path, "seed-8", curves)
    text = measures.measures_markdown([folder], "disconet", "v2vnet", (10, 11, 12))
    assert "| 8 | disconet | 85.0 | 85.2 | 85.0 | +0.0 |" in text
    assert "| 8 | v2vnet | 86.0 | 86.0 | 86.0 | +0.0 |" in text and "-0.0 |" not in text
    assert "Mean G: disconet -0.04, v2vnet -0.01;" in text


def test_weight_averages_are_listed_beside_the_last_epoch(measures, tmp_path) -> None:
    folder = write_seed(tmp_path, "seed-8", {"disconet": [85.0, 86.0, 85.0], "v2vnet": [86.0] * 3})
    avg = tmp_path / "seed-8-avg"
    avg.mkdir()
    doc = {"networks": {"disconet": {"12": [85.0, 75.0], "avg 10-12": [86.5, 76.0]}}}
    (avg / "curve.json").write_text(json.dumps(doc))
    text = measures.measures_markdown([folder], "disconet", "v2vnet", (10, 11, 12))
    assert "| 8 | disconet (avg 10-12) | 85.0 / 75.0 | 86.5 / 76.0 | +1.5 / +1.0 |" in text


def test_missing_network_or_epoch_is_one_line(measures, tmp_path) -> None:
    folder = write_seed(tmp_path, "seed-8", {"disconet": [85.0, 86.0], "v2vnet": [86.0] * 3})
    with pytest.raises(SystemExit, match="no network 'when2com'; scored: disconet, v2vnet"):
        measures.measures_markdown([folder], "when2com", "v2vnet", (10, 11, 12))
    with pytest.raises(SystemExit, match="disconet has no score for epoch 12"):
        measures.measures_markdown([folder], "disconet", "v2vnet", (10, 11, 12))
    with pytest.raises(SystemExit, match="no curve.json"):
        measures.read_curves(tmp_path)


def test_curves_are_read_at_0_5_and_0_7_whatever_else_they_were_scored_at(measures, tmp_path):
    """val_curve.py now scores at `eval.iou_thresholds`: a curve at (0.3, 0.5, 0.7) read its
    AP@0.3 as AP@0.5 (a review); one without 0.7 is refused, not an IndexError."""
    import json

    record = {"iou_thresholds": [0.3, 0.5, 0.7], "networks": {"d": {"1": [90.0, 80.0, 60.0]}}}
    (tmp_path / "curve.json").write_text(json.dumps(record))
    assert measures.read_curves(tmp_path) == {"d": {"1": (80.0, 60.0)}}
    record["iou_thresholds"] = [0.3, 0.5]
    (tmp_path / "curve.json").write_text(json.dumps(record))
    with pytest.raises(SystemExit, match=r"scored at IoU 0.3, 0.5; these measures read AP@0.5"):
        measures.read_curves(tmp_path)
    del record["iou_thresholds"]  # a file from before: AP@0.5, AP@0.7
    record["networks"] = {"d": {"1": [80.0, 60.0]}}
    (tmp_path / "curve.json").write_text(json.dumps(record))
    assert measures.read_curves(tmp_path) == {"d": {"1": (80.0, 60.0)}}


def test_command_line_writes_the_markdown_and_refuses_bad_epochs(tmp_path: Path) -> None:
    import subprocess
    import sys

    from bench_fixtures import SCRIPTS

    folder = write_seed(tmp_path, "seed-8", {"disconet": [85.0, 86.0, 87.0], "v2vnet": [86.0] * 3})
    script = [sys.executable, str(SCRIPTS / "curve_measures.py"), str(folder)]
    done = subprocess.run(
        [*script, "--out", str(tmp_path / "m.md")], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "m.md").read_text() == done.stdout
    assert "no rule fixed for this many seeds" in done.stdout  # one seed: (a) has no rule
    bad = subprocess.run([*script, "--epochs", "12"], capture_output=True, text=True)
    assert bad.returncode == 1
    assert bad.stderr.strip() == "--epochs '12': expected two or more whole numbers, e.g. 10,11,12"


def test_networks_named_as_val_curve_types_them(measures, tmp_path: Path) -> None:
    # val_curve.py keys each network by its ROW@RUN_DIR argument; `disconet` must find it
    # (session 34: the defaults found nothing in real curve.json files)
    folders = [
        write_seed(
            tmp_path,
            f"seed-{s}",
            {
                f"disconet@runs/curve-s{s}": [85.0, 85.6, 86.2],
                f"v2vnet@runs/curve-s{s}": [86.0] * 3,
            },
        )
        for s in (8, 7)
    ]
    text = measures.measures_markdown(folders, "disconet", "v2vnet", (10, 11, 12))
    assert "| 8 | disconet | 85.0 | 85.6 | 86.2 | +1.2 | 0.60 |" in text
    two = write_seed(tmp_path, "seed-9", {"disconet@a": [1.0] * 3, "disconet@b": [1.0] * 3})
    with pytest.raises(SystemExit, match="more than one network scored as 'disconet'"):
        measures.measures_markdown([two], "disconet", "v2vnet", (10, 11, 12))
