"""`v2xsim bench` end to end on a tiny generated dataset, and its one-line errors."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bench_fixtures import TABLE1_NETWORKS
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from benchmark.detections_file import read_detections
from benchmark.evaluate import evaluate_detections, subset_matches
from benchmark.plots import PARTNER_CELL_COLOUR, PARTNER_COLOUR
from benchmark.report import signed
from v2xsim import V2XSim
from v2xsim.cli import main
from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SyntheticSource

SCRIPTS = Path(__file__).resolve().parents[2] / "benchmarks"


def _script(name: str, *args: str) -> str:
    """benchmarks/NAME.py run with `args`: its stdout (it must succeed)."""
    command = [sys.executable, str(SCRIPTS / f"{name}.py"), *map(str, args)]
    run = subprocess.run(command, capture_output=True, text=True)
    assert run.returncode == 0, f"{name}.py exited {run.returncode}:\n{run.stderr[-3000:]}"
    return run.stdout


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("data") / "v2xsim"
    generate_dataset(
        # a 20 m LiDAR reach in the 64 m crop: some cars only another agent sees
        SyntheticSource(seed=0, frames=3, range_m=20.0),
        GenerateOptions(out_dir=root, scenes=10, progress=False),
    )
    return root


def _bench(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["bench", *args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def _axes_right_edge(image: np.ndarray) -> int:
    """The pixel column of a picture's axes' right spine: the last column as dark as the
    spines for most of their height (the legend beside the axes has a light frame)."""
    dark = (image.sum(axis=-1) < 0.3).sum(axis=0)
    return int(np.flatnonzero(dark > 0.5 * dark.max())[-1])


@pytest.mark.slow  # (it sat on the helper above, where it marked nothing)
def test_bench_all_smoke_end_to_end(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench"
    rc, stdout, err = _bench(
        capsys, "all", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)
    )
    assert rc == 0, err
    assert "config 'smoke'" in stdout and "training budget per network" in stdout
    assert "(2 at a time, 1 thread each)" in stdout  # the default on this 2-core CPU
    assert "precision: float32 on " in stdout  # smoke does not ask for bfloat16
    doc = json.loads((out / "all" / "results.json").read_text())
    assert doc["config_name"] == "smoke" and doc["config"]["grid"]["cell_m"] == 2.0
    labels = [r["label"] for r in doc["results"]]
    assert labels == [
        "Upper-bound",
        "Upper-bound + late",
        "When2com*",
        "When2com",
        "Who2com*",
        "Who2com",
        "V2VNet",
        "DiscoNet",
        "DiscoNet(16)",
        "Lower-bound + late",
        "Lower-bound",
    ]
    by_label = {r["label"]: r for r in doc["results"]}
    assert by_label["Lower-bound"]["bytes_per_frame"] == 0
    assert by_label["Upper-bound"]["bytes_per_frame"] > 0 and by_label["Upper-bound"]["early"]
    assert (
        by_label["DiscoNet(16)"]["bytes_per_frame"] * 16 == by_label["DiscoNet"]["bytes_per_frame"]
    )
    assert by_label["V2VNet"]["bytes_per_frame"] > by_label["DiscoNet"]["bytes_per_frame"]
    # upper-bound + late is early AND late (paper Table 1): it sends its points and its boxes
    up_late, low_late = by_label["Upper-bound + late"], by_label["Lower-bound + late"]
    assert up_late["early"] and up_late["late"] and not up_late["intermediate"]
    assert not low_late["early"] and low_late["late"]
    boxes_sent = round(up_late["extra"]["mean_boxes_per_agent"])
    assert (
        up_late["bytes_per_frame"] == by_label["Upper-bound"]["bytes_per_frame"] + 24 * boxes_sent
    )
    for r in doc["results"]:
        assert r["ap_50"] is None or 0.0 <= r["ap_50"] <= 1.0
    # every row is also scored on the cars only other agents see (benchmark.visibility)
    hidden = {r["extra"]["others_only_cars"] for r in doc["results"]}
    assert len(hidden) == 1 and 0 < hidden.pop()
    for r in doc["results"]:
        assert set(r["extra"]["ap_others_only"]) == {"0.5", "0.7"}
    md = (out / "all" / "results.md").read_text()
    assert "DiscoNet(16)" in md and "AP@0.5" in md and "| Others only AP@0.5 |" in md
    # Table 1 says how the paper's ordering fared on this run, in the file and on the screen
    for text in (md, stdout):
        assert "| DiscoNet ≥ V2VNet |" in text and "| When2com* ≥ Lower-bound |" in text
        assert "of the lower-bound → upper-bound gap at AP@0.5 (the paper: 83 %)" in text
    for picture in ("ap_vs_bandwidth.png", "bev_disconet.png", "edge_weights_disconet.png"):
        assert (out / "all" / picture).stat().st_size > 1000
    # a collaborating row's BEV shows the cells only partners' points fill; the lower-bound's not
    partner_cells = np.array(to_rgb(PARTNER_CELL_COLOUR))
    partners = np.array(to_rgb(PARTNER_COLOUR))
    for row, cells, marks in (
        ("disconet", True, True),
        ("upper-bound", True, True),
        ("lower-bound+late", False, True),  # partners' boxes, not their points
        ("lower-bound", False, False),
    ):
        image = imread(out / "all" / f"bev_{row}.png")[..., :3]
        axes = image[:, : _axes_right_edge(image)]  # the cells, not the legend's patch of them
        blue = int((np.abs(axes - partner_cells) < 0.02).all(axis=-1).sum())
        assert (blue > 100) == cells, (row, blue)
        # the triangles, or the legend's (the smoke grid's 64 m may leave the partners outside)
        assert ((np.abs(image - partners) < 0.05).all(axis=-1).sum() > 10) == marks, row
    assert (out / "all" / "bev_upper-bound+late.png").is_file()  # every row has its BEV
    weights = sorted(p.name for p in (out / "all").glob("edge_weights_*.png"))
    assert weights == ["edge_weights_disconet-r16.png", "edge_weights_disconet.png"]
    # every row's detections file, re-scored without the networks, gives the row's AP exactly
    for r in doc["results"]:
        run = read_detections(out / "all" / f"detections_{r['extra']['row']}.json")
        assert run.row == r["extra"]["row"] and len(run.entries) == r["extra"]["entries"]
        ap = evaluate_detections(run.detections, run.ground_truths, (0.5, 0.7))
        assert ap == {0.5: r["extra"]["ap"]["0.5"], 0.7: r["extra"]["ap"]["0.7"]}
        masks = [e.others_only for e in run.entries]
        hidden_ap = subset_matches(run.detections, run.ground_truths, masks, (0.5, 0.7))
        assert {str(t): c.ap for t, (_, c) in hidden_ap.items()} == r["extra"]["ap_others_only"]
        assert all(e.agent >= 1 and len(e.sample_token) == 32 for e in run.entries)
    # every file is as readable as the umask allows: the checkpoints and cache were 0600
    # (tempfile.mkstemp), so no one else could reuse a shared run's networks (session 52)
    umask = os.umask(0)
    os.umask(umask)
    modes = {p.relative_to(out).parts[0]: p.stat().st_mode & 0o777 for p in out.rglob("*.*")}
    assert set(modes) == {"all", "cache", "checkpoints"}
    assert set(modes.values()) == {0o666 & ~umask}
    # who2com shares when2com's trained weights: no separate checkpoint
    ckpts = sorted(p.stem for p in (out / "checkpoints").glob("*.pt"))
    assert ckpts == sorted(TABLE1_NETWORKS)

    # a second command reuses every checkpoint (disconet and its teacher), trains nothing
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "checkpoints").glob("*.pt")}
    rc, stdout, err = _bench(
        capsys, "disconet", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)
    )
    assert rc == 0, err
    assert "upper-bound: reused" in stdout and "disconet: reused" in stdout
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    single = json.loads((out / "disconet" / "results.json").read_text())
    assert [r["label"] for r in single["results"]] == ["Upper-bound", "DiscoNet"]
    for row in single["results"]:  # same weights, same score
        assert (row["ap_50"], row["ap_70"]) == (
            by_label[row["label"]]["ap_50"],
            by_label[row["label"]]["ap_70"],
        )
    # a run that only rescores reports the training it scores (from the checkpoints), not
    # itself: the networks were trained two at a time with one thread each, in so many seconds
    first, again = doc["meta"], single["meta"]
    assert again["threads_per_job"] == first["threads_per_job"] == 1
    assert again["network_threads"] == {"upper-bound": 1, "disconet": 1}
    assert again["network_precision"] == {"upper-bound": "float32", "disconet": "float32"}
    assert set(again["network_machine"]) == {"upper-bound", "disconet"}
    # which code trained each network (in its checkpoint, trained in worker processes) and
    # which code scored them: here the same checkout
    from v2xsim.provenance import package_version, source_revision

    assert first["v2xsim"] == again["v2xsim"] == package_version()
    assert first["source_revision"] == again["source_revision"] == source_revision()
    assert again["network_revision"] == {n: source_revision() for n in ("upper-bound", "disconet")}
    for name in ("upper-bound", "disconet"):
        assert again["train_seconds"][name] == pytest.approx(first["train_seconds"][name], rel=0.2)
        assert again["train_seconds"][name] > 0
    for row in single["results"]:  # and each row says how long its network trained
        assert row["extra"]["train_seconds"] == again["train_seconds"][row["extra"]["row"]]

    # the paper's V2VNet row (the reference code's zero state) trains beside Table 1's networks
    # in the same --out, and leaves their checkpoints valid (a model setting would not)
    rc, stdout, err = _bench(
        capsys, "v2vnet-zero-state", "--config", "smoke", "--data", str(tiny_dataset),
        "--out", str(out),
    )  # fmt: skip
    assert rc == 0, err
    assert "v2vnet-zero-state ignores the config here: model.v2v_hidden='own' -> 'zeros'" in stdout
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    zero = json.loads((out / "v2vnet-zero-state" / "results.json").read_text())["results"]
    assert [r["label"] for r in zero] == ["V2VNet (zero state)"]
    assert zero[0]["bytes_per_frame"] == by_label["V2VNet"]["bytes_per_frame"]
    assert (out / "checkpoints" / "v2vnet-zero-state.pt").is_file()

    # the same --out with another config: a clear one-line error about the checkpoint
    rc, _, err = _bench(
        capsys, "lower-bound", "--config", "cpu", "--data", str(tiny_dataset), "--out", str(out)
    )
    assert rc == 2 and "trained with config 'smoke'" in err and len(err.strip().splitlines()) == 1

    # the per-subset script scores the same networks: its "all" AP is the table's
    run = _script(
        "ap_by_visibility", f"upper-bound@{out}", f"lower-bound@{out}",
        "--config", "smoke", "--data", tiny_dataset, "--samples", "20",
    )  # fmt: skip
    hidden = by_label["Lower-bound"]["extra"]["others_only_cars"]
    assert f"others only {hidden:,}" in run and f"others only ({hidden:,} cars)" in run
    all_part = run.split("\nseen by self")[0]
    for label in ("Upper-bound", "Lower-bound"):
        ap = by_label[label]["ap_50"]
        assert f"{label:22s} AP@0.5: {100 * ap:.1f} [" in all_part
    assert "Upper-bound - Lower-bound: AP@0.5:" in run

    # When2com's threshold sweep: at the config's 0.2 it scores what the table says; at 0 it
    # keeps every partner pair (the training-time soft attention)
    script = SCRIPTS / "when2com_threshold.py"
    base = ["--config", "smoke", "--data", str(tiny_dataset), "--samples", "20"]
    run = _script(
        "when2com_threshold", f"when2com-pose-aware@{out}", "--thresholds", "0.2,0", *base
    )
    at_default, at_zero = run.split("\nthreshold 0.2: ")[1].split("\nthreshold 0: ")
    ap = by_label["When2com*"]["ap_50"]
    assert f"  all          AP@0.5: {100 * ap:.1f} [" in at_default
    assert at_zero.startswith("100.0 % of partner pairs kept") and "vs 0.2)" in at_zero
    bad = subprocess.run(
        [sys.executable, str(script), f"lower-bound@{out}", *base], capture_output=True, text=True
    )
    assert bad.returncode != 0 and "is not a When2com network" in bad.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["no-such-method", "--config", "smoke"],
            "unknown method 'no-such-method'; allowed: lower-bound",
        ),
        (
            ["disconet", "--config", "huge"],
            "unknown config 'huge'; allowed: smoke, demo, cpu, paper",
        ),
        (
            ["disconet", "--config", "smoke", "--set", "train.nope=1"],
            "train has no field 'nope'; allowed: epochs",
        ),
        (["disconet", "--config", "smoke", "--jobs", "0"], "--jobs 0: expected a whole number"),
        (
            ["ablation-fusion", "--config", "smoke", "--set", "train.kd_layers=()"],
            "train.kd_layers=() distils nothing",
        ),
    ],
)
def test_bad_method_or_config(
    args: list[str], message: str, tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "bench"
    rc, _, err = _bench(capsys, *args, "--data", str(tiny_dataset), "--out", str(out))
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # a refused plan left an empty --out folder (session 64)


def test_the_help_names_every_config() -> None:
    from benchmark.command import CONFIG_NAMES
    from benchmark.configs import CONFIGS

    assert CONFIG_NAMES == tuple(CONFIGS)  # command.py keeps its own list: the CLI starts fast


def test_demo_config_trains_and_scores_its_own_grid(
    tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    """`make demo`'s config, cut to two steps: its 64 x 64 grid and level-1 fusion run through."""
    out = tmp_path / "demo"
    rc, stdout, err = _bench(
        capsys,
        *("disconet", "--config", "demo", "--data", str(tiny_dataset), "--out", str(out)),
        *("--set", "train.epochs=1", "--set", "train.steps_per_epoch=2"),
        *("--set", "train.milestones=(1,)", "--set", "data.max_test_frames=2"),
    )
    assert rc == 0, err
    assert "precision: float32" in stdout  # demo never asks for bfloat16: the same steps anywhere
    (results,) = out.glob("disconet-*/results.json")
    doc = json.loads(results.read_text())
    assert doc["config"]["name"] == "demo" and doc["config"]["grid"]["cell_m"] == 1.0
    rows = {row["method"]: row for row in doc["results"]}
    # the message: the 1/2 map of a 64 x 64 grid (32 x 32 cells of 2 m) x 16 float32 channels
    assert rows["disconet"]["bytes_per_frame"] == 32 * 32 * 16 * 4


