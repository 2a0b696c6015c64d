"""Detection head over the decoder's full-resolution map (reference code's two branches)."""

from __future__ import annotations

import torch
from torch import nn

from models.anchors import BOX_CODE_SIZE
from models.backbone import conv_bn_relu


class DetectionHead(nn.Module):
    """(cls input [N, Cc, H, W], box input [N, Cb, H, W]) -> (cls_logits [N, K, H, W],
    box_deltas [N, K, 6, H, W]).

    Each branch is a 3x3 conv-BN-ReLU as wide as its input and a 1x1 conv. One logit per anchor
    (sigmoid; the reference's 2-class softmax is the same model with logit = z_fg - z_bg).
    """

    def __init__(self, cls_channels: int, box_channels: int, num_anchors: int) -> None:
        super().__init__()
        self.num_anchors = num_anchors
        self.cls = nn.Sequential(
            conv_bn_relu(cls_channels, cls_channels), nn.Conv2d(cls_channels, num_anchors, 1)
        )
        self.reg = nn.Sequential(
            conv_bn_relu(box_channels, box_channels),
            nn.Conv2d(box_channels, num_anchors * BOX_CODE_SIZE, 1),
        )
        # Focal-loss prior (RetinaNet): start with p(foreground) ~ 0.01 so the loss is stable.
        nn.init.constant_(self.cls[-1].bias, -4.595)

    def forward(
        self, cls_input: torch.Tensor, box_input: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        n, _, h, w = box_input.shape
        box = self.reg(box_input).view(n, self.num_anchors, BOX_CODE_SIZE, h, w)
        return self.cls(cls_input), box
