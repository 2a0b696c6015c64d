"""Sum fusion (paper Table 3): H_i = Σ_j F_{j->i} over present agents, self included."""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange


class SumFusion(nn.Module):
    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        return CollabResult(fused=exchange(maps).sum(dim=2))  # absent pairs are zeros
