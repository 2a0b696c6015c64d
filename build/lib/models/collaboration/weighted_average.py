"""Weighted-average fusion (paper Table 3): one scalar weight per (i, j) pair.

s_ij = pool(Π(F_i, F_{j->i})) with Π the edge encoder and pool a learnt conv whose kernel is the
whole h x w map (the reference's design); weights = softmax of s_ij over present j (self
included); H_i = Σ_j w_ij F_{j->i}. The weights stay in the autograd graph (the reference
rebuilt them with ``torch.tensor(list)`` and lost their gradient).
"""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange, masked_softmax, pair_mask
from models.collaboration.edge_encoder import EdgeEncoder


class WeightedAverageFusion(nn.Module):
    def __init__(self, channels: int, map_size: int) -> None:
        super().__init__()
        self.edge_encoder = EdgeEncoder(channels)
        # no bias: a bias shared by every pair cancels in the softmax over j, so it could never
        # receive a gradient (and the test that every parameter learns caught exactly that)
        self.pool = nn.Conv2d(1, 1, kernel_size=map_size, bias=False)

    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        received = exchange(maps)
        pairs = pair_mask(agent_mask)
        bi, ii, jj = pairs.nonzero(as_tuple=True)
        b, a = agent_mask.shape
        scores = maps.new_zeros((b, a, a))
        pair_in = torch.cat([maps[bi, ii], received[bi, ii, jj]], dim=1)
        scores[bi, ii, jj] = self.pool(self.edge_encoder(pair_in)).flatten()
        weights = masked_softmax(scores, pairs, dim=2)  # [B, A, A]
        fused = (weights[:, :, :, None, None, None] * received).sum(dim=2)
        h, w = maps.shape[-2:]
        return CollabResult(
            fused=fused,
            edge_weights=weights[..., None, None].expand(b, a, a, h, w),
            attention=weights,
        )