def test_out_under_a_dangling_link_is_one_line(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    """A `runs` link to a deleted folder once gave a FileExistsError traceback."""
    (tmp_path / "runs").symlink_to(tmp_path / "gone")
    out = tmp_path / "runs" / "x"
    rc, _, err = _bench(
        capsys, "lower-bound", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)
    )
    assert rc == 2 and "which does not exist" in err and len(err.strip().splitlines()) == 1


def test_out_at_a_file_is_refused_before_the_config_is_printed(
    tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "r1.png"
    out.write_bytes(b"png")
    rc, stdout, err = _bench(
        capsys, "lower-bound", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)
    )
    assert rc == 2 and f"--out {out} is a file" in err and len(err.strip().splitlines()) == 1
    assert "config smoke:" not in stdout
    # a file where the results folder goes: a FileExistsError traceback after the training
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "lower-bound").write_text("x")
    rc, stdout, err = _bench(
        capsys, "lower-bound", "--config", "smoke", "--data", str(tiny_dataset),
        "--out", str(tmp_path / "bench"),
    )  # fmt: skip
    assert rc == 2 and err.strip().endswith(
        "lower-bound is a file, where the results folder goes; move it"
    )
    assert "trained in" not in stdout and len(err.strip().splitlines()) == 1


def test_an_override_that_repeats_the_config_is_no_variant() -> None:
    """`--set eval.merge_iou=None` on smoke (its own value) wrote `disconet-39cdbf27/`."""
    from benchmark.runner import results_folder

    assert results_folder(Path("o"), "disconet", "smoke", ["eval.merge_iou=None"]).name == (
        "disconet"
    )
    assert results_folder(Path("o"), "disconet", "smoke", ["eval.merge_iou=0.3"]).name.startswith(
        "disconet-"
    )


