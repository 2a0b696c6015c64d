"""benchmarks/bench_models.py: which network each setting times. Its `cpu` is the models'
preset (widths 16..256), not the network `bench --config cpu` trains (8..128); that one has its
own name now, so a speed figure says which network it is of."""

from __future__ import annotations

import pytest
from bench_fixtures import benchmark_script

from benchmark.configs import CPU, SMOKE, model_config_for, with_overrides
from models.config import ModelConfig


@pytest.fixture(scope="module")
def script():
    with benchmark_script("bench_models") as module:
        yield module


def test_bench_settings_are_the_networks_bench_trains(script):
    assert script.model_config("bench-cpu") == model_config_for(CPU)
    assert script.model_config("bench-smoke") == model_config_for(SMOKE)
    assert script.model_config("bench-cpu").backbone.widths == (8, 16, 32, 64, 128)
    assert script.model_config("cpu") == ModelConfig.cpu()  # issue 4's CPU setting, as before
    assert script.describe("bench-cpu") == (
        "bench-cpu: 13 x 128 x 128 BEV, widths 8..128, message 32 x 32 x 32, 3 anchors a cell"
    )


def test_an_unknown_setting_is_refused_with_the_allowed_ones(script):
    with pytest.raises(ValueError) as info:
        script.model_config("bench-huge")
    assert str(info.value) == (
        "unknown setting 'bench-huge'; allowed: cpu, paper, bench-smoke, bench-demo, bench-cpu, bench-paper"
    )


def test_set_times_a_variant_of_a_bench_network_beside_its_baseline(script):
    overrides = script.parse_overrides(["", "model.widths=(8,16,64,64,128)"], ["bench-cpu"] * 2)
    assert overrides == [(), ("model.widths=(8,16,64,64,128)",)]
    assert script.setting_labels(["bench-cpu"] * 2, overrides) == ["bench-cpu", "bench-cpu/2"]
    wide = script.model_config("bench-cpu", overrides[1])
    assert wide.backbone.widths == (8, 16, 64, 64, 128)
    assert wide == model_config_for(with_overrides(CPU, overrides[1]))
    assert script.describe("bench-cpu", overrides[1]) == (
        "bench-cpu (--set model.widths=(8,16,64,64,128)): 13 x 128 x 128 BEV, widths "
        "8,16,64,64,128, message 64 x 32 x 32, 3 anchors a cell"
    )
    assert script.parse_overrides([], ["bench-cpu", "cpu"]) == [(), ()]


def test_set_is_refused_where_it_cannot_apply(script):
    with pytest.raises(ValueError, match="once per setting"):
        script.parse_overrides(["model.collab_level=3"], ["bench-cpu", "bench-smoke"])
    with pytest.raises(ValueError, match="apply to the bench-\\* settings"):
        script.model_config("cpu", ("model.collab_level=3",))
    with pytest.raises(ValueError, match="model.widths=eight.*whole numbers .*got 'eight'"):
        script.model_config("bench-cpu", ("model.widths=eight",))
