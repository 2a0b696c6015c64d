"""Which networks each `v2xsim bench` target trains, under which run names, in which order."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_fixtures import TABLE1_NETWORKS

from benchmark.configs import get_config
from benchmark.plan import FUSION_STRATEGIES, JobFactory, plan_rows, training_order
from benchmark.runner import _describe_budget, float32_schedule_line, results_title


@pytest.fixture(scope="module")
def jobs() -> JobFactory:
    return JobFactory(get_config("cpu"), "data-fingerprint")


def test_table_one_trains_seven_networks_teacher_first(jobs):
    rows = plan_rows("all", jobs)
    assert len(rows) == 11 and rows[0].key == "upper-bound" and rows[-1].key == "lower-bound"
    by_key = {r.key: r for r in rows}
    assert by_key["who2com"].job == by_key["when2com"].job  # argmax inference, same weights
    assert (
        by_key["lower-bound+late"].late and by_key["lower-bound+late"].job.run_name == "lower-bound"
    )
    order = [j.run_name for j in training_order(rows)]
    assert tuple(order) == TABLE1_NETWORKS
    assert by_key["disconet-r16"].job.model_config.compression_ratio == 16


def test_table_three_is_every_strategy_without_and_with_kd(jobs):
    rows = plan_rows("ablation-fusion", jobs)
    kd_layers = jobs.config.train.kd_layers
    assert [r.key for r in rows] == [f"{m}-nokd" for m in FUSION_STRATEGIES] + [
        f"{m}-kd" for m in FUSION_STRATEGIES
    ]
    for r in rows:
        distilled = r.key.endswith("-kd")
        assert (r.job.teacher is not None) == distilled
        assert r.job.kd_layers == (kd_layers if distilled else ())
        assert r.label.endswith(" w/ KD" if distilled else " w/o KD")
    by_key = {r.key: r for r in rows}
    # shared with Table 1: its lower-bound (no KD) and its DiscoNet (KD): same checkpoints
    table1 = {r.key: r.job for r in plan_rows("all", jobs)}
    assert by_key["lower-bound-nokd"].job == table1["lower-bound"]
    assert by_key["disconet-kd"].job == table1["disconet"]
    order = training_order(rows)
    names = [j.run_name for j in order]
    assert len(names) == len(set(names)) == 15  # 14 networks + the teacher
    assert all(names.index("upper-bound") < names.index(j.run_name) for j in order if j.teacher)


def test_table_three_without_kd_layers_is_refused():
    """`train.kd_layers=()` made every "w/ KD" row a network trained without KD (a gain of
    ±0 read as the distillation's, and two networks trained twice; a config audit)."""
    from benchmark.runner import _plan

    no_layers = get_config("cpu", ["train.kd_layers=()"])
    with pytest.raises(ValueError, match=r"train.kd_layers=\(\) distils nothing; give the"):
        _plan("ablation-fusion", no_layers, "data-fingerprint", Path("nowhere"), 0)
    rows, _ = _plan("all", no_layers, "data-fingerprint", Path("nowhere"), 0)  # one may ask
    assert next(r for r in rows if r.key == "disconet").job.teacher is None  # DiscoNet w/o KD
    with pytest.raises(ValueError, match=r"train.lambda_kd=0 distils nothing"):
        _plan("ablation-fusion", get_config("cpu", ["train.lambda_kd=0"]), "d", Path("x"), 0)
    # the scripts still find each row of such a network (`sum-nokd@run@train.kd_layers=()`)
    assert plan_rows("ablation-fusion", JobFactory(no_layers, "data-fingerprint"))


def test_compression_is_disconet_at_every_ratio_the_message_allows(jobs):
    """Paper Fig. 5: DiscoNet(r) for every r that divides the message's channels (32 on cpu),
    beside V2VNet and the bounds; DiscoNet(16) is Table 1's network (the same checkpoint)."""
    rows = plan_rows("compression", jobs)
    assert [r.key for r in rows] == [
        "upper-bound", "v2vnet", "disconet", "disconet-r2", "disconet-r4", "disconet-r8",
        "disconet-r16", "disconet-r32", "lower-bound",
    ]  # fmt: skip
    table1 = {r.key: r.job for r in plan_rows("all", jobs)}
    by_key = {r.key: r for r in rows}
    for key in ("upper-bound", "v2vnet", "disconet", "disconet-r16", "lower-bound"):
        assert by_key[key].job == table1[key]
    for r in (1, 2, 4, 8, 16, 32):
        row = by_key["disconet" if r == 1 else f"disconet-r{r}"]
        assert row.job.model_config.compression_ratio == r
        assert (
            row.job.teacher == jobs.teacher() and row.job.kd_layers == jobs.config.train.kd_layers
        )
        assert row.label == ("DiscoNet" if r == 1 else f"DiscoNet({r})")
    paper = [r.key for r in plan_rows("compression", JobFactory(get_config("paper"), "data"))]
    assert "disconet-r64" in paper  # 256 channels: the paper's DiscoNet(64)
    assert "compressed" in results_title("compression") and "Fig. 5" in results_title("compression")


def test_table_two_is_disconet_on_each_layer_set(jobs):
    """On `cpu` (message on 1/4) three decoder maps follow the fusion, M1..M3."""
    rows = plan_rows("ablation-kd", jobs)
    names = [r.job.run_name for r in rows]
    assert names == [
        "disconet-nokd",
        "disconet-kd-H",
        "disconet-kd-H+M1",
        "disconet-kd-H+M1+M2",
        "disconet",  # the config's layers: Table 1's DiscoNet
        "disconet-kd-M1+M2+M3",
    ]
    assert rows[1].job.kd_layers == ("H",) and rows[0].job.teacher is None


def test_table_two_has_the_papers_seven_rows_with_the_papers_message_level():
    rows = plan_rows("ablation-kd", JobFactory(get_config("paper"), "data-fingerprint"))
    assert [r.job.kd_layers for r in rows][-2:] == [
        ("H", "M1", "M2", "M3", "M4"),
        ("M1", "M2", "M3", "M4"),
    ]
    assert len(rows) == 7


def test_a_distilled_method_is_scored_beside_its_teacher(jobs):
    """`bench disconet` trains the teacher and DiscoNet "and scores them": its table had no
    teacher row, so the gap DiscoNet closes could not be read from it."""
    table1 = {r.key: r for r in plan_rows("all", jobs)}
    rows = plan_rows("disconet", jobs)
    assert [(r.key, r.label) for r in rows] == [
        ("upper-bound", "Upper-bound"),
        ("disconet", "DiscoNet"),
    ]
    assert rows[0].job == table1["upper-bound"].job == rows[1].job.teacher
    assert [r.key for r in plan_rows("v2vnet", jobs)] == ["v2vnet"]
    assert [r.key for r in plan_rows("upper-bound", jobs)] == ["upper-bound", "upper-bound+late"]


def test_titles_name_the_papers_table():
    assert "Table 1" in results_title("all")
    assert "Table 3" in results_title("ablation-fusion")
    assert "Table 2" in results_title("ablation-kd")
    assert results_title("disconet").endswith("disconet")


def test_unknown_target(jobs):
    with pytest.raises(ValueError, match="unknown method 'nope'; allowed: lower-bound"):
        plan_rows("nope", jobs)


def test_the_float32_line_names_lambda_kd_only_where_a_layer_is_distilled() -> None:
    """`--set train.kd_layers=` trains no KD: the line said "lambda_kd 3 instead of 10" anyway."""
    line = float32_schedule_line(get_config("cpu"), get_config("cpu").for_float32_fallback())
    assert "60 steps an epoch instead of 150 and lambda_kd 3 instead of 1 (" in line
    no_kd = get_config("cpu", ["train.kd_layers="])
    line = float32_schedule_line(no_kd, no_kd.for_float32_fallback())
    assert "60 steps an epoch instead of 150 (" in line and "lambda_kd" not in line.split("(")[0]
    assert "--set train.lambda_kd" not in line
    asked = get_config("cpu", ["train.kd_layers=", "train.steps_per_epoch=150"])
    assert float32_schedule_line(asked, asked.for_float32_fallback()) == ""


def test_the_command_line_knows_every_suite_the_runner_plans():
    """command.py keeps its own list (it must not import the runner's torch): the two agree."""
    from benchmark import command, plan, runner
    from models.registry import RESERVED_NAMES

    assert command.SUITES == plan.SUITES == RESERVED_NAMES  # no method may take a suite's name
    assert command.EVAL_SPLITS == runner.EVAL_SPLITS
    jobs = JobFactory(get_config("smoke"), "data")
    assert all(plan_rows(suite, jobs) for suite in plan.SUITES)


def test_every_network_is_tied_to_its_dataset_and_input_grid() -> None:
    """A checkpoint is reused only for the dataset it trained on: each job carries the factory's
    dataset fingerprint (its teacher too), and the holistic upper-bound reads the teacher grid."""
    cpu = get_config("cpu")
    rows = plan_rows("all", JobFactory(cpu, "dataset-a"))
    for job in training_order(rows):
        assert job.data_fingerprint == "dataset-a" == job.describe()["data_fingerprint"]
        assert job.teacher is None or job.teacher.data_fingerprint == "dataset-a"
        assert job.input_grid == ("teacher" if job.method == "upper-bound" else "own")
    other = {r.key: r.job for r in plan_rows("all", JobFactory(cpu, "dataset-b"))}
    assert all(other[r.key] != r.job for r in rows)  # other data: other networks


def test_results_folders_name_the_scored_dataset_and_split() -> None:
    from benchmark.runner import results_folder

    fp = "0123456789abcdef"
    assert results_folder(Path("o"), "all", "smoke") == Path("o/all")
    assert results_folder(Path("o"), "all", "smoke", eval_split="val") == Path("o/all-val")
    assert results_folder(Path("o"), "all", "smoke", (), fp) == Path("o/all-eval-01234567")
    assert results_folder(Path("o"), "all", "smoke", (), fp, "val") == Path(
        "o/all-eval-01234567-val"
    )


def test_seeds_are_checked_at_both_ends() -> None:
    from benchmark.runner import check_seed, check_seeds

    assert check_seed(0) == 0 and check_seed(2**32 - 1) == 2**32 - 1
    for bad in (-1, 2**32):
        with pytest.raises(ValueError, match=f"--seed {bad}: expected a whole number"):
            check_seed(bad)
    assert check_seeds([2, 0, 1]) == (2, 0, 1)
    with pytest.raises(ValueError, match="expected distinct whole numbers"):
        check_seeds([])


@pytest.mark.parametrize(
    ("target", "heading", "on_screen"),
    [
        ("ablation-kd", "| KD layers | AP@0.5 |", False),
        ("ablation-fusion", "| Collaboration strategy |", False),
        ("compression", "## DiscoNet's message compressed", True),
        ("all", "## The paper's ordering on this run", True),
    ],
)
def test_each_target_writes_its_own_section(tmp_path, target, heading, on_screen) -> None:
    """results.md carries the target's table (Table 2's gains, Table 3's, the compression
    curve, Table 1's ordering); Table 1's and the compression one are printed too."""
    from types import SimpleNamespace

    from benchmark.report import MethodResult
    from benchmark.runner import _write_report

    def row(key: str, label: str, ap: float, sent: int = 4096) -> MethodResult:
        return MethodResult("disconet", label, False, True, False, ap, ap, sent, {"row": key})

    rows = [
        row("disconet-nokd", "DiscoNet KD none", 0.5),
        row("disconet-kd", "DiscoNet KD H", 0.6),
        row("disconet", "DiscoNet", 0.7, 8192),
        row("disconet-r2", "DiscoNet(2)", 0.65),
        row("v2vnet", "V2VNet", 0.6, 16384),
    ]
    said: list[str] = []
    data = SimpleNamespace(eval_root=None, eval_split="val", root=Path("d"), fingerprint="f")
    _write_report(target, rows, tmp_path, get_config("smoke"), {}, data, 12, said.append)
    md = (tmp_path / "results.md").read_text()
    assert heading in md and "Scored on the 12 val frames, not on test." in md
    assert md.startswith(f"# {results_title(target)}")
    assert any(heading in line for line in said) == on_screen
    assert said[-1].startswith("wrote ") and said[-1].endswith("results.md")


def test_a_variant_of_the_float32_schedule_alone_gets_its_own_default_folder() -> None:
    """`--set train.float32_steps_per_epoch=50` leaves the bfloat16 networks as they are but
    trains other ones on a CPU without bfloat16: their checkpoints must not share the plain
    folder; repeating the config's own value is no variant."""
    from benchmark.runner import default_out_dir

    plain = default_out_dir("cpu")
    assert plain.name == "cpu"
    assert default_out_dir("cpu", ["train.float32_steps_per_epoch=60"]) == plain
    variant = default_out_dir("cpu", ["train.float32_steps_per_epoch=50"])
    assert variant.parent == plain.parent and variant.name.startswith("cpu-")
    # two such variants train differently there: each its own folder, and neither is named
    # by the plain config's fingerprint (both were `cpu-<plain fingerprint>`)
    other = default_out_dir("cpu", ["train.float32_steps_per_epoch=40"])
    assert other != variant and plain.parent / f"cpu-{get_config('cpu').fingerprint()[:8]}" not in (
        variant,
        other,
    )


def test_the_budget_line_says_when_an_epoch_ends_with_the_data():
    """An epoch is one pass at most: 320 frames make 80 batches of 4, so `cpu` with every 25th
    key frame trained 12 x 80 steps, not its 12 x 150; only the step count in the budget line
    said so, and a pre-registration of session 66 read past it."""
    from benchmark.configs import CPU

    short = _describe_budget(CPU, train_frames=320, test_frames=220)
    assert (
        "12 epochs x 80 steps (an epoch ends with the data: not train.steps_per_epoch=150)" in short
    )
    assert "= 3840 frame passes (of 320 training frames)" in short
    full = _describe_budget(CPU, train_frames=1600, test_frames=220)
    assert "12 epochs x 150 steps x 4 frames = 7200 frame passes" in full
    assert "ends with the data" not in full
