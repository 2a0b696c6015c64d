"""DiscoNet's collaboration graph (paper §2, S1-S3): matrix-valued edge weights.

W_{j->i} = Π(F_i, F_{j->i}) per cell, softmax at every cell over the present agents j
(self included), H_i = Σ_j W_{j->i} ⊙ F_{j->i}. Π runs only on present pairs, so absent agents
touch neither the softmax nor Π's batch-norm statistics.
"""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange, masked_softmax, pair_mask
from models.collaboration.edge_encoder import EdgeEncoder


class DiscoGraph(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.edge_encoder = EdgeEncoder(channels)

    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        received = exchange(maps)  # [B, A, A, C, h, w]
        pairs = pair_mask(agent_mask)
        bi, ii, jj = pairs.nonzero(as_tuple=True)
        b, a = agent_mask.shape
        h, w = maps.shape[-2:]
        logits = maps.new_zeros((b, a, a, h, w))
        pair_in = torch.cat([maps[bi, ii], received[bi, ii, jj]], dim=1)
        logits[bi, ii, jj] = self.edge_encoder(pair_in)[:, 0]
        weights = masked_softmax(logits, pairs, dim=2)  # [B, A, A, h, w]
        fused = (weights[:, :, :, None] * received).sum(dim=2)
        return CollabResult(fused=fused, edge_weights=weights)
