"""Shared pieces of the collaboration modules: the result type and masked reductions.

An absent agent never enters a softmax, a mean or a max: every reduction over senders j takes
a BoolTensor[B, A(i), A(j)] of the pairs where both agents are present.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

Exchange = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class CollabResult:
    """``fused`` [B, A, C, h, w] (zeros for absent agents) and optional diagnostics."""

    fused: torch.Tensor
    edge_weights: torch.Tensor | None = None  #: [B, A(i), A(j), h, w]
    attention: torch.Tensor | None = None  #: [B, A(i), A(j)]


def pair_mask(agent_mask: torch.Tensor, *, include_self: bool = True) -> torch.Tensor:
    """BoolTensor[B, A(i), A(j)]: both i and j present (and i != j unless include_self)."""
    m = agent_mask[:, :, None] & agent_mask[:, None, :]
    if not include_self:
        m = m & ~torch.eye(agent_mask.shape[1], dtype=torch.bool, device=agent_mask.device)
    return m


def expand_mask(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Append singleton axes to ``mask`` so that it broadcasts against ``like``."""
    return mask.reshape(mask.shape + (1,) * (like.dim() - mask.dim()))


def masked_softmax(logits: torch.Tensor, mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Softmax over ``dim`` among ``mask`` True entries; exactly 0 elsewhere and on empty rows."""
    mask = expand_mask(mask, logits) if mask.dim() < logits.dim() else mask
    filled = logits.masked_fill(~mask, torch.finfo(logits.dtype).min)
    return torch.softmax(filled, dim=dim) * mask.to(logits.dtype)


def masked_mean(received: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over senders (dim 2) of [B, A, A, C, h, w] among ``mask`` [B, A, A]; 0 if none."""
    m = expand_mask(mask, received).to(received.dtype)
    count = mask.sum(dim=2).clamp(min=1).to(received.dtype)
    return (received * m).sum(dim=2) / expand_mask(count, received[:, :, 0])
