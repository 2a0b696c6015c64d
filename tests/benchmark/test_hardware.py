"""The precision training gets on this machine, and the name it is recorded under."""

from __future__ import annotations

import pytest
import torch

from benchmark import hardware
from benchmark.hardware import (
    BFLOAT16,
    BFLOAT16_CHANNELS_LAST,
    FLOAT32,
    FLOAT32_CHANNELS_LAST,
    cpu_has_amx,
    cpu_has_bf16,
    describe_precision,
    machine_name,
    training_precision,
    uses_autocast,
    uses_channels_last,
)

SKYLAKE = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) Processor @ 2.00GHz
flags\t\t: fpu avx2 avx512f avx512bw avx512vl
"""
SAPPHIRE_RAPIDS = SKYLAKE.replace("avx512vl", "avx512vl avx512_bf16 amx_tile amx_bf16")
ZEN4 = SKYLAKE.replace("avx512vl", "avx512vl avx512_bf16").replace(
    "Intel(R) Xeon(R) Processor @ 2.00GHz", "AMD EPYC"
)
CPU = torch.device("cpu")


def test_bf16_needs_the_whole_flag() -> None:
    assert not cpu_has_bf16(SKYLAKE)
    assert cpu_has_bf16(SAPPHIRE_RAPIDS)
    assert cpu_has_bf16(SKYLAKE.replace("avx2", "avx2 avx512_bf16"))
    assert not cpu_has_bf16(SKYLAKE.replace("avx2", "avx2 avx512_bf16x"))
    assert not cpu_has_bf16("")


def test_machine_name_is_the_cpu_model() -> None:
    assert machine_name(CPU, SKYLAKE) == "Intel(R) Xeon(R) Processor @ 2.00GHz"
    assert machine_name(CPU, "flags : avx2\n")  # no model line: still some name


def test_machine_name_tells_cpus_of_one_model_name_apart() -> None:
    zen5 = "processor\t: 0\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\n"
    zen5 += zen5.replace("processor\t: 0", "processor\t: 1")  # the first core's fields count
    assert machine_name(CPU, zen5) == "AMD EPYC (family 26 model 2)"
    assert machine_name(CPU, zen5.replace(": 26", ": 25").replace(": 2\n", ": 17\n")) == (
        "AMD EPYC (family 25 model 17)"
    )


@pytest.mark.parametrize(
    ("asked", "cpu", "expected"),
    [
        (False, "skylake", FLOAT32),
        (False, "sapphire_rapids", FLOAT32),
        (False, "zen4", FLOAT32),
        (True, "skylake", FLOAT32_CHANNELS_LAST),
        (True, "sapphire_rapids", BFLOAT16),
        (True, "zen4", BFLOAT16_CHANNELS_LAST),
    ],
)
def test_bf16_only_where_asked_and_native(monkeypatch, asked, cpu, expected) -> None:
    cpuinfo = {"skylake": SKYLAKE, "sapphire_rapids": SAPPHIRE_RAPIDS, "zen4": ZEN4}[cpu]
    monkeypatch.setattr(hardware, "_cpuinfo", lambda: cpuinfo)
    assert training_precision(asked, CPU) == expected


def test_channels_last_where_asked_or_as_the_faster_layout() -> None:
    """NHWC where asked, for the float32 fallback (1.2-1.3x faster) and for bfloat16 without AMX
    (1.1-1.3x); bfloat16 with AMX and plain float32 only on ask."""
    assert uses_channels_last(FLOAT32_CHANNELS_LAST, False)
    assert uses_channels_last(BFLOAT16_CHANNELS_LAST, False)
    assert not uses_channels_last(FLOAT32, False) and not uses_channels_last(BFLOAT16, False)
    assert uses_channels_last(FLOAT32, True) and uses_channels_last(BFLOAT16, True)


def test_autocast_only_for_the_bfloat16_precisions() -> None:
    assert uses_autocast(BFLOAT16) and uses_autocast(BFLOAT16_CHANNELS_LAST)
    assert not uses_autocast(FLOAT32) and not uses_autocast(FLOAT32_CHANNELS_LAST)


def test_the_log_says_when_bf16_falls_back(monkeypatch) -> None:
    monkeypatch.setattr(hardware, "_cpuinfo", lambda: SKYLAKE)
    line = describe_precision(True, CPU)
    assert line.startswith("precision: float32, channels_last on ")
    assert "no avx512_bf16 / amx_bf16" in line
    assert "\n" not in line
    assert "autocast_bf16 is on" not in describe_precision(False, CPU)
    monkeypatch.setattr(hardware, "_cpuinfo", lambda: SAPPHIRE_RAPIDS)
    assert describe_precision(True, CPU).startswith("precision: bfloat16 autocast on ")


def test_amx_is_told_apart_from_avx512_bf16() -> None:
    assert cpu_has_amx(SAPPHIRE_RAPIDS)
    assert cpu_has_bf16(ZEN4) and not cpu_has_amx(ZEN4)
    assert not cpu_has_amx(SKYLAKE) and not cpu_has_amx("")


def test_the_log_says_why_bf16_without_amx_trains_channels_last(monkeypatch) -> None:
    """bfloat16 without AMX trains in channels_last: the line before training says so, and why."""
    monkeypatch.setattr(hardware, "_cpuinfo", lambda: ZEN4)
    line = describe_precision(True, CPU)
    assert line.startswith(
        "precision: bfloat16 autocast, channels_last on AMD EPYC (avx512_bf16 without AMX"
    )
    assert "\n" not in line
    monkeypatch.setattr(hardware, "_cpuinfo", lambda: SAPPHIRE_RAPIDS)
    assert describe_precision(True, CPU) == (
        "precision: bfloat16 autocast on Intel(R) Xeon(R) Processor @ 2.00GHz"
    )


def test_scoring_layout_is_channels_last_on_a_cpu_only():
    from benchmark.hardware import scoring_memory_format

    assert scoring_memory_format(torch.device("cpu")) == torch.channels_last
    assert scoring_memory_format(torch.device("cuda")) == torch.contiguous_format


def test_a_gpu_trains_bfloat16_only_where_asked_and_native(monkeypatch) -> None:
    """A V100 or T4 emulates bfloat16 (slower than float32, no cuDNN bfloat16 convolutions):
    it trains float32, as a CPU without avx512_bf16 does; every GPU got bfloat16 before."""
    cuda = torch.device("cuda")  # only compared, never used: no GPU needed
    monkeypatch.setattr(hardware, "gpu_has_bf16", lambda: True)
    assert training_precision(False, cuda) == FLOAT32
    assert training_precision(True, cuda) == BFLOAT16
    monkeypatch.setattr(hardware, "gpu_has_bf16", lambda: False)
    assert training_precision(True, cuda) == FLOAT32
    monkeypatch.setattr(hardware.torch.cuda, "get_device_name", lambda device: "Tesla T4")
    monkeypatch.setattr(hardware.torch.cuda, "get_device_capability", lambda device: (7, 5))
    line = describe_precision(True, cuda)
    assert line == (
        "precision: float32 on Tesla T4 (train.autocast_bf16 is on, but this GPU has no "
        "native bfloat16)"
    )  # and no TF32 below Ampere
    monkeypatch.setattr(hardware.torch.cuda, "get_device_name", lambda device: "NVIDIA A100")
    monkeypatch.setattr(hardware.torch.cuda, "get_device_capability", lambda device: (8, 0))
    assert describe_precision(False, cuda) == (
        "precision: float32 on NVIDIA A100; cuDNN runs its float32 convolutions in TF32 on this GPU"
    )
    assert "TF32" not in describe_precision(True, torch.device("cpu"))


def test_machine_name_reads_the_first_core_and_skips_empty_fields(monkeypatch) -> None:
    """The first core's non-empty fields; /proc/cpuinfo's model name before platform's guess
    ("x86_64"); family and model only when both are there."""
    monkeypatch.setattr(hardware.platform, "processor", lambda: "x86_64")
    two = "model name\t: \nmodel name\t: AMD EPYC\ncpu family\t: 25\nmodel\t\t: 17\n"
    two += "model name\t: Other CPU\ncpu family\t: 26\nmodel\t\t: 2\n"
    assert machine_name(CPU, two) == "AMD EPYC (family 25 model 17)"
    assert machine_name(CPU, "model name\t: AMD EPYC\ncpu family\t: 25\n") == "AMD EPYC"
    assert machine_name(CPU, "flags\t: avx2\n") == "x86_64"
