"""DiscoNet's edge encoder Π (paper appendix): [F_i, F_{j->i}] -> one weight map.

Four 1x1 conv-BN-ReLU: 2C -> 128 -> 32 -> 8 -> 1 (the appendix's 512 -> 128 -> 32 -> 8 -> 1 for
C = 256, including its final BN + ReLU before the softmax).
"""

from __future__ import annotations

import torch
from torch import nn

from models.backbone import conv_bn_relu


class EdgeEncoder(nn.Module):
    """FloatTensor[P, 2C, h, w] -> FloatTensor[P, 1, h, w] (unnormalised edge weight)."""

    def __init__(self, channels: int, hidden: tuple[int, ...] = (128, 32, 8)) -> None:
        super().__init__()
        sizes = (2 * channels, *hidden, 1)
        self.layers = nn.Sequential(
            *(
                conv_bn_relu(c_in, c_out, kernel=1)
                for c_in, c_out in zip(sizes[:-1], sizes[1:], strict=True)
            )
        )

    def forward(self, pair_maps: torch.Tensor) -> torch.Tensor:
        return self.layers(pair_maps)
