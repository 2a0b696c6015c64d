"""The detector every method shares: encoder -> collaboration -> decoder -> head (paper §2).

Only present agents (mask True) go through the encoder, decoder and head, as one flattened
batch [N, ...] (N = number of present agents in the batch), so padding slots never touch a
batch-norm statistic; outputs are scattered back to [B, A, ...] with zeros for absent slots.
"""

from __future__ import annotations

import torch
from torch import nn

from models.backbone import Decoder, Encoder, decoded_map_stages, head_channels, head_input
from models.channel import MessageChannel
from models.collaboration.base import CollabResult
from models.config import ModelConfig
from models.head import DetectionHead
from models.outputs import DetectorOutput


class _Slots:
    """Gather present agents' slots into [N, ...] and scatter [N, ...] back to [B, A, ...]."""

    def __init__(self, agent_mask: torch.Tensor) -> None:
        self.b, self.a = agent_mask.shape
        self.all_present = bool(agent_mask.all())
        self.b_idx, self.a_idx = agent_mask.nonzero(as_tuple=True)

    def gather(self, x: torch.Tensor) -> torch.Tensor:
        return x.flatten(0, 1) if self.all_present else x[self.b_idx, self.a_idx]

    def scatter(self, values: torch.Tensor) -> torch.Tensor:
        if self.all_present:  # no padding slot: a view, no copy
            return values.view((self.b, self.a) + values.shape[1:])
        out = values.new_zeros((self.b, self.a) + values.shape[1:])
        out[self.b_idx, self.a_idx] = values
        return out


class CollaborativeDetector(nn.Module):
    """forward(bev [B, A, C, H, W], agent_mask [B, A], lidar_i_SE3_lidar_j [B, A, A, 4, 4]).

    ``lidar_i_SE3_lidar_j[b, i, j]`` maps points of agent j's LiDAR frame into agent i's
    (any value where i or j is absent). Returns a `DetectorOutput`.
    """

    def __init__(
        self,
        config: ModelConfig,
        collaboration: nn.Module,
        channel: MessageChannel | None,
        message_bytes: int,
    ) -> None:
        super().__init__()
        self.config = config
        self.encoder = Encoder(config.backbone)
        self.collaboration = collaboration
        self.channel = channel
        self.decoder = Decoder(config.backbone)
        bb = config.backbone
        self.head = DetectionHead(
            head_channels(bb.widths, bb.cls_head_maps),
            head_channels(bb.widths, bb.box_head_maps),
            config.anchors.num_anchors,
        )
        self.message_bytes = message_bytes
        #: {"M1": decoder stage, ...} of the stages after collaboration
        self._decoded_maps = decoded_map_stages(config.backbone.collab_level)

    def forward(
        self, bev: torch.Tensor, agent_mask: torch.Tensor, lidar_i_SE3_lidar_j: torch.Tensor
    ) -> DetectorOutput:
        b, a = agent_mask.shape
        if bev.shape[:2] != (b, a):
            raise ValueError(f"bev shape {tuple(bev.shape)} does not match agent_mask {(b, a)}")
        level = self.config.backbone.collab_level
        agent_mask = agent_mask.to(torch.bool)
        slots = _Slots(agent_mask)
        levels = self.encoder(slots.gather(bev))
        own = slots.scatter(levels[level])

        def exchange(maps: torch.Tensor) -> torch.Tensor:
            if self.channel is None:
                raise RuntimeError("this method has no message channel")
            return self.channel.exchange(maps, agent_mask, lidar_i_SE3_lidar_j)

        result = _checked(self.collaboration(own, agent_mask, exchange), own, self.collaboration)
        levels[level] = slots.gather(result.fused)
        decoded = self.decoder(levels)
        bb = self.config.backbone
        cls_logits, box_deltas = self.head(
            head_input(decoded, bb.cls_head_maps, bb.upsample),
            head_input(decoded, bb.box_head_maps, bb.upsample),
        )
        features = {"F": own, "H": result.fused}
        for name, stage in self._decoded_maps.items():  # stages before H enters are not KD maps
            features[name] = slots.scatter(decoded[stage])
        return DetectorOutput(
            cls_logits=slots.scatter(cls_logits),
            box_deltas=slots.scatter(box_deltas),
            features=features,
            edge_weights=result.edge_weights,
            attention=result.attention,
            message_bytes=self.message_bytes,
        )


def _checked(result: object, own: torch.Tensor, module: nn.Module) -> CollabResult:
    """A collaboration module's result, as the decoder and the pictures read it; a ValueError
    naming the module otherwise: a plugin's bare tensor, unreduced [B, A, A, ...] maps or wrong
    channel count was a traceback from deep in the decoder that never named it (an audit)."""
    name = f"{type(module).__name__}.forward"
    if not isinstance(result, CollabResult):
        raise ValueError(
            f"{name} returned a {type(result).__name__}; return "
            "models.collaboration.base.CollabResult(fused=...)"
        )
    fused = result.fused
    shape = tuple(own.shape)
    if not isinstance(fused, torch.Tensor) or tuple(fused.shape) != shape:
        got = tuple(fused.shape) if isinstance(fused, torch.Tensor) else type(fused).__name__
        raise ValueError(f"{name}: CollabResult.fused must be [B, A, C, h, w] = {shape}; got {got}")
    if fused.dtype != own.dtype and not torch.is_autocast_enabled(own.device.type):
        raise ValueError(f"{name}: CollabResult.fused is {fused.dtype}, the maps are {own.dtype}")
    b, a = shape[:2]
    weights = result.edge_weights
    if weights is not None and (weights.ndim != 5 or tuple(weights.shape[:3]) != (b, a, a)):
        raise ValueError(
            f"{name}: CollabResult.edge_weights must be [B, A(i), A(j), h, w] with B, A = "
            f"{b}, {a}; got {tuple(weights.shape)}"
        )
    return result
