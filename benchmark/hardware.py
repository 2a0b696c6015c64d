"""What this machine trains with: the precision a config gets here, and the processor's name.

`train.autocast_bf16` asks for bfloat16 autocast, but a CPU runs it fast only with native
bfloat16 instructions (avx512_bf16 or AMX); elsewhere PyTorch emulates it, about twice as slow
as float32, so training falls back to float32, in channels_last (NHWC) memory format: there
oneDNN's float32 convolutions ran 1.2-1.3x as fast as in NCHW (docs/benchmark.md), while under
bfloat16 autocast channels_last was the slower one. That fallback decides how long `bench` takes
(without those instructions `cpu`'s training steps take several times as long, so `cpu` trains
fewer of them there: `BenchConfig.for_float32_fallback`) and, in the last digits, what it
learns; so it is printed before training and stored with every checkpoint and result.

Where the CPU has `avx512_bf16` but not AMX's `amx_bf16` (AMD's Zen 4 and Zen 5) bfloat16
autocast also trains in channels_last: on a Zen 4 it ran 1.1-1.3x as fast as NCHW (session 26),
the reverse of the AMX Xeon where `cpu` was first timed; on a Zen 5 `bench all --config cpu` took
49.5-51.6 minutes that way (four draws, sessions 29-30; README's timing table).
"""

from __future__ import annotations

import platform

import torch

BFLOAT16 = "bfloat16 autocast"
BFLOAT16_CHANNELS_LAST = "bfloat16 autocast, channels_last"  #: on a CPU with bfloat16, no AMX
FLOAT32 = "float32"
FLOAT32_CHANNELS_LAST = "float32, channels_last"  #: the fallback of a CPU without bfloat16
BF16_CPU_FLAGS = ("avx512_bf16", "amx_bf16")  # the /proc/cpuinfo flags of native bfloat16
AMX_BF16_FLAG = "amx_bf16"  # the matrix units that made bfloat16 fast where `cpu` was timed


def _cpuinfo() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return f.read()
    except OSError:
        return ""


def cpu_has_bf16(cpuinfo: str | None = None) -> bool:
    """True where the CPU has native bfloat16 instructions (`avx512_bf16` or `amx_bf16`)."""
    flags = set((_cpuinfo() if cpuinfo is None else cpuinfo).split())
    return any(flag in flags for flag in BF16_CPU_FLAGS)


def cpu_has_amx(cpuinfo: str | None = None) -> bool:
    """True where the CPU has AMX's bfloat16 tiles (`amx_bf16`), not only `avx512_bf16`."""
    return AMX_BF16_FLAG in set((_cpuinfo() if cpuinfo is None else cpuinfo).split())


def gpu_has_bf16() -> bool:
    """Whether the current GPU computes bfloat16 natively (compute capability 8.0, Ampere, and
    newer). Older ones (V100, T4) emulate it, slower than float32 and without cuDNN's bfloat16
    convolutions, as a CPU without avx512_bf16 does."""
    return torch.cuda.is_bf16_supported(including_emulation=False)


def training_precision(autocast_bf16: bool, device: torch.device) -> str:
    """`BFLOAT16` where the config asks for it and the device runs it natively
    (`BFLOAT16_CHANNELS_LAST` on a CPU without AMX, where NHWC is the faster layout);
    `FLOAT32_CHANNELS_LAST` where it asks on a CPU without it (the faster float32); else `FLOAT32`
    (a GPU without native bfloat16 among them: every GPU got bfloat16 before; an audit).
    """
    if autocast_bf16 and device.type == "cuda":
        return BFLOAT16 if gpu_has_bf16() else FLOAT32
    if autocast_bf16 and device.type == "cpu" and cpu_has_bf16():
        return BFLOAT16 if cpu_has_amx() else BFLOAT16_CHANNELS_LAST
    if autocast_bf16 and device.type == "cpu":
        return FLOAT32_CHANNELS_LAST
    return FLOAT32


def uses_channels_last(precision: str, channels_last_asked: bool) -> bool:
    """Whether a network trains in channels_last: where the config asks, or as the machine's
    faster layout (`FLOAT32_CHANNELS_LAST`, `BFLOAT16_CHANNELS_LAST`)."""
    return channels_last_asked or precision in (FLOAT32_CHANNELS_LAST, BFLOAT16_CHANNELS_LAST)


def scoring_device() -> torch.device:
    """Where a trained network is scored: the GPU when there, as `bench` trains. One choice for
    `bench` and the benchmarks/ scripts, which scored on the CPU on a GPU machine (an audit)."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def scoring_memory_format(device: torch.device) -> torch.memory_format:
    """The layout a trained network is scored in: scoring runs in float32, where oneDNN's CPU
    convolutions are faster in channels_last (1.2x for `cpu`'s DiscoNet on a Zen 3, session 51;
    the AP moves in the 8th digit); NCHW on a GPU."""
    return torch.channels_last if device.type == "cpu" else torch.contiguous_format


def uses_autocast(precision: str) -> bool:
    """Whether a step of this precision runs under bfloat16 autocast."""
    return precision in (BFLOAT16, BFLOAT16_CHANNELS_LAST)


def machine_name(device: torch.device, cpuinfo: str | None = None) -> str:
    """The GPU's name on CUDA, else the CPU's model name (`platform.processor()` without one),
    with its family and model numbers where /proc/cpuinfo gives them: "AMD EPYC" alone was the
    name of a Zen 4 and of a Zen 5, which train `cpu` at different speeds."""
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    fields: dict[str, str] = {}
    for line in (_cpuinfo() if cpuinfo is None else cpuinfo).splitlines():
        key, _, value = line.partition(":")
        if value.strip():  # the first core's non-empty fields, as before
            fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name") or platform.processor() or platform.machine() or "unknown CPU"
    if fields.get("cpu family") and fields.get("model"):
        name += f" (family {fields['cpu family']} model {fields['model']})"
    return name


def describe_precision(autocast_bf16: bool, device: torch.device) -> str:
    """One line for the log: the precision training uses here, and why when it is not the asked one."""
    precision = training_precision(autocast_bf16, device)
    line = f"precision: {precision} on {machine_name(device)}"
    if device.type == "cuda" and precision == FLOAT32:
        if autocast_bf16:
            line += " (train.autocast_bf16 is on, but this GPU has no native bfloat16)"
        tf32 = torch.cuda.get_device_capability(device)[0] >= 8  # Ampere and newer
        if tf32 and torch.backends.cudnn.allow_tf32:  # PyTorch's default, as the reference ran
            line += "; cuDNN runs its float32 convolutions in TF32 on this GPU"
    elif precision == FLOAT32_CHANNELS_LAST:
        line += (
            " (train.autocast_bf16 is on, but this CPU has no "
            + " / ".join(BF16_CPU_FLAGS)
            + ": training runs in float32, channels_last; on our 2-core machines float32 took"
            " 3-4.3x as long, channels_last 1.2-1.3x less than that; docs/benchmark.md)"
        )
    elif precision == BFLOAT16_CHANNELS_LAST:
        line += (
            " (avx512_bf16 without AMX's amx_bf16: channels_last, 1.1-1.3x as fast as NCHW on our"
            " 2-core Zen 4 EPYC; `bench all --config cpu` took 49.5-51.6 min on a 2-core Zen 5 EPYC,"
            " 65.9 on the AMX Xeon its 90-minute budget was first timed on; docs/benchmark.md)"
        )
    return line
