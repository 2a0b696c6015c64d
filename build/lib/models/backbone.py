"""MotionNet-style U-Net encoder and decoder (paper appendix), for one frame per agent.

Encoder level k (k = 0..4) has ``widths[k]`` channels at ``1 / 2**k`` of the input grid:
level 0 = two 3x3 conv-BN-ReLU at full resolution; level k >= 1 = a stride-2 3x3 conv-BN-ReLU
and a 3x3 conv-BN-ReLU. After levels 1 and 2 the reference code's ``Conv3D`` 1x1x1 blocks
(conv-BN-ReLU, the appendix lists them) act on a single frame as 1x1 conv-BN-ReLU.

Decoder stage d = 1..4 upsamples (nearest, x2) the previous map, concatenates encoder level
``4 - d`` and applies two 3x3 conv-BN-ReLU down to ``widths[4 - d]`` channels.

The paper's M1, M2, ... are the decoded maps *after* collaboration (the ones KD pairs), so they
are numbered from the first stage that sees the fused map (`post_collaboration_maps`): with the
message on 1/8 (the paper's 256 x 32 x 32) that is every stage, M1 at 1/8 ... M4 at full
resolution; with the message on 1/4 (the `cpu` config) the 1/8 stage is computed from the
agent's own deeper levels alone, so M1 is the 1/4 stage and there is no M4.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from models.config import NUM_LEVELS, BackboneConfig


def conv_bn_relu(c_in: int, c_out: int, kernel: int = 3, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


def upsample2(x: torch.Tensor, mode: str) -> torch.Tensor:
    """x2 upsampling. Bilinear (align_corners=False) places coarse cell o where nearest does,
    at fine position 2o + 0.5, but varies smoothly between cells instead of in 2 x 2 steps."""
    if mode == "nearest":
        return F.interpolate(x, scale_factor=2.0, mode="nearest")
    return F.interpolate(x, scale_factor=2.0, mode=mode, align_corners=False)


def head_input(decoded: list[torch.Tensor], head_maps: int, mode: str) -> torch.Tensor:
    """The map the detection head reads: the last decoded map, or it and the one before upsampled."""
    if head_maps == 1:
        return decoded[-1]
    return torch.cat([decoded[-1], upsample2(decoded[-2], mode)], 1)


def head_channels(widths: tuple[int, ...], head_maps: int) -> int:
    """Channels of `head_input`'s map: widths[0], plus widths[1] when it reads two maps."""
    return widths[0] + (widths[1] if head_maps == 2 else 0)


def decoder_stage_level(stage: int) -> int:
    """Encoder level (resolution 1 / 2**level) of decoder stage `stage` (0-based) output."""
    return NUM_LEVELS - 2 - stage


def decoded_map_stages(collab_level: int) -> dict[str, int]:
    """{"M1": stage, "M2": stage, ...}: the decoder stages (0-based) whose input includes H,
    in decoding order. Stage s sees H when its output level is at or below the collaboration
    level; the stages above it decode only the agent's own, un-fused deeper levels."""
    stages = [s for s in range(NUM_LEVELS - 1) if decoder_stage_level(s) <= collab_level]
    return {f"M{n}": s for n, s in enumerate(stages, start=1)}


def post_collaboration_maps(collab_level: int) -> dict[str, int]:
    """The maps KD can pair, each with its encoder level: "H" (the fused map) and the decoded
    maps after it (`decoded_map_stages`)."""
    decoded = decoded_map_stages(collab_level)
    return {"H": collab_level, **{name: decoder_stage_level(s) for name, s in decoded.items()}}


class Encoder(nn.Module):
    """FloatTensor[N, C_in, S, S] -> list of 5 maps, level k: [N, widths[k], S / 2**k, S / 2**k]."""

    def __init__(self, config: BackboneConfig) -> None:
        super().__init__()
        w = config.widths
        stages = [nn.Sequential(conv_bn_relu(config.in_channels, w[0]), conv_bn_relu(w[0], w[0]))]
        for k in range(1, NUM_LEVELS):
            layers = [conv_bn_relu(w[k - 1], w[k], stride=2), conv_bn_relu(w[k], w[k])]
            if k in (1, 2):
                layers.append(conv_bn_relu(w[k], w[k], kernel=1))
            stages.append(nn.Sequential(*layers))
        self.stages = nn.ModuleList(stages)

    def forward(self, bev: torch.Tensor) -> list[torch.Tensor]:
        levels = []
        x = bev
        for stage in self.stages:
            x = stage(x)
            levels.append(x)
        return levels


class Decoder(nn.Module):
    """Encoder levels (level ``collab_level`` replaced by the fused map) -> 4 stage outputs."""

    def __init__(self, config: BackboneConfig) -> None:
        super().__init__()
        w = config.widths
        self.upsample = config.upsample
        self.stages = nn.ModuleList(
            nn.Sequential(conv_bn_relu(w[k + 1] + w[k], w[k]), conv_bn_relu(w[k], w[k]))
            for k in range(NUM_LEVELS - 2, -1, -1)
        )

    def forward(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        """The four stage outputs, coarsest first (stage s at `decoder_stage_level(s)`)."""
        x = levels[-1]
        outs = []
        for d, stage in enumerate(self.stages):
            skip = levels[decoder_stage_level(d)]
            x = stage(torch.cat([upsample2(x, self.upsample), skip], 1))
            outs.append(x)
        return outs
