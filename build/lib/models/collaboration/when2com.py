"""When2com and Who2com (Liu et al. 2020): scalar attention from a key/query handshake.

Handshake: agent i broadcasts a short query q_i (``query_size`` floats); every agent j answers
with its key k_j (``key_size`` floats); i scores s_ij = (W q_i) . k_j / sqrt(key_size) and takes
a softmax over the present agents j, itself included (the reference's MIMO general dot-product
attention). Keys and queries come from a small conv net over the agent's own collaboration
map (the reference used a separate small net on the raw BEV; this one is cheaper and sees the
same information). Then H_i = Σ_j a_ij F_{j->i}.

- Training: the soft attention over all present agents (every parameter gets a gradient).
- Eval: as in the reference, the ego's own weight gets SELF_PREFERENCE (0.001) first. When2com
  "activated": every weight, the ego's own included, is kept where it is > threshold (0.2) and
  used as it is (not renormalised), so an agent may drop its own map as it drops a partner's
  (until session 54 the own map was always kept here: +0.7 AP@0.5 for When2com* on two seeds
  of four, 0 on the others). Who2com: only the argmax agent's map (which may be the ego's own)
  is used; the preference makes the ego win a tie (identical scans of an untrained net tie
  exactly) and any partner within 0.001 of it.
- W has no bias (the reference's nn.Linear has one, which adds a query-independent b . k_j).

Pose-aware (the paper's *) or pose-agnostic is the channel's business (warp or not).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from models.backbone import conv_bn_relu
from models.collaboration.base import CollabResult, Exchange, masked_softmax, pair_mask

SELECTIONS = ("when2com", "who2com")
#: added to the ego's own attention before the eval selection (the reference's `small_bis`)
SELF_PREFERENCE = 1e-3


class KeyQueryNet(nn.Module):
    """FloatTensor[N, C, h, w] -> (key [N, key_size], query [N, query_size])."""

    def __init__(self, channels: int, key_size: int, query_size: int, hidden: int = 64) -> None:
        super().__init__()
        self.trunk = nn.Sequential(
            conv_bn_relu(channels, hidden, stride=2),
            conv_bn_relu(hidden, hidden, stride=2),
            nn.AdaptiveAvgPool2d(4),
            nn.Flatten(),
        )
        self.key = nn.Linear(hidden * 16, key_size)
        self.query = nn.Linear(hidden * 16, query_size)

    def forward(self, maps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.trunk(maps)
        return self.key(z), self.query(z)


class When2comFusion(nn.Module):
    def __init__(
        self,
        channels: int,
        *,
        selection: str,
        key_size: int,
        query_size: int,
        threshold: float,
    ) -> None:
        super().__init__()
        if selection not in SELECTIONS:
            raise ValueError(f"selection={selection!r}; allowed: {SELECTIONS}")
        self.selection = selection
        self.threshold = threshold
        self.key_size = key_size
        self.key_query = KeyQueryNet(channels, key_size, query_size)
        self.query_to_key = nn.Linear(query_size, key_size, bias=False)

    def attention(self, maps: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
        """Soft attention FloatTensor[B, A(i), A(j)], 0 where i or j is absent."""
        b, a = agent_mask.shape
        b_idx, a_idx = agent_mask.nonzero(as_tuple=True)
        key_p, query_p = self.key_query(maps[b_idx, a_idx])
        keys = maps.new_zeros((b, a, self.key_size))
        queries = maps.new_zeros((b, a, self.key_size))
        keys[b_idx, a_idx] = key_p
        queries[b_idx, a_idx] = self.query_to_key(query_p)
        scores = torch.einsum("bik,bjk->bij", queries, keys) / math.sqrt(self.key_size)
        return masked_softmax(scores, pair_mask(agent_mask), dim=2)

    def select(self, attn: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
        """Eval-time weights: "activated" threshold (When2com) or argmax (Who2com)."""
        pairs = pair_mask(agent_mask)
        eye = torch.eye(attn.shape[1], dtype=attn.dtype, device=attn.device)
        preferred = attn + SELF_PREFERENCE * eye
        if self.selection == "who2com":
            best = preferred.masked_fill(~pairs, -1.0).argmax(dim=2)
            return F.one_hot(best, attn.shape[2]).to(attn.dtype) * pairs.to(attn.dtype)
        return preferred * ((preferred > self.threshold) & pairs).to(attn.dtype)

    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        attn = self.attention(maps, agent_mask)
        if not self.training:
            attn = self.select(attn, agent_mask)
        received = exchange(maps)
        fused = (attn[:, :, :, None, None, None] * received).sum(dim=2)
        return CollabResult(fused=fused, attention=attn)
