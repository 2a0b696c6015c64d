"""Summaries over seeds (`benchmark.seeds`, `v2xsim seeds`): means, spread, the paper's chain
seed by seed, and the one-line errors for runs that cannot be summarised together."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from benchmark.report import MethodResult, read_results, write_results
from benchmark.seeds import PAPER_CHAIN, summarize_seeds, summary_markdown, write_seed_summary
from v2xsim.cli import main

CONFIG = {"name": "cpu", "train": {"epochs": 12}}
LABELS = {
    "upper-bound": "Upper-bound",
    "disconet": "DiscoNet",
    "v2vnet": "V2VNet",
    "when2com-pose-aware": "When2com*",
    "lower-bound": "Lower-bound",
}


def _run(
    folder: Path,
    seed: int,
    ap50: dict[str, float],
    ap70: dict[str, float] | None = None,
    *,
    target: str = "all",
    config: dict = CONFIG,
    dataset: str = "d1",
    meta: dict | None = None,
) -> Path:
    rows = [
        MethodResult(
            key,
            LABELS.get(key, key),
            key == "upper-bound",
            key not in ("upper-bound", "lower-bound"),
            False,
            ap50[key],
            (ap70 or ap50)[key],
            100 * (k + 1),
            {"row": key, "seed": seed},
        )
        for k, key in enumerate(ap50)
    ]
    json_path, _ = write_results(
        rows,
        folder,
        config_name="cpu",
        config=config,
        meta={"target": target, "seed": seed, "dataset_fingerprint": dataset, **(meta or {})},
    )
    return json_path


def _three_seeds(tmp_path: Path) -> list[Path]:
    base = {"upper-bound": 0.94, "disconet": 0.91, "v2vnet": 0.90, "when2com-pose-aware": 0.89}
    base["lower-bound"] = 0.82
    swing = [{}, {"disconet": 0.89}, {"v2vnet": 0.92, "when2com-pose-aware": 0.93}]
    return [
        _run(tmp_path / f"seed-{s}", s, {**base, **swing[s]}, {k: v - 0.2 for k, v in base.items()})
        for s in range(3)
    ]


def test_means_spread_and_chain_per_seed(tmp_path: Path) -> None:
    summary = summarize_seeds(_three_seeds(tmp_path))
    assert summary.seeds == (0, 1, 2) and summary.target == "all"
    assert [r.key for r in summary.rows] == list(LABELS)
    disco = {r.key: r for r in summary.rows}["disconet"]
    assert disco.ap_50 == (0.91, 0.89, 0.91)
    assert disco.mean("ap_50") == pytest.approx(0.90333333)
    assert disco.std("ap_50") == pytest.approx(0.011547005)  # sample sd, ddof 1
    assert disco.std("ap_70") == pytest.approx(0.0, abs=1e-12)
    links = {(c.upper, c.lower): c for c in summary.chain}
    assert list(links) == list(zip(PAPER_CHAIN, PAPER_CHAIN[1:], strict=False))
    dv = links[("disconet", "v2vnet")]
    assert dv.ap_50 == pytest.approx((0.01, -0.01, -0.01)) and dv.holds("ap_50") == 1
    assert dv.holds("ap_70") == 3
    vw = links[("v2vnet", "when2com-pose-aware")]
    assert vw.ap_50 == pytest.approx((0.01, 0.01, -0.01)) and vw.holds("ap_50") == 2
    md = summary_markdown(summary)
    assert "`all` over 3 runs (seeds 0, 1, 2)" in md
    assert "| DiscoNet | 90.3 ± 1.2 | 89.0–91.0 | 71.0 ± 0.0 | 71.0–71.0 | 200 |" in md
    assert "| DiscoNet ≥ V2VNet | +1.0, -1.0, -1.0 | -0.3 [-3.2, +2.5] | 1/3 |" in md


def test_a_nan_run_makes_the_range_n_a_wherever_it_stands(tmp_path: Path) -> None:
    """Python's min/max gave "n/a–n/a" with the NaN first and "50.0–60.0" with it last, beside
    a mean that is n/a either way (session 63's audit)."""
    nan = float("nan")
    for order in ((0.5, nan, 0.6), (nan, 0.5, 0.6)):
        runs = [
            _run(tmp_path / f"{order[0]}-s{s}", s, {"upper-bound": 0.9, "disconet": ap})
            for s, ap in enumerate(order)
        ]
        md = summary_markdown(summarize_seeds(runs))
        assert "| DiscoNet | n/a | n/a | n/a | n/a | 200 |" in md, md


def test_a_difference_too_small_for_its_decimal_keeps_its_sign(tmp_path: Path) -> None:
    """-0.0113 and -0.0485 points printed "+0.0, +0.0" beside "holds 0/2"."""
    runs = [
        _run(tmp_path / f"s{s}", s, {"upper-bound": 0.9, "disconet": 0.9 + d})
        for s, d in ((0, 0.000113), (1, 0.000485))
    ]
    md = summary_markdown(summarize_seeds(runs))
    assert "| Upper-bound ≥ DiscoNet | -0.01, -0.05 | -0.03 [" in md and "| 0/2 |" in md


def test_an_interval_end_just_below_zero_is_printed_below_zero(tmp_path: Path) -> None:
    """An end of -0.03 points printed "+0.0": read by "interval above zero", a pass."""
    diffs = (0.0010, 0.0002, 0.0015, 0.0001)  # the interval's low end -0.035 points
    runs = [
        _run(tmp_path / f"s{s}", s, {"upper-bound": 0.9 + d, "disconet": 0.9})
        for s, d in enumerate(diffs)
    ]
    low, _ = summarize_seeds(runs).chain[0].interval("ap_50")
    assert -0.0005 < low < 0
    md = summary_markdown(summarize_seeds(runs))
    assert "| +0.1, +0.02, +0.1, +0.01 | +0.1 [-0.04, +0.2] | 4/4 |" in md


def test_interval_over_seeds_is_student_t() -> None:
    """mean ± t(n-1, 0.975) sd / sqrt(n): 0.02 ± 4.3027 x 0.01 / sqrt(3) for (0.01, 0.02, 0.03)."""
    from benchmark.seeds import ChainLink

    link = ChainLink("a", "b", "A", "B", (0.01, 0.02, 0.03), (0.05, 0.05))
    low, high = link.interval("ap_50")
    assert (low, high) == pytest.approx((0.02 - 0.0248414, 0.02 + 0.0248414), abs=1e-6)
    assert link.interval("ap_70") == pytest.approx((0.05, 0.05))  # no spread, no width
    assert link.interval("ap_50", level=0.5)[1] - 0.02 < high - 0.02  # a lower level, narrower
    one = ChainLink("a", "b", "A", "B", (0.01,), (0.01,))
    assert all(math.isnan(x) for x in one.interval("ap_50"))  # one seed says nothing about the next


def test_written_summary_is_strict_json(tmp_path: Path) -> None:
    one = _run(tmp_path / "s0", 0, {"disconet": 0.9, "lower-bound": float("nan")})
    summary = summarize_seeds([one.parent])  # a folder works as well as its results.json
    (link,) = summary.chain  # members missing from the results are skipped, not fatal
    assert (link.upper, link.lower) == ("disconet", "lower-bound") and link.holds("ap_50") == 0
    json_path, md_path, _ = write_seed_summary(summary, tmp_path / "out")
    doc = json.loads(json_path.read_text())  # no NaN literal: strict parsers read it
    assert doc["format"] == "v2xsim-bench-seeds/1" and doc["seeds"] == [0]
    assert doc["chain"][0]["ap_50_interval"] == [None, None] and doc["interval_level"] == 0.95
    rows = {r["key"]: r for r in doc["rows"]}
    assert rows["disconet"]["ap_50_mean"] == 0.9 and rows["disconet"]["ap_50_std"] is None
    assert rows["lower-bound"]["ap_50_mean"] is None
    assert "n/a" in md_path.read_text() and not list((tmp_path / "out").glob(".*.tmp*"))
    assert math.isnan(summary.rows[0].std("ap_50"))


def test_rows_common_to_every_run(tmp_path: Path) -> None:
    a = _run(tmp_path / "a", 0, {"disconet": 0.9, "v2vnet": 0.8, "sum": 0.7})
    b = _run(tmp_path / "b", 1, {"v2vnet": 0.85, "disconet": 0.95})
    summary = summarize_seeds([a, b])
    assert [r.key for r in summary.rows] == ["disconet", "v2vnet"]  # first file's order
    assert [(c.upper, c.lower) for c in summary.chain] == [("disconet", "v2vnet")]


@pytest.mark.parametrize(
    ("second", "message"),
    [
        (dict(target="ablation-kd"), "has another target than"),
        (dict(config={"name": "cpu", "train": {"epochs": 8}}), "has another config than"),
        (dict(dataset="d2"), "has another dataset than"),
        (dict(seed=0), "is seed 0 again"),
        (dict(meta={"eval_split": "val"}), r"has another split scored \(--eval-split\)"),
        (
            dict(meta={"eval_dataset": "ho", "eval_dataset_fingerprint": "e2"}),
            r"has another dataset scored \(--eval-data\)",
        ),
    ],
)
def test_runs_that_do_not_fit_together(tmp_path: Path, second: dict, message: str) -> None:
    first = _run(tmp_path / "a", 0, {"disconet": 0.9})
    seed = second.pop("seed", 1)
    other = _run(tmp_path / "b", seed, {"disconet": 0.8}, **second)
    with pytest.raises(ValueError, match=message):
        summarize_seeds([first, other])


def test_results_from_before_eval_split_fit_with_test_split_runs(tmp_path: Path) -> None:
    old = _run(tmp_path / "a", 0, {"disconet": 0.9})  # no eval_split / eval_dataset in meta
    new = _run(
        tmp_path / "b",
        1,
        {"disconet": 0.8},
        meta={"eval_split": "test", "eval_dataset": None, "eval_dataset_fingerprint": None},
    )
    assert summarize_seeds([old, new]).seeds == (0, 1)


def test_results_from_before_the_float32_schedule_field_fit_with_those_after(
    tmp_path: Path,
) -> None:
    """`train.float32_steps_per_epoch` and `float32_lambda_kd` (sessions 20, 21) are not what a
    run trained with: its `steps_per_epoch` and `lambda_kd` are; a run stored without those fields
    (and as a `--set` variant, with its own description) fits with one stored with them."""
    old_config = {"name": "cpu", "description": "overrides: x=1; otherwise ...", "train": {"x": 1}}
    old = _run(tmp_path / "a", 0, {"disconet": 0.9}, config=old_config)
    new_config = {
        "name": "cpu",
        "description": "cpu",
        "train": {"x": 1, "float32_steps_per_epoch": 60, "float32_lambda_kd": 3.0},
    }
    new = _run(tmp_path / "b", 1, {"disconet": 0.8}, config=new_config)
    assert [r.key for r in summarize_seeds([old, new]).rows] == ["disconet"]
    other = {"name": "cpu", "train": {"x": 2, "float32_steps_per_epoch": 60}}
    with pytest.raises(ValueError, match="has another config than"):
        summarize_seeds([old, _run(tmp_path / "c", 2, {"disconet": 0.8}, config=other)])


def test_results_from_before_a_field_added_later_fit_with_those_that_hold_its_old_value(
    tmp_path: Path,
) -> None:
    """`train.kd_warmup_epochs` (session 22) at 0 is how every earlier run trained: a results.json
    written before it existed fits with one that stores it at 0, not with one at 3."""
    old = _run(tmp_path / "a", 0, {"disconet": 0.9}, config={"name": "cpu", "train": {"x": 1}})
    at_zero = {"name": "cpu", "train": {"x": 1, "kd_warmup_epochs": 0}}
    new = _run(tmp_path / "b", 1, {"disconet": 0.8}, config=at_zero)
    assert [r.key for r in summarize_seeds([old, new]).rows] == ["disconet"]
    ramped = {"name": "cpu", "train": {"x": 1, "kd_warmup_epochs": 3}}
    with pytest.raises(ValueError, match="has another config than"):
        summarize_seeds([old, _run(tmp_path / "c", 2, {"disconet": 0.8}, config=ramped)])


def test_same_seed_trained_another_way_is_another_draw(tmp_path: Path) -> None:
    # one at a time with all threads vs two at a time with one thread: other last digits
    first = _run(tmp_path / "a", 0, {"disconet": 0.9})
    other = _run(tmp_path / "b", 0, {"disconet": 0.8}, meta={"jobs": 2, "threads_per_job": 1})
    assert summarize_seeds([first, other]).seeds == (0, 0)
    # two or one at a time, but the same threads: the same networks bitwise, so the same draw
    again = _run(tmp_path / "c", 0, {"disconet": 0.8}, meta={"jobs": 1, "threads_per_job": 1})
    with pytest.raises(ValueError, match="is seed 0 again"):
        summarize_seeds([other, again])
    # results from before the thread count was recorded: one or two at a time tells them apart
    old_one = _run(tmp_path / "d", 0, {"disconet": 0.9}, meta={"jobs": None})
    old_two = _run(tmp_path / "e", 0, {"disconet": 0.8}, meta={"jobs": 2})
    assert summarize_seeds([old_one, old_two]).seeds == (0, 0)
    # the same seed and threads trained in float32 (a CPU without bf16) and under bf16 autocast
    fp32 = _run(tmp_path / "f", 0, {"disconet": 0.8}, meta={"network_precision": {"a": "float32"}})
    bf16 = _run(
        tmp_path / "g", 0, {"disconet": 0.8}, meta={"network_precision": {"a": "bfloat16 autocast"}}
    )
    assert summarize_seeds([fp32, bf16]).seeds == (0, 0)


def test_a_seed_trained_one_method_at_a_time(tmp_path: Path) -> None:
    """`bench METHOD --seed 1 --out F` per method leaves F/<method>/results.json: F is one run,
    its rows together, comparable with a `bench all` table; mixed draws in F are refused."""
    table = _run(tmp_path / "s0" / "all", 0, {"upper-bound": 0.94, "disconet": 0.91, "v2vnet": 0.9})
    folder = tmp_path / "s1"
    for key, ap in (("upper-bound", 0.95), ("disconet", 0.89), ("v2vnet", 0.9)):
        _run(folder / key, 1, {key: ap}, target=key)
    summary = summarize_seeds([table, folder])
    assert summary.seeds == (0, 1) and summary.sources[1] == str(folder)
    assert summary.target == "all, disconet+upper-bound+v2vnet"
    assert [r.key for r in summary.rows] == ["upper-bound", "disconet", "v2vnet"]
    links = {(c.upper, c.lower): c for c in summary.chain}
    assert links[("disconet", "v2vnet")].ap_50 == pytest.approx((0.01, -0.01))
    # `bench all` run into the same folder later: its rows repeat the methods' AP, so it fits
    _run(folder / "all", 1, {"disconet": 0.89, "v2vnet": 0.9})
    assert summarize_seeds([table, folder]).rows[1].ap_50 == (0.91, 0.89)
    _run(folder / "all", 1, {"disconet": 0.5})
    with pytest.raises(ValueError, match="row 'disconet' differs between"):
        summarize_seeds([table, folder])
    (folder / "all" / "results.json").unlink()
    _run(folder / "when2com", 2, {"when2com": 0.8}, target="when2com")
    with pytest.raises(ValueError, match="has another seed than .* one draw of one config"):
        summarize_seeds([table, folder])


def test_missing_and_unrelated_inputs(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no results given"):
        summarize_seeds([])
    with pytest.raises(ValueError, match="no results file"):
        summarize_seeds([tmp_path / "nothing"])
    a = _run(tmp_path / "a", 0, {"disconet": 0.9})
    b = _run(tmp_path / "b", 1, {"sum": 0.8})
    with pytest.raises(ValueError, match="no results row in common"):
        summarize_seeds([a, b])


def test_seeds_command(tmp_path: Path, capsys) -> None:
    paths = _three_seeds(tmp_path)
    rc = main(["seeds", *map(str, paths), "--out", str(tmp_path / "summary")])
    out = capsys.readouterr().out
    assert rc == 0 and "## The paper's ordering, seed by seed" in out
    assert (tmp_path / "summary" / "seeds.md").read_text() in out
    summary = tmp_path / "summary"
    wrote = f"wrote {summary / 'seeds.json'}, {summary / 'seeds.md'} and "
    assert wrote + f"{summary / 'ap_vs_bandwidth.png'}" in out
    assert (summary / "ap_vs_bandwidth.png").stat().st_size > 1000
    rc = main(["seeds", str(paths[0]), str(paths[0])])
    err = capsys.readouterr().err
    assert rc == 2 and "is seed 0 again" in err and len(err.strip().splitlines()) == 1


def test_others_only_split_is_summarised_when_every_run_has_it(tmp_path: Path) -> None:
    ap50 = {"disconet": 0.9, "v2vnet": 0.9}
    runs = []
    for seed, (d, v) in enumerate([(0.75, 0.70), (0.72, 0.71)]):
        path = _run(tmp_path / f"s{seed}", seed, ap50)
        doc = json.loads(path.read_text())
        for row, ap in zip(doc["results"], (d, v), strict=True):
            row["extra"]["ap_others_only"] = {"0.5": ap, "0.7": ap - 0.3}
        path.write_text(json.dumps(doc))
        runs.append(path)
    summary = summarize_seeds(runs)
    (link,) = summary.chain
    assert link.ap_50_others_only == pytest.approx((0.05, 0.01)) and link.ap_50 == (0.0, 0.0)
    md = summary_markdown(summary)
    assert "## Cars only other agents see" in md
    assert "| DiscoNet | 73.5 ± 2.1 | 72.0–75.0 | 43.5 ± 2.1 |" in md
    assert "| DiscoNet ≥ V2VNet | +5.0, +1.0 | +3.0 [" in md
    # a run scored before the split existed: no such section, the rest as before, and the
    # summary names that run (and only it) instead of dropping the section silently
    older = _run(tmp_path / "s2", 2, ap50)
    md = summary_markdown(summarize_seeds([*runs, older]))
    assert "## Cars only other agents see" not in md and "| DiscoNet ≥ V2VNet |" in md
    (note,) = [line for line in md.splitlines() if line.startswith("No section for the cars")]
    assert f"`{older}`" in note and not any(f"`{r}`" in note for r in runs)


def test_runs_whose_frames_hold_no_partner_only_car_are_not_called_old(tmp_path: Path) -> None:
    """Scored frames without a car that only partners see give the split an n/a AP: seeds.md
    said those runs "were scored before that split existed" (session 63, an audit)."""
    ap50 = {"disconet": 0.9, "v2vnet": 0.9}
    runs = []
    for seed in range(2):
        path = _run(tmp_path / f"s{seed}", seed, ap50)
        doc = json.loads(path.read_text())
        for row in doc["results"]:
            row["extra"]["ap_others_only"] = {"0.5": None, "0.7": None}
            row["extra"]["others_only_cars"] = 0
        path.write_text(json.dumps(doc))
        runs.append(path)
    older = _run(tmp_path / "s2", 2, ap50)
    summary = summarize_seeds([*runs, older])
    assert summary.empty_split == tuple(map(str, runs))
    md = summary_markdown(summary)
    notes = [line for line in md.splitlines() if line.startswith("No section for the cars")]
    assert len(notes) == 2
    assert "hold none" in notes[0] and all(f"`{r}`" in notes[0] for r in runs)
    assert "before that split existed" in notes[1] and f"`{older}`" in notes[1]
    assert not any(f"`{r}`" in notes[1] for r in runs)
    json_path, _, _ = write_seed_summary(summary, tmp_path / "summary")
    assert "empty_split" not in json.loads(json_path.read_text())


def test_a_bad_out_fails_before_the_table(tmp_path: Path, capsys) -> None:
    """`seeds ... --out FILE` printed the whole table and then failed on --out (session 57)."""
    paths = _three_seeds(tmp_path)
    blocker = tmp_path / "afile"
    blocker.write_text("")
    rc = main(["seeds", *map(str, paths), "--out", str(blocker / "summary")])
    captured = capsys.readouterr()
    assert rc == 2 and captured.out == ""
    assert "cannot create output folder" in captured.err
    assert len(captured.err.strip().splitlines()) == 1


def _with_bytes_and_split(path: Path, sent: dict[str, int], split: dict[str, float]) -> Path:
    """Edit a written results.json: the bytes of some rows, the others-only AP of some rows."""
    doc = json.loads(path.read_text())
    for row in doc["results"]:
        key = row["extra"]["row"]
        row["bytes_per_frame"] = sent.get(key, row["bytes_per_frame"])
        if key in split:
            row["extra"]["ap_others_only"] = {"0.5": split[key], "0.7": split[key] / 2}
    path.write_text(json.dumps(doc))
    return path


def test_a_tie_holds_and_bytes_are_the_mean_over_runs(tmp_path: Path) -> None:
    """upper >= lower holds on a tie (the same AP), and late fusion's bytes, which vary with the
    boxes each run sends, are the mean over the runs, not the first run's."""
    runs = [
        _with_bytes_and_split(
            _run(tmp_path / f"s{s}", s, {"disconet": 0.9, "v2vnet": v}), {"v2vnet": sent}, {}
        )
        for s, (v, sent) in enumerate(((0.9, 900), (0.88, 1000)))
    ]
    summary = summarize_seeds(runs)
    (link,) = summary.chain
    assert link.ap_50 == pytest.approx((0.0, 0.02)) and link.holds("ap_50") == 2
    assert {r.key: r.bytes_per_frame for r in summary.rows} == {"disconet": 100, "v2vnet": 950}
    md = summary_markdown(summary)
    assert "| V2VNet | 89.0 ± 1.4 | 88.0–90.0 | 89.0 ± 1.4 | 88.0–90.0 | 950 |" in md
    assert "| DiscoNet ≥ V2VNet | +0.0, +2.0 | +1.0 [" in md and "| 2/2 |" in md


def test_a_seed_folder_whose_parts_only_partly_scored_the_split_has_no_split_section(
    tmp_path: Path,
) -> None:
    """One seed's `bench METHOD` parts, one scored before the others-only split existed: that
    seed lacks the split for a row, so there is no section of n/a cells, and the note names it."""
    first = _with_bytes_and_split(
        _run(tmp_path / "s0", 0, {"disconet": 0.9, "v2vnet": 0.8}),
        {},
        {"disconet": 0.7, "v2vnet": 0.6},
    )
    folder = tmp_path / "s1"
    part = _run(folder / "disconet", 1, {"disconet": 0.91}, target="disconet")
    _with_bytes_and_split(part, {}, {"disconet": 0.72})
    _run(folder / "v2vnet", 1, {"v2vnet": 0.81}, target="v2vnet")  # scored without the split
    md = summary_markdown(summarize_seeds([first, folder]))
    assert "## Cars only other agents see" not in md
    (note,) = [line for line in md.splitlines() if line.startswith("No section for the cars")]
    assert f"`{folder}`" in note and f"`{first}`" not in note


def test_a_seed_folder_counts_the_precision_of_every_part(tmp_path: Path) -> None:
    """Seed 1 trained one method at a time twice, once with V2VNet in bfloat16: two draws, not
    the same seed given twice; both folders' parts trained alike would be one draw."""

    def folder(name: str, v2vnet_precision: str) -> Path:
        for key, precision in (("disconet", "float32"), ("v2vnet", v2vnet_precision)):
            meta = {"network_precision": {key: precision}}
            _run(tmp_path / name / key, 1, {key: 0.9}, target=key, meta=meta)
        return tmp_path / name

    mixed, plain = folder("mixed", "bfloat16 autocast"), folder("plain", "float32")
    assert summarize_seeds([mixed, plain]).seeds == (1, 1)
    with pytest.raises(ValueError, match="is seed 1 again"):
        summarize_seeds([plain, folder("plain-again", "float32")])


def test_the_summary_pictures_each_rows_mean_ap_with_its_spread_over_seeds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ap_vs_bandwidth.png beside seeds.md: each sending row's mean AP at its bytes a frame with
    the standard deviation over seeds as its error bar; a row that sends nothing, its line with
    a band of that width."""
    from matplotlib.collections import LineCollection

    from benchmark import plots

    figures = []
    save = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, out: (figures.append(fig), save(fig, out))[1])
    runs = []
    for seed, ap in ((0, 0.90), (1, 0.94), (2, 0.86)):
        rows = [
            MethodResult("disconet", "DiscoNet", False, True, False, ap, ap - 0.1, 131_072),
            MethodResult("v2vnet", "V2VNet", False, True, False, ap - 0.02, ap, 393_216),
            MethodResult("lower-bound", "Lower-bound", False, False, False, ap - 0.2, 0.5, 0),
        ]
        for r in rows:
            r.extra["row"] = r.method
        meta = {"target": "all", "seed": seed, "dataset_fingerprint": "d1"}
        runs.append(
            write_results(rows, tmp_path / f"s{seed}", config_name="cpu", config=CONFIG, meta=meta)[
                0
            ]
        )
    *_, png = write_seed_summary(summarize_seeds(runs), tmp_path / "out")
    assert png == tmp_path / "out" / "ap_vs_bandwidth.png" and png.read_bytes()[:4] == b"\x89PNG"
    (fig,) = figures
    for panel, (title, bars, band) in enumerate(
        (
            ("(a) AP@IoU 0.5, mean ± sd over 3 seeds", [(86.0, 94.0), (84.0, 92.0)], (66.0, 74.0)),
            ("(b) AP@IoU 0.7, mean ± sd over 3 seeds", [(76.0, 84.0), (86.0, 94.0)], None),
        )
    ):
        ax = fig.axes[panel]
        assert ax.get_title() == title
        drawn = [
            (float(seg[:, 0].mean()), float(seg[:, 1].min()), float(seg[:, 1].max()))
            for c in ax.collections
            if isinstance(c, LineCollection)
            for seg in c.get_segments()
        ]  # each error bar at its row's bytes, mean ± sd (in %)
        assert [x for x, _, _ in drawn] == [131_072, 393_216]
        assert [(lo, hi) for _, lo, hi in drawn] == [pytest.approx(b) for b in bars]
        spans = [(p.get_y(), p.get_y() + p.get_height()) for p in ax.patches]  # data y
        if band is None:  # the lower-bound's AP@0.7 is the same on every seed: no band
            assert spans == []
        else:
            assert spans == [pytest.approx(band)]
    with pytest.raises(ValueError, match="one a row"):
        plots.ap_vs_bandwidth_figure(read_results(runs[0]), [(0.1, 0.1)])


def test_compared_pairs_are_summarised_like_links(tmp_path: Path) -> None:
    """`--compare A,B`: A − B per seed, its mean, interval and count, for any two rows (session
    62: every pre-registered series had needed a script of its own for this)."""
    paths = _three_seeds(tmp_path)
    plain = summarize_seeds(paths)
    summary = summarize_seeds(paths, compare=[("disconet", "v2vnet"), ("v2vnet", "upper-bound")])

    def fields(link):  # NaN != NaN: the others-only AP of these runs is NaN
        return link.upper, link.lower, link.ap_50, link.ap_70

    assert list(map(fields, summary.chain)) == list(map(fields, plain.chain))
    assert not plain.comparisons
    dv, vu = summary.comparisons
    assert fields(dv) == fields(
        {(c.upper, c.lower): c for c in plain.chain}[("disconet", "v2vnet")]
    )
    assert vu.ap_50 == pytest.approx((-0.04, -0.04, -0.02)) and vu.holds("ap_50") == 0
    md = summary_markdown(summary)
    assert "## The pairs asked for (`--compare`)" not in summary_markdown(plain)
    section = md.split("## The pairs asked for (`--compare`)")[1]
    assert "| Pair | AP@0.5 per run | mean [interval] | ahead |" in section
    assert "| DiscoNet − V2VNet | +1.0, -1.0, -1.0 | -0.3 [-3.2, +2.5] | 1/3 |" in section
    assert "| V2VNet − Upper-bound | -4.0, -4.0, -2.0 | -3.3 [" in section
    low, high = vu.interval("ap_50")
    assert low < high < 0
    # seeds.json holds the pairs when asked for, and is as before when not
    write_seed_summary(plain, tmp_path / "plain")
    write_seed_summary(summary, tmp_path / "pairs")
    doc = json.loads((tmp_path / "pairs" / "seeds.json").read_text())
    assert "comparisons" not in json.loads((tmp_path / "plain" / "seeds.json").read_text())
    assert [(c["upper"], c["lower"]) for c in doc["comparisons"]] == [
        ("disconet", "v2vnet"),
        ("v2vnet", "upper-bound"),
    ]
    assert doc["comparisons"][1]["ap_50_holds"] == 0
    assert doc["comparisons"][1]["ap_50_interval"] == pytest.approx([low, high])


def test_a_compared_pair_on_the_cars_only_partners_see(tmp_path: Path) -> None:
    runs = []
    for seed, (d, v) in enumerate([(0.75, 0.70), (0.72, 0.71)]):
        path = _run(tmp_path / f"s{seed}", seed, {"disconet": 0.9, "v2vnet": 0.9})
        doc = json.loads(path.read_text())
        for row, ap in zip(doc["results"], (d, v), strict=True):
            row["extra"]["ap_others_only"] = {"0.5": ap, "0.7": ap - 0.3}
        path.write_text(json.dumps(doc))
        runs.append(path)
    md = summary_markdown(summarize_seeds(runs, compare=[("v2vnet", "disconet")]))
    others = md.split("## Cars only other agents see")[1]
    assert "| V2VNet − DiscoNet | -5.0, -1.0 | -3.0 [" in others and "| 0/2 |" in others


def test_compare_names_rows_of_every_run(tmp_path: Path, capsys) -> None:
    paths = _three_seeds(tmp_path)
    with pytest.raises(ValueError, match=r"no row 'mine' in every run; the rows: upper-bound, "):
        summarize_seeds(paths, compare=[("mine", "disconet")])
    with pytest.raises(ValueError, match="a row against itself"):
        summarize_seeds(paths, compare=[("disconet", "disconet")])
    for bad, says in (
        (["--compare", "disconet"], "'disconet' is not two row keys joined by a comma"),
        (["--compare", "disconet,"], "is not two row keys"),
        (["--compare", "a,b,c"], "is not two row keys"),
        (["--compare", "disconet,mine"], "no row 'mine' in every run"),
    ):
        try:  # the parser refuses a malformed pair, the command a row that is not there
            rc = main(["seeds", *map(str, paths), *bad])
        except SystemExit as exit_:
            rc = exit_.code
        captured = capsys.readouterr()
        assert rc == 2 and captured.out == "", bad
        assert says in captured.err and len(captured.err.strip().splitlines()) == 1, bad
    rc = main(
        [
            "seeds",
            *map(str, paths),
            "--compare",
            "disconet,v2vnet",
            "--compare",
            "v2vnet,lower-bound",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "| DiscoNet − V2VNet |" in out and "| V2VNet − Lower-bound |" in out
