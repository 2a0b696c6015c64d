"""A collaboration method of your own, benched beside DiscoNet: `v2xsim bench gated-mean
--plugin examples/gated_mean_plugin.py` (docs/models.md, "Your own method").

Gated mean: each agent keeps its own map and adds the mean of its partners' warped maps,
weighted cell by cell by a gate it computes from both: H_i = F_i + g ⊙ mean_{j≠i} F_{j→i},
g = σ(conv1x1([F_i, mean])). It sends what DiscoNet sends (one map a frame).
"""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange, masked_mean, pair_mask
from models.registry import MethodSpec, register_method


class GatedMeanFusion(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.gate = nn.Conv2d(2 * channels, channels, kernel_size=1)

    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        # maps [B, A, C, h, w]; exchange(maps)[b, i, j] = agent j's map as agent i receives it
        # (compressed, sent, warped into i's frame); absent agents are False in agent_mask
        received = exchange(maps)
        partners = masked_mean(received, pair_mask(agent_mask, include_self=False))
        b, a = agent_mask.shape
        both = torch.cat([maps, partners], dim=2).flatten(0, 1)
        gate = torch.sigmoid(self.gate(both)).reshape(b, a, *maps.shape[2:])
        fused = maps + gate * partners
        return CollabResult(fused=fused * agent_mask[:, :, None, None, None].to(fused.dtype))


register_method(
    MethodSpec(
        "gated-mean",
        "Gated mean",
        "intermediate",
        "single",
        lambda config: GatedMeanFusion(config.backbone.collab_channels),
        description="own map + a learnt per-cell gate on the partners' mean (an example plugin)",
    )
)
