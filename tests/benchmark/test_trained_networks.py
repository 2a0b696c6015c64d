"""benchmarks/trained_networks.py: how the scoring scripts name a trained network (and refuse
a bad name with one line)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import pytest
import torch
from bench_fixtures import FakeReader, benchmark_script

from benchmark.cache import anchors_khw5, build_cache
from benchmark.configs import SMOKE, get_config, with_overrides
from benchmark.data import FrameDataset
from benchmark.train import train_job
from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SyntheticSource


@pytest.fixture(scope="module")
def script():
    with benchmark_script("trained_networks") as module:
        yield module


@pytest.fixture(scope="module")
def parse_network(script):
    return script.parse_network


def test_plain_network_is_the_configs_own_row(parse_network):
    config = get_config("cpu")
    row, run, trained_with = parse_network("disconet@runs/cpu-150", config, "data")
    assert (row.key, row.label, run) == ("disconet", "DiscoNet", Path("runs/cpu-150"))
    assert trained_with == config
    assert row.job.kd_layers == config.train.kd_layers and row.job.teacher is not None


def test_variant_network_is_built_and_labelled_with_its_settings(parse_network):
    config = get_config("cpu")
    row, run, trained_with = parse_network(
        "disconet@runs/nokd@train.kd_layers=()@train.steps_per_epoch=300", config, "data"
    )
    assert run == Path("runs/nokd")
    assert trained_with.train.kd_layers == () and trained_with.train.steps_per_epoch == 300
    assert row.job.kd_layers == () and row.job.teacher is None  # the no-KD network it loads
    assert row.label == "DiscoNet [train.kd_layers=(), train.steps_per_epoch=300]"
    # the variant's checkpoint check uses the variant's settings, not the config's
    assert trained_with.fingerprint() != config.fingerprint()


def test_a_network_trained_on_other_frames_is_a_variant_scored_on_the_same_ones(parse_network):
    config = get_config("cpu")
    row, _, trained_with = parse_network(
        "disconet@runs/x@data.train_frame_stride=1@data.max_train_frames=8000", config, "data"
    )
    assert (trained_with.data.train_frame_stride, trained_with.data.max_train_frames) == (1, 8000)
    assert trained_with.fingerprint() != config.fingerprint()
    assert row.label == "DiscoNet [data.train_frame_stride=1, data.max_train_frames=8000]"


def test_ablation_rows_are_named_by_their_keys(parse_network):
    config = get_config("cpu")
    row, _, _ = parse_network("sum-kd@runs/ablation-fusion", config, "data")
    assert (row.job.run_name, row.method, row.job.kd_layers) == (
        "sum-kd",
        "sum",
        ("H", "M1", "M2", "M3"),
    )
    row, _, _ = parse_network("disconet-nokd@runs/ablation-fusion", config, "data")
    assert row.job.run_name == "disconet-nokd" and row.job.teacher is None
    row, _, _ = parse_network("disconet-kd-H@runs/ablation-kd", config, "data")
    assert row.job.kd_layers == ("H",)
    # a method no suite has is the network `v2xsim bench METHOD` trains (it failed before)
    row, _, _ = parse_network("v2vnet-zero-state@runs/all", config, "data")
    assert (row.job.run_name, row.method, row.job.teacher) == (
        "v2vnet-zero-state",
        "v2vnet-zero-state",
        None,
    )
    assert row.label == "V2VNet (zero state)"
    # Table 1's own rows keep their Table 1 meaning
    row, _, _ = parse_network("lower-bound@runs/ablation-fusion", config, "data")
    assert row.job.run_name == "lower-bound" and row.label == "Lower-bound"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("disconet", "expected ROW@RUN_DIR"),
        ("disconet@", "expected ROW@RUN_DIR"),
        ("discnet@runs/x", "ROW one of"),
        ("disconet@runs/x@eval.merge_iou=None", "changes how it is scored"),
        ("disconet@runs/x@data.frame_stride=1", "changes how it is scored"),
        ("disconet@runs/x@train.no_such_field=1", "no_such_field"),
    ],
)
def test_bad_network_is_a_one_line_error(parse_network, spec, message):
    with pytest.raises(SystemExit) as err:
        parse_network(spec, get_config("cpu"), "data")
    text = str(err.value)
    assert message in text and "\n" not in text and spec in text


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, parse_network) -> Path:
    """A run folder holding a smoke-trained lower-bound network (dataset fingerprint "fake")."""
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("run")
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, out / "cache", progress=False)
    data = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=4)
    row, _, _ = parse_network(f"lower-bound@{out}", SMOKE, "fake")
    train_job(row.job, SMOKE, data, out, seed=0, progress=False)
    return out


def test_load_network_gives_the_trained_network(script, smoke_run):
    row, run, trained_with = script.parse_network(f"lower-bound@{smoke_run}", SMOKE, "fake")
    model = script.load_network(row, run, trained_with)
    assert not model.training


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        # trained with lr 1e-3: named as another variant, its checkpoint is refused
        ("lower-bound@{run}@train.lr=0.5", "trained with other settings of config"),
        # a row that borrows another job's weights (Who2com: When2com's), not trained here
        ("who2com@{run}", "not trained yet"),
        ("upper-bound@{run}", "not trained yet"),
    ],
)
def test_load_network_refuses_with_one_line(script, smoke_run, spec, message):
    row, run, trained_with = script.parse_network(spec.format(run=smoke_run), SMOKE, "fake")
    with pytest.raises(SystemExit) as err:
        script.load_network(row, run, trained_with)
    text = str(err.value)
    assert message in text and "\n" not in text and row.key in text


def test_set_scores_every_network_with_a_variant_of_the_config(script, smoke_run):
    """`--set eval.merge_iou=...` (a `bench --set` variant's post-processing) was refused per
    network and had no shared form, so such a variant's AP got no intervals."""
    config = script.shared_config("smoke", ["eval.merge_iou=0.3", "eval.nms_iou=0.2"])
    assert (config.eval.merge_iou, config.eval.nms_iou) == (0.3, 0.2)
    row, run, trained_with = script.parse_network(f"lower-bound@{smoke_run}", config, "fake")
    assert not script.load_network(row, run, trained_with).training  # the same network
    with pytest.raises(SystemExit, match="--set 'eval.merge_iou=2'") as err:
        script.shared_config("smoke", ["eval.merge_iou=2"])
    assert "\n" not in str(err.value)


def test_load_network_takes_a_network_trained_on_the_float32_schedule(script, tmp_path):
    """A network trained where the CPU had no bfloat16 (`BenchConfig.for_float32_fallback`) is
    the named config's network too; one trained on another schedule is still refused."""
    config = with_overrides(SMOKE, ["train.float32_steps_per_epoch=2"])
    cache = build_cache(FakeReader(frames=2), "fake", config, tmp_path / "cache", progress=False)
    data = FrameDataset(cache, "train", config.grid, anchors_khw5(config), max_frames=4)
    row, run, trained_with = script.parse_network(f"lower-bound@{tmp_path}", config, "fake")
    train_job(row.job, config.for_float32_fallback(), data, tmp_path, seed=0, progress=False)
    assert not script.load_network(row, run, trained_with).training
    with pytest.raises(SystemExit, match="trained with other settings of config"):
        script.load_network(row, run, SMOKE)  # 4 steps an epoch in any precision


def test_difference_lines_neighbours_or_every_pair(script):
    import numpy as np

    from benchmark.significance import BootstrapAP

    names = ["a", "b", "c"]
    boot = {0.5: [BootstrapAP(ap, np.full(4, ap)) for ap in (0.9, 0.8, 0.6)]}
    neighbours = script.difference_lines(names, boot)
    assert [line.split(":")[0] for line in neighbours] == ["a - b", "b - c"]
    every = script.difference_lines(names, boot, every_pair=True)
    assert [line.split(":")[0] for line in every] == ["a - b", "a - c", "b - c"]
    assert every[1].startswith("a - c: AP@0.5: +30.0 [+30.0, +30.0], ahead in 100.0 %")


@pytest.mark.parametrize(
    ("stride", "says"),
    [
        (1, "every key frame"),
        (2, "every 2nd key frame"),
        (3, "every 3rd key frame"),
        (5, "every 5th key frame"),
        (11, "every 11th key frame"),
        (13, "every 13th key frame"),
        (21, "every 21st key frame"),
        (112, "every 112th key frame"),
    ],
)
def test_describe_val_names_the_stride_as_an_ordinal(script, stride, says):
    config = dataclasses.replace(
        SMOKE, data=dataclasses.replace(SMOKE.data, val_frame_stride=stride)
    )
    assert script.describe_val([None] * 7, config) == f"val: 7 frames ({says})"


def _args(script, *argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    script.add_arguments(parser)
    script.add_val_arguments(parser)
    return parser.parse_args(list(argv))


def test_resolve_applies_the_val_stride_and_the_training_data_is_not_held_out(script, tmp_path):
    data, run = tmp_path / "data", tmp_path / "run"
    generate_dataset(
        SyntheticSource(seed=0, frames=2), GenerateOptions(out_dir=data, scenes=10, progress=False)
    )
    common = (f"lower-bound@{run}", "--config", "smoke", "--data", str(data))
    same = str(tmp_path / "other" / ".." / "data")  # the training dataset, spelled otherwise
    nets = script.resolve(_args(script, *common, "--val-frame-stride", "3", "--eval-data", same))
    assert nets.config.data.val_frame_stride == 3 and nets.held_out is None
    assert nets.rows == [(nets.rows[0][0], run)] and nets.rows[0][0].key == "lower-bound"
    for bad in ("0", "x", "-2"):
        with pytest.raises(SystemExit, match=f"--val-frame-stride '{bad}': must be a whole"):
            script.resolve(_args(script, *common, "--val-frame-stride", bad))


def test_a_held_out_dataset_is_scored_in_full_and_has_no_train_frames(script, monkeypatch):
    calls = []
    monkeypatch.setattr(script.Networks, "_frames", lambda self, *a, **kw: calls.append((a, kw)))
    plain = script.Networks(SMOKE, None, "fp", [], [])
    held = script.Networks(SMOKE, None, "fp", [], [], held_out=Path("held"))
    plain.test_set()
    held.test_set()
    assert calls == [
        (("test", "cache", SMOKE.data.max_test_frames), {"progress": False}),
        (("test", "cache", None), {"splits": ("test",), "progress": True}),
    ]
    with pytest.raises(SystemExit, match="--eval-data held: its train frames are not the ones"):
        held.train_set()


def test_visibility_subsets_split_every_car_into_seen_by_self_and_others_only(script, monkeypatch):
    import numpy as np

    from benchmark import visibility

    seen = [np.array([True, False, True]), np.array([False])]
    monkeypatch.setattr(visibility, "seen_by_self", lambda *args: seen)

    class Frames:
        def __len__(self) -> int:
            return 2

        def frame_labels(self, i: int) -> int:
            return i

    nets = script.Networks(SMOKE, None, "fp", [], [])
    subsets = script.visibility_subsets(nets, Frames())
    assert list(subsets) == list(script.SUBSETS)
    assert [m.tolist() for m in subsets["all"]] == [[True, True, True], [True]]
    assert [m.tolist() for m in subsets["seen by self"]] == [[True, False, True], [False]]
    assert [m.tolist() for m in subsets["others only"]] == [[False, True, False], [True]]


def test_train_frames_are_frames_the_network_trained_on(script, monkeypatch):
    """They were spread over every cached train frame: a `max_train_frames` training had seen
    few of them (smoke: 2 of 4; session 63, an audit)."""
    import numpy as np

    from benchmark.data import spread_subset

    class Frames:
        def __init__(self, max_frames):
            self.frame_ids = spread_subset(220, max_frames)

    monkeypatch.setattr(script.Networks, "_frames", lambda self, s, f, n=None, **kw: Frames(n))
    trained_with = dataclasses.replace(
        SMOKE, data=dataclasses.replace(SMOKE.data, max_train_frames=8)
    )
    nets = script.Networks(SMOKE, None, "fp", [], [trained_with])
    trained = spread_subset(220, 8)
    scored = nets.train_set(4).frame_ids
    assert len(scored) == 4 and np.isin(scored, trained).all()
    assert nets.train_set(None).frame_ids.tolist() == trained.tolist()


def test_a_missing_training_dataset_is_one_line(script, tmp_path):
    """A traceback from `dataset_fingerprint` before (session 63)."""
    args = _args(script, f"lower-bound@{tmp_path}", "--config", "smoke", "--data", str(tmp_path))
    with pytest.raises(SystemExit, match=f"^--data {tmp_path}: no dataset tables in "):
        script.resolve(args)


def test_networks_with_one_label_are_told_apart_by_their_run(script, parse_network):
    specs = ["lower-bound@runs/s0", "lower-bound@runs/s1", "upper-bound@runs/s0"]
    networks = [parse_network(spec, SMOKE, "fp") for spec in specs]
    assert script.network_names(networks) == [
        "Lower-bound @ runs/s0",
        "Lower-bound @ runs/s1",
        "Upper-bound",
    ]


@pytest.mark.parametrize("bad", ["foo", "1.5", "", "0", "nan", "none,x"])
def test_select_on_val_refuses_a_bad_merge_before_anything_is_read(bad):
    with benchmark_script("select_on_val") as select_on_val:
        with pytest.raises(ValueError, match="is neither none nor an IoU in \\(0, 1\\]"):
            select_on_val.parse_merges(bad)
        assert select_on_val.parse_merges("none,0.5,1") == [None, 0.5, 1.0]


def test_edge_weight_lines_say_0_cars_for_an_empty_subset():
    """With no entry that has a partner, `np.concatenate([])` ended the script (session 63)."""
    import numpy as np

    with benchmark_script("edge_weight_by_visibility") as script:
        empty = script.subset_lines({True: [], False: []}, {True: [], False: []})
        assert empty == ["  seen by self       0 cars", "  others only        0 cars"]
        ego = {True: [np.array([0.6, 0.4])], False: []}
        partner = {True: [np.array([0.2, 0.5])], False: []}
        seen, hidden = script.subset_lines(ego, partner)
        assert seen == (
            "  seen by self       2 cars: ego W_ii 0.500 (median 0.500), largest partner W_ji "
            "0.350; partner > ego on 50.0 %"
        )
        assert hidden == "  others only        0 cars"
