"""V2VNet-style message passing (Wang et al. 2020).

For ``rounds`` rounds every agent sends its hidden map h_j (through the channel: compressed,
warped), and updates h_i = ConvGRU(x = [h_i, mean over present j != i of h_{j->i}], state) with
3x3 convolutions; h starts at F_i and H_i is the last h. With no neighbour the mean is zero.
Each round is one more message, so V2VNet sends ``rounds`` maps a frame.

``hidden`` picks the GRU's state. "own" (V2VNet's paper): state = h_i, so the update is gated
against the agent's own map. "zeros": the DiscoNet / CoPerception reference code, whose V2VNet
calls its ConvGRU with no hidden state every round (``convgru(cat_feat, None)``); with a zero
state the GRU is one gated 3x3 convolution of x, bounded in (-1, 1), with no path that keeps
h_i. The paper's V2VNet row was measured with that code.
"""

from __future__ import annotations

import torch
from torch import nn

from models.collaboration.base import CollabResult, Exchange, expand_mask, masked_mean, pair_mask
from models.config import check_v2v_hidden


class ConvGRUCell(nn.Module):
    """h' = (1 - z) h + z tanh(W [x, r h]); gates r, z = sigmoid(W_g [x, h]); 3x3 convs."""

    def __init__(self, input_channels: int, hidden_channels: int, kernel: int = 3) -> None:
        super().__init__()
        pad = kernel // 2
        self.gates = nn.Conv2d(
            input_channels + hidden_channels, 2 * hidden_channels, kernel, padding=pad
        )
        self.candidate = nn.Conv2d(
            input_channels + hidden_channels, hidden_channels, kernel, padding=pad
        )

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        r, z = torch.sigmoid(self.gates(torch.cat([x, h], 1))).chunk(2, dim=1)
        cand = torch.tanh(self.candidate(torch.cat([x, r * h], 1)))
        return (1 - z) * h + z * cand


class V2VNetFusion(nn.Module):
    def __init__(self, channels: int, rounds: int, hidden: str = "own") -> None:
        super().__init__()
        check_v2v_hidden(hidden)
        self.rounds = rounds
        self.hidden = hidden
        self.gru = ConvGRUCell(2 * channels, channels)

    def forward(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, exchange: Exchange
    ) -> CollabResult:
        others = pair_mask(agent_mask, include_self=False)
        b_idx, a_idx = agent_mask.nonzero(as_tuple=True)
        h = maps
        for _ in range(self.rounds):
            neighbours = masked_mean(exchange(h), others)
            x = torch.cat([h, neighbours], dim=2)[b_idx, a_idx]
            own = h[b_idx, a_idx]
            state = own if self.hidden == "own" else torch.zeros_like(own)
            new_h = torch.zeros_like(h)
            new_h[b_idx, a_idx] = self.gru(x, state)
            h = new_h
        return CollabResult(fused=h * expand_mask(agent_mask, h).to(h.dtype))