def test_unfinished_trainings_are_refused_before_anything_trains(
    tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    """Without --resume, an unfinished checkpoint was refused only in its turn: after the
    networks before it had trained, or beside those the other worker had started (session 63)."""
    import torch

    out = tmp_path / "b"
    common = ["--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)]
    rc, _, err = _bench(capsys, "lower-bound", *common)
    assert rc == 0, err
    path = out / "checkpoints" / "lower-bound.pt"
    ckpt = torch.load(path, weights_only=False)
    ckpt["epoch"] -= 1  # as a run killed in its last epoch leaves it
    torch.save(ckpt, path)
    rc, _, err = _bench(capsys, "all", *common, "--jobs", "2")
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "holds unfinished trainings: lower-bound (" in err and "rerun with --resume" in err
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["lower-bound.pt"]


def test_a_missing_dataset_leaves_no_output_folder(tmp_path: Path, capsys) -> None:
    out = tmp_path / "runs" / "x"
    rc, _, err = _bench(
        capsys,
        "lower-bound",
        "--config",
        "smoke",
        "--data",
        str(tmp_path / "none"),
        "--out",
        str(out),
    )
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "runs").exists()


@pytest.mark.slow
def test_set_runs_a_variant_of_the_config(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "variant"
    args = ["lower-bound", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)]
    sets = ["train.epochs=2", "eval.nms_iou=0.1", "eval.iou_thresholds=(0.3,0.5)"]
    rc, stdout, err = _bench(capsys, *args, *(x for s in sets for x in ("--set", s)))
    assert rc == 0, err
    assert "overrides: train.epochs=2, eval.nms_iou=0.1, eval.iou_thresholds=(0.3, 0.5)" in stdout
    (results,) = out.glob("lower-bound-*/results.json")  # never over the plain config's
    doc = json.loads(results.read_text())
    assert doc["config"]["train"]["epochs"] == 2 and doc["config"]["eval"]["nms_iou"] == 0.1
    # the table, the log line and the picture show the thresholds scored, not 0.5 / 0.7
    assert re.search(r"Lower-bound: AP@0\.3 [\d.]+, AP@0\.5 [\d.]+, ", stdout), stdout
    table = (results.parent / "results.md").read_text()
    assert "| Late | AP@0.3 | AP@0.5 | Others only AP@0.3 |" in table and "AP@0.7" not in table
    assert (results.parent / "ap_vs_bandwidth.png").is_file()
    # the plain smoke config does not take the variant's checkpoints
    rc, _, err = _bench(capsys, *args)
    assert (
        rc == 2
        and "trained with other settings of config 'smoke'" in err
        and len(err.strip().splitlines()) == 1
    )


def test_missing_or_broken_dataset(tmp_path: Path, capsys, tiny_dataset: Path) -> None:
    rc, out, err = _bench(
        capsys, "disconet", "--config", "smoke", "--data", str(tmp_path / "nothing")
    )
    assert rc == 2 and "no dataset at" in err and len(err.strip().splitlines()) == 1
    assert out == ""  # the mistake alone, not after a screen of the config (session 48)
    broken = tmp_path / "broken"
    (broken / "v1.0-trainval").mkdir(parents=True)
    for f in (tiny_dataset / "v1.0-trainval").iterdir():
        if f.name != "sample_data.json":
            (broken / "v1.0-trainval" / f.name).write_bytes(f.read_bytes())
    rc, _, err = _bench(
        capsys, "disconet", "--config", "smoke", "--data", str(broken), "--out", str(tmp_path / "o")
    )
    assert rc == 2 and str(broken) in err and len(err.strip().splitlines()) == 1


def test_a_held_out_dataset_cannot_be_benched_and_says_how_to_score_it(
    tmp_path: Path, capsys
) -> None:
    held, out = tmp_path / "held-out", tmp_path / "o"
    generate_dataset(
        SyntheticSource(seed=0, frames=2),
        GenerateOptions(out_dir=held, scenes=2, only_split="test", progress=False),
    )
    rc, _, err = _bench(
        capsys, "lower-bound", "--config", "smoke", "--data", str(held), "--out", str(out)
    )
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"dataset {held} has no train scenes" in err and "--eval-data" in err
    assert not (out / "cache").exists()  # refused before caching anything


@pytest.mark.slow
def test_seeds_trains_each_seed_and_summarises(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "seeds"
    args = ["lower-bound", "--config", "smoke", "--data", str(tiny_dataset)]
    rc, stdout, err = _bench(capsys, *args, "--out", str(out), "--seeds", "0,1")
    assert rc == 0, err
    assert "seed 1 (2 of 2)" in stdout and "The paper's ordering" not in stdout  # no chain
    assert sorted(p.name for p in out.iterdir()) == ["cache", "lower-bound", "seed-0", "seed-1"]
    assert not (out / "seed-0" / "cache").exists()  # one cache for every seed
    doc = json.loads((out / "lower-bound" / "seeds.json").read_text())
    picture = out / "lower-bound" / "ap_vs_bandwidth.png"  # the means with their spread
    assert picture.stat().st_size > 1000 and f"and {picture}" in stdout
    assert doc["seeds"] == [0, 1] and [r["key"] for r in doc["rows"]] == [
        "lower-bound",
        "lower-bound+late",
    ]
    per_seed = [
        json.loads((out / f"seed-{s}" / "lower-bound" / "results.json").read_text()) for s in (0, 1)
    ]
    assert [d["meta"]["seed"] for d in per_seed] == [0, 1]
    assert doc["rows"][0]["ap_50"] == [d["results"][0]["ap_50"] for d in per_seed]
    # seed 1 of --seeds is the network `--seed 1` trains: same score
    rc, _, err = _bench(capsys, *args, "--out", str(tmp_path / "one"), "--seed", "1")
    assert rc == 0, err
    alone = json.loads((tmp_path / "one" / "lower-bound" / "results.json").read_text())
    assert [r["extra"]["ap"] for r in alone["results"]] == [
        r["extra"]["ap"] for r in per_seed[1]["results"]
    ]
    import torch

    ckpt = [
        torch.load(p / "checkpoints" / "lower-bound.pt", weights_only=False)
        for p in (out / "seed-0", out / "seed-1", tmp_path / "one")
    ]
    assert ckpt[1]["epoch_losses"] == ckpt[2]["epoch_losses"] != ckpt[0]["epoch_losses"]
    assert all(torch.equal(v, ckpt[2]["model"][k]) for k, v in ckpt[1]["model"].items())
    # again: every seed's network is reused
    rc, stdout, err = _bench(capsys, *args, "--out", str(out), "--seeds", "0,1")
    assert rc == 0, err
    assert stdout.count("lower-bound: reused") == 2


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seeds", "0,0"], "--seeds 0,0: expected distinct whole numbers in [0, 2**32)"),
        (["--seeds", "0,1", "--seed", "1"], "--seed and --seeds: give one of them"),
        # --seeds refused negatives while --seed -1 trained (torch wraps it to 2**64 - 1)
        (["--seed", "-1"], "--seed -1: expected a whole number in [0, 2**32)"),
        # "Overflow when unpacking long long", after the cache was built (session 57)
        (["--seed", str(10**20)], f"--seed {10**20}: expected a whole number in [0, 2**32)"),
        (["--seeds", f"0,{2**32}"], f"--seeds 0,{2**32}: expected distinct whole numbers in"),
    ],
)
def test_bad_seeds(extra: list[str], message: str, tiny_dataset: Path, capsys) -> None:
    rc, _, err = _bench(capsys, "lower-bound", "--config", "smoke", *extra)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_ablation_fusion_smoke_writes_table_three(
    tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "t3"
    rc, stdout, err = _bench(
        capsys,
        "ablation-fusion",
        "--config",
        "smoke",
        "--data",
        str(tiny_dataset),
        "--out",
        str(out),
    )
    assert rc == 0, err
    assert len(list((out / "checkpoints").glob("*.pt"))) == 15  # 14 networks + the teacher
    md = (out / "ablation-fusion" / "results.md").read_text()
    assert md.startswith("# v2xsim benchmark: collaboration strategies without and with KD")
    header = "| Collaboration strategy | No fusion | Sum | Average | Weighted Average | Max | Cat | DiscoNet |"
    assert header in md
    assert "| Gain (points) |" in md and "| Gain (%) |" in md
    assert (out / "ablation-fusion" / "kd_gain.png").stat().st_size > 1000
    doc = json.loads((out / "ablation-fusion" / "results.json").read_text())
    assert len(doc["results"]) == 14


@pytest.mark.slow
def test_compression_smoke_gives_the_trade_off(tiny_dataset: Path, tmp_path: Path, capsys) -> None:
    """Paper Fig. 5: DiscoNet at each ratio the message allows, beside V2VNet and the bounds."""
    out = tmp_path / "fig5"
    rc, stdout, err = _bench(
        capsys, "compression", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)
    )
    assert rc == 0, err
    doc = json.loads((out / "compression" / "results.json").read_text())
    labels = [r["label"] for r in doc["results"]]
    ratios = (2, 4, 8, 16, 32)  # smoke's message has 32 channels
    assert labels == [
        "Upper-bound", "V2VNet", "DiscoNet", *(f"DiscoNet({r})" for r in ratios), "Lower-bound",
    ]  # fmt: skip
    sent = {r["label"]: r["bytes_per_frame"] for r in doc["results"]}
    for r in ratios:
        assert sent[f"DiscoNet({r})"] * r == sent["DiscoNet"]
    md = (out / "compression" / "results.md").read_text()
    assert md.startswith("# v2xsim benchmark: DiscoNet's message compressed")
    for text in (md, stdout):  # the section on the screen too
        assert "## DiscoNet's message compressed" in text
        assert f"| DiscoNet(32) | {sent['DiscoNet(32)']:,} |" in text
    assert (out / "compression" / "ap_vs_bandwidth.png").stat().st_size > 1000


