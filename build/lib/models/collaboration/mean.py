"""Mean fusion (paper Table 3 "Average"): H_i = mean of F_{j->i} over present j, self included."""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange, masked_mean, pair_mask


class MeanFusion(nn.Module):
    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        return CollabResult(fused=masked_mean(exchange(maps), pair_mask(agent_mask)))
