"""No collaboration (lower-bound, and upper-bound fed the holistic grid): H_i = F_i."""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange


class NoCollaboration(nn.Module):
    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        return CollabResult(fused=maps)