@pytest.mark.slow
def test_a_cpu_without_bf16_trains_the_float32_schedule_and_says_so(
    tiny_dataset: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    """`train.float32_steps_per_epoch` replaces steps_per_epoch where bfloat16 autocast is asked
    on a CPU without it; such networks are not reused as the bfloat16 schedule's."""
    from benchmark import hardware

    out = tmp_path / "fp32"
    args = ["lower-bound", "--config", "smoke", "--data", str(tiny_dataset), "--out", str(out)]
    args += ["--set", "train.autocast_bf16=true", "--set", "train.float32_steps_per_epoch=2"]
    args += ["--set", "train.float32_lambda_kd=2"]
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda cpuinfo=None: False)
    rc, stdout, err = _bench(capsys, *args)
    assert rc == 0, err
    line = "float32 schedule: this CPU has no bfloat16, so smoke trains 2 steps an epoch instead "
    line += "of 4 and lambda_kd 2 instead of 100000 "
    assert line in stdout
    assert "--set train.steps_per_epoch=4 --set train.lambda_kd=100000 trains the" in stdout
    assert "1 epochs x 2 steps x 2 frames" in stdout and "lambda_kd 2;" in stdout
    # the settings printout shows autocast_bf16=True as asked; the line after it, what runs
    assert "autocast_bf16=True" in stdout
    assert "what the config asks; here it trains in float32, channels_last)" in stdout
    (results,) = out.glob("lower-bound-*/results.json")
    stored = json.loads(results.read_text())["config"]["train"]
    assert (stored["steps_per_epoch"], stored["lambda_kd"]) == (2, 2.0)
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda cpuinfo=None: True)
    rc, stdout, err = _bench(capsys, *args)
    assert rc == 2 and "trained with other settings of config 'smoke'" in err
    assert "float32 schedule" not in stdout


