"""Max fusion (paper Table 3): element-wise max of F_{j->i} over present j, self included."""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange, expand_mask, pair_mask


class MaxFusion(nn.Module):
    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        received = exchange(maps)
        pairs = expand_mask(pair_mask(agent_mask), received)
        fused = received.masked_fill(~pairs, torch.finfo(received.dtype).min).amax(dim=2)
        return CollabResult(fused=fused * expand_mask(agent_mask, fused).to(fused.dtype))
