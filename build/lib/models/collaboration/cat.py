"""Cat fusion (paper Table 3): [mean of the others' F_{j->i}, F_i] -> 1x1 conv-BN-ReLU back to C."""

from __future__ import annotations

import torch
from torch import nn

from models.backbone import conv_bn_relu
from models.collaboration.base import CollabResult, Exchange, expand_mask, masked_mean, pair_mask


class CatFusion(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.reduce = conv_bn_relu(2 * channels, channels, kernel=1)

    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        others = masked_mean(exchange(maps), pair_mask(agent_mask, include_self=False))
        b_idx, a_idx = agent_mask.nonzero(as_tuple=True)
        fused = torch.zeros_like(maps)
        fused[b_idx, a_idx] = self.reduce(torch.cat([others, maps], dim=2)[b_idx, a_idx])
        return CollabResult(fused=fused * expand_mask(agent_mask, fused).to(fused.dtype))