def test_keep_epochs_gives_val_curve_its_snapshots(
    tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    out, curve = tmp_path / "bench", tmp_path / "curve"
    data = ["--config", "smoke", "--data", str(tiny_dataset)]
    rc, _, err = _bench(
        capsys, "lower-bound", *data, "--set", "train.epochs=2", "--keep-epochs", "--out", str(out)
    )
    assert rc == 0, err
    snapshots = sorted(p.name for p in (out / "checkpoints" / "epochs" / "lower-bound").iterdir())
    assert snapshots == ["epoch-001.pt", "epoch-002.pt"]
    network = f"lower-bound@{out}@train.epochs=2"
    run = _script("val_curve", network, *data, "--out", curve, "--average", "1,2")
    record = json.loads((curve / "curve.json").read_text())
    assert record["config"] == "smoke" and record["val_frames"] > 0
    assert record["val_frame_stride"] == 1
    assert list(record["networks"][network]) == ["1", "2", "avg 1-2"]
    assert "\n| avg 1-2 | " in (curve / "curve.md").read_text()
    assert (curve / "curve.png").stat().st_size > 1000
    assert "| epoch | " + network + " |" in (curve / "curve.md").read_text()
    # the last snapshot is the finished network: it scores on val what select_on_val scores
    last = record["networks"][network]["2"]
    val = _script("select_on_val", network, *data, "--merge", "none")
    assert f"plain NMS: {last[0]:.1f} / {last[1]:.1f}" in val
    assert f"{network} epoch 2: {last[0]:.1f} / {last[1]:.1f}" in run
    # --val-frame-stride scores fewer (or more) val frames with the very same network
    thinned = _script("val_curve", network, *data, "--epochs", "2", "--val-frame-stride", "2")
    assert f"val: {record['val_frames'] * 2 // 3} frames (every 2nd key frame)" in thinned
    # bootstrap_ap --split val resamples those val frames around the same AP
    boot = _script("bootstrap_ap", network, *data, "--split", "val", "--samples", "20")
    assert boot.startswith(f"val: {record['val_frames']} frames, ")
    assert f"AP@0.5: {last[0]:.1f} [" in boot and f"AP@0.7: {last[1]:.1f} [" in boot
    by_scene = _script("bootstrap_ap", network, *data, "--split", "val", "--resample", "scenes")
    (n_frames,) = re.findall(r"resamples of (\d+) frames\n", boot)
    (n_scenes,) = re.findall(r"resamples of (\d+) scenes\n", by_scene)
    assert 1 <= int(n_scenes) < int(n_frames)  # 3 key frames a scene
    assert f"AP@0.5: {last[0]:.1f} [" in by_scene
    # train_vs_val scores the same network on val alike, and on frames it trained on
    gaps = _script("train_vs_val", network, *data, "--frames", "4")
    assert gaps.startswith("train: 4 frames, val: ")
    (line,) = [x for x in gaps.splitlines() if x.startswith(network)]
    train_ap, val_ap, gap = re.search(r"(\S+ / \S+) +(\S+ / \S+) +(\S+ / \S+)$", line).groups()
    assert val_ap == f"{last[0]:.1f} / {last[1]:.1f}"
    train = [float(x) for x in train_ap.split(" / ")]
    assert gap == " / ".join(signed(t - v) for t, v in zip(train, last, strict=True))
    # an epoch that was not kept, and a network trained without --keep-epochs: one line each
    for args, message in (
        ([network, "--epochs", "3"], "no snapshot of epoch 3; kept: 1, 2"),
        ([network, "--average", "2,3"], "no snapshot of epoch 3; kept: 1, 2"),
        ([network, "--epochs", "0"], "--epochs '0': expected whole numbers >= 1"),
        ([f"upper-bound@{out}"], "no epoch snapshots under"),
        ([network, "--val-frame-stride", "0"], "--val-frame-stride '0': must be a whole"),
    ):
        bad = subprocess.run(
            [sys.executable, str(SCRIPTS / "val_curve.py"), *args, *data],
            capture_output=True,
            text=True,
        )
        assert bad.returncode != 0 and message in bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1


def test_eval_data_scores_new_scenes_of_the_same_town(
    tiny_dataset: Path, tmp_path: Path, capsys
) -> None:
    """bootstrap_ap --eval-data scores networks trained on --data on a held-out dataset of new
    scenes (`generate --first-scene --split test`); a bad one is refused with one line."""
    out, held = tmp_path / "bench", tmp_path / "held-out"
    data = ["--config", "smoke", "--data", str(tiny_dataset)]
    rc, _, err = _bench(capsys, "lower-bound", *data, "--out", str(out))
    assert rc == 0, err
    generate_dataset(
        SyntheticSource(seed=0, frames=3, range_m=20.0),
        GenerateOptions(out_dir=held, scenes=4, first_scene=10, only_split="test", progress=False),
    )
    network = f"lower-bound@{out}"
    plain = _script("bootstrap_ap", network, *data, "--samples", "20")
    assert plain.startswith("test: ")
    scored = _script("bootstrap_ap", network, *data, "--eval-data", held, "--samples", "20")
    assert scored.startswith(f"test of {held}: 12 frames, ")  # 4 scenes x 3 key frames
    assert re.search(r"AP@0\.5: \d+\.\d \[", scored)
    # both resamplings from one set of predictions: the two blocks, frames first
    both = _script(
        "bootstrap_ap",
        network,
        *data,
        "--eval-data",
        held,
        "--resample",
        "frames",
        "scenes",
        "--samples",
        "20",
    )
    frames_block, scenes_block = both.split("\n\n")
    assert frames_block + "\n" == scored
    assert "resamples of 4 scenes\n" in scenes_block
    # the other scoring scripts read and name the held-out frames alike
    by_visibility = _script(
        "ap_by_visibility", network, *data, "--eval-data", held, "--samples", "20"
    )
    assert by_visibility.startswith(f"test of {held}: 12 frames, ")
    # the training dataset named as --eval-data is no held-out set: the plain reading
    same = _script("bootstrap_ap", network, *data, "--eval-data", tiny_dataset, "--samples", "20")
    assert same == plain

    # `v2xsim bench --eval-data` scores the same network on the same frames, into a folder of
    # its own; the checkpoint is reused and the plain results stay as they were
    checkpoint = out / "checkpoints" / "lower-bound.pt"
    before = checkpoint.stat().st_mtime_ns, (out / "lower-bound" / "results.json").read_bytes()
    rc, stdout, err = _bench(
        capsys, "lower-bound", *data, "--out", str(out), "--eval-data", str(held)
    )
    assert rc == 0, err
    assert f"scoring on 12 test frames of {held}" in stdout
    folders = sorted(p.name for p in out.glob("lower-bound-eval-*"))
    assert len(folders) == 1
    doc = json.loads((out / folders[0] / "results.json").read_text())
    assert doc["meta"]["test_frames"] == 12 and doc["meta"]["eval_dataset"] == str(held)
    fp = doc["meta"]["eval_dataset_fingerprint"]
    assert folders[0] == f"lower-bound-eval-{fp[:8]}" and fp != doc["meta"]["dataset_fingerprint"]
    assert (
        f"Scored on the 12 test frames of `{held}`" in (out / folders[0] / "results.md").read_text()
    )
    assert (
        checkpoint.stat().st_mtime_ns,
        (out / "lower-bound" / "results.json").read_bytes(),
    ) == before
    row = next(r for r in doc["results"] if r["label"] == "Lower-bound")
    point = re.search(r"AP@0\.5: (\d+\.\d) \[", scored).group(1)
    assert f"{100 * row['ap_50']:.1f}" == point
    # the training dataset as --eval-data: the plain results; a missing one: one line
    rc, stdout, err = _bench(
        capsys, "lower-bound", *data, "--out", str(out), "--eval-data", str(tiny_dataset)
    )
    assert rc == 0 and f"wrote {out / 'lower-bound' / 'results.json'}" in stdout, err
    rc, _, err = _bench(capsys, "lower-bound", *data, "--out", str(out), "--eval-data", "nowhere")
    assert rc == 2 and err.strip().endswith(
        "--eval-data nowhere: no dataset at nowhere; "
        "generate one with `v2xsim generate` or pass --eval-data DIR"
    )
    # the val split: scored alone, into its own folder, the checkpoint still reused
    rc, stdout, err = _bench(capsys, "lower-bound", *data, "--out", str(out), "--eval-split", "val")
    assert rc == 0, err
    val = json.loads((out / "lower-bound-val" / "results.json").read_text())["meta"]
    val_scenes = len(V2XSim(version="v1.0-trainval", dataroot=tiny_dataset).split_scenes("val"))
    assert val["eval_split"] == "val" and val["test_frames"] == 3 * val_scenes > 0
    assert f"scoring on {3 * val_scenes} val frames" in stdout
    # the scored frames' own cache is named beside the training one (only that one, before)
    assert val["scored_cache"] != val["cache"] and Path(val["scored_cache"]).is_dir()
    assert f"; the scored frames' {val['scored_cache']} (" in stdout
    assert doc["meta"]["scored_cache"] not in (val["cache"], val["scored_cache"])
    assert checkpoint.stat().st_mtime_ns == before[0]
    rc, _, err = _bench(
        capsys, "lower-bound", *data, "--out", str(out), "--eval-data", str(held),
        "--eval-split", "val",
    )  # fmt: skip
    assert rc == 2 and f"--eval-data {held}: its val split has no scenes" in err
    # per seed: each seed's reading and the summary go to the --eval-data folders
    rc, _, err = _bench(
        capsys, "lower-bound", *data, "--out", str(tmp_path / "seeds"), "--seeds", "0,1",
        "--eval-data", str(held),
    )  # fmt: skip
    assert rc == 0, err
    for where in ("seeds/seed-0", "seeds/seed-1", "seeds"):
        assert len(list((tmp_path / where).glob(f"lower-bound-eval-{fp[:8]}"))) == 1, where
    assert (tmp_path / "seeds" / f"lower-bound-eval-{fp[:8]}" / "seeds.md").is_file()
    for script, extra, message in (
        ("bootstrap_ap", ["--eval-data", tmp_path / "none"], f"--eval-data {tmp_path / 'none'}:"),
        ("bootstrap_ap", ["--eval-data", held, "--split", "val"], "its val split has no scenes"),
        ("train_vs_val", ["--eval-data", held], "are not the ones the networks trained on"),
    ):
        bad = subprocess.run(
            [sys.executable, str(SCRIPTS / f"{script}.py"), network, *data, *map(str, extra)],
            capture_output=True,
            text=True,
        )
        assert bad.returncode != 0 and message in bad.stderr, bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1


def test_the_command_line_reaches_the_runner_as_given(monkeypatch, capsys) -> None:
    """Every flag of `v2xsim bench` arrives at `run_bench` (no training here: it is replaced);
    without --seed the seed is 0, with --seeds each seed goes to `run_bench_seeds`."""
    from benchmark import runner

    calls: list[tuple[str, dict]] = []
    monkeypatch.setattr(runner, "run_bench", lambda **kw: calls.append(("one", kw)) or 0)
    monkeypatch.setattr(runner, "run_bench_seeds", lambda **kw: calls.append(("seeds", kw)) or 0)
    flags = ["--config", "smoke", "--data", "D", "--version", "V", "--out", "O", "--jobs", "3"]
    flags += ["--resume", "--keep-epochs", "--eval-data", "E", "--eval-split", "val"]
    flags += ["--set", "train.epochs=2", "--set", "train.lambda_kd=1"]
    assert main(["bench", "disconet", *flags, "--seed", "7"]) == 0
    assert main(["bench", "v2vnet"]) == 0
    assert main(["bench", "all", "--seeds", "4,5"]) == 0
    (_, one), (_, plain), (how, many) = calls
    expected = {
        "target": "disconet", "config_name": "smoke", "dataroot": "D", "version": "V",
        "out_dir": "O", "jobs": 3, "resume": True, "keep_epochs": True, "eval_data": "E",
        "eval_split": "val", "overrides": ["train.epochs=2", "train.lambda_kd=1"], "seed": 7,
    }  # fmt: skip
    assert {k: one[k] for k in expected} == expected
    assert plain["seed"] == 0 and plain["config_name"] == "cpu" and not plain["resume"]
    assert plain["eval_split"] == "test" and plain["overrides"] == []
    assert how == "seeds" and many["seeds"] == (4, 5) and "seed" not in many


@pytest.mark.parametrize(
    "extra", [["--seeds", "0,"], ["--seeds", "0,,1"], ["--seeds", "a"], ["--eval-split", "train"]]
)
def test_a_bad_seed_list_or_split_is_refused_by_the_parser(extra: list[str], capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "lower-bound", *extra])
    assert exit_.value.code == 2 and f"'{extra[1]}'" in capsys.readouterr().err
