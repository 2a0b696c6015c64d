"""The broadcast channel between agents: compress, send, warp into each receiver's frame.

`MessageChannel.exchange` turns every present agent's map into the pairwise tensor the
collaboration modules read: ``received[b, i, j]`` = agent j's (decompressed) message seen in
agent i's frame, zero unless both i and j are present, and ``received[b, i, i]`` = agent i's
own map, untouched (an agent does not send to itself). Only present pairs i != j are
decoded and warped, in one batched grid_sample.
"""

from __future__ import annotations

import torch
from torch import nn

from models.bev_geometry import BevGridSpec
from models.compression import MessageCodec
from models.warping import affine_theta, feature_grid, warp_maps


class MessageChannel(nn.Module):
    """``grid``: the input BEV crop; ``level``: the encoder level of the maps sent (their cell
    lattice is `models.warping.feature_grid(grid, level)`)."""

    def __init__(
        self, codec: MessageCodec, grid: BevGridSpec, pose_aware: bool, level: int
    ) -> None:
        super().__init__()
        self.codec = codec
        self.grid = feature_grid(grid, level)
        self.pose_aware = pose_aware

    def exchange(
        self, maps: torch.Tensor, agent_mask: torch.Tensor, lidar_i_SE3_lidar_j: torch.Tensor
    ) -> torch.Tensor:
        """FloatTensor[B, A, C, h, w] -> FloatTensor[B, A(i), A(j), C, h, w] (see module doc)."""
        if maps.ndim != 5 or maps.shape[2] != self.codec.channels:
            # the bytes a frame count C channels: a plugin's 1x1-projected C/4 map was counted
            # at C (its own compression needs `compression_ratio`, an audit)
            raise ValueError(
                f"exchange() sends [B, A, C, h, w] maps with C = {self.codec.channels}, the "
                f"message the bandwidth counts; got {tuple(maps.shape)}"
            )
        b, a = agent_mask.shape
        eye = torch.eye(a, dtype=torch.bool, device=maps.device)
        pair = agent_mask[:, :, None] & agent_mask[:, None, :] & ~eye
        bi, ii, jj = pair.nonzero(as_tuple=True)
        out = maps.new_zeros((b, a, a) + maps.shape[2:])
        diag = torch.arange(a, device=maps.device)
        out[:, diag, diag] = maps * agent_mask[:, :, None, None, None].to(maps.dtype)
        if bi.numel() == 0:
            return out
        # every present sender encodes once (broadcast); the receivers decode and warp
        sb, sj = agent_mask.nonzero(as_tuple=True)
        sent = self.codec.encode(maps[sb, sj])
        slot = torch.full((b, a), -1, dtype=torch.long, device=maps.device)
        slot[sb, sj] = torch.arange(sb.numel(), device=maps.device)
        received = self.codec.decoder(sent)[slot[bi, jj]]
        if self.pose_aware:
            theta = affine_theta(lidar_i_SE3_lidar_j[bi, ii, jj], self.grid).to(maps.device)
            received = warp_maps(received, theta)
        out[bi, ii, jj] = received.to(out.dtype)
        return out
