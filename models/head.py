"""Detection head over the decoder's full-resolution map (reference code's two branches)."""

from __future__ import annotations

import torch
from torch import nn

from models.anchors import BOX_CODE_SIZE
from models.backbone import conv_bn_relu


class DetectionHead(nn.Module):
    """FloatTensor[N, C, H, W] -> (cls_logits [N, K, H, W], box_deltas [N, K, 6, H, W]).

    Each branch is a 3x3 conv-BN-ReLU and a 1x1 conv. One logit per anchor (sigmoid; the
    reference's 2-class softmax is the same model with logit = z_fg - z_bg).
    """

    def __init__(self, in_channels: int, num_anchors: int) -> None:
        super().__init__()
        self.num_anchors = num_anchors
        self.cls = nn.Sequential(
            conv_bn_relu(in_channels, in_channels), nn.Conv2d(in_channels, num_anchors, 1)
        )
        self.reg = nn.Sequential(
            conv_bn_relu(in_channels, in_channels),
            nn.Conv2d(in_channels, num_anchors * BOX_CODE_SIZE, 1),
        )
        # Focal-loss prior (RetinaNet): start with p(foreground) ~ 0.01 so the loss is stable.
        nn.init.constant_(self.cls[-1].bias, -4.595)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        n, _, h, w = x.shape
        box = self.reg(x).view(n, self.num_anchors, BOX_CODE_SIZE, h, w)
        return self.cls(x), box
