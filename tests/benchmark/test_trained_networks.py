"""benchmarks/trained_networks.py: how the scoring scripts name a trained network (and refuse
a bad name with one line)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from benchmark.configs import get_config

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "trained_networks.py"


@pytest.fixture(scope="module")
def parse_network():
    spec = importlib.util.spec_from_file_location("trained_networks", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["trained_networks"] = module  # its dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        yield module.parse_network
    finally:
        sys.modules.pop("trained_networks", None)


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


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("disconet", "expected ROW@RUN_DIR"),
        ("disconet@", "expected ROW@RUN_DIR"),
        ("discnet@runs/x", "ROW one of"),
        ("disconet@runs/x@eval.merge_iou=None", "changes how it is scored"),
        ("disconet@runs/x@train.no_such_field=1", "no_such_field"),
    ],
)
def test_bad_network_is_a_one_line_error(parse_network, spec, message):
    with pytest.raises(SystemExit) as err:
        parse_network(spec, get_config("cpu"), "data")
    text = str(err.value)
    assert message in text and "\n" not in text and spec in text
