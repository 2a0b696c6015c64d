"""Message compression: a 1x1 conv autoencoder along channels (paper §2, "Feature compression").

What is sent is the bottleneck (Cc / r channels), optionally rounded to float16. r = 1 sends the
map itself (no autoencoder). Trained with the whole system; the float16 rounding lets the
gradient through unchanged (the cast's gradient is the identity).
"""

from __future__ import annotations

import torch
from torch import nn


class MessageCodec(nn.Module):
    """FloatTensor[N, Cc, h, w] -> what the receiver reconstructs, FloatTensor[N, Cc, h, w]."""

    def __init__(self, channels: int, compression_ratio: int, message_dtype: str) -> None:
        super().__init__()
        self.channels = channels  #: Cc, what the bandwidth counts (`models.bandwidth`)
        self.compression_ratio = compression_ratio
        self.half = message_dtype == "float16"
        if compression_ratio > 1:
            bottleneck = channels // compression_ratio
            self.encoder = nn.Sequential(
                nn.Conv2d(channels, bottleneck, 1, bias=False),
                nn.BatchNorm2d(bottleneck),
                nn.ReLU(inplace=True),
            )
            self.decoder = nn.Sequential(
                nn.Conv2d(bottleneck, channels, 1, bias=False),
                nn.BatchNorm2d(channels),
                nn.ReLU(inplace=True),
            )
        else:
            self.encoder = nn.Identity()
            self.decoder = nn.Identity()

    def encode(self, maps: torch.Tensor) -> torch.Tensor:
        """The sent message, [N, Cc / r, h, w] (rounded to float16 values if so configured)."""
        msg = self.encoder(maps)
        if self.half:
            msg = msg.to(torch.float16).to(msg.dtype)
        return msg

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encode(maps))
