"""What every method's network returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch


@dataclass
class DetectorOutput:
    """Per-agent outputs of one batch; absent agents (mask False) hold zeros everywhere.

    - ``cls_logits``: FloatTensor[B, A, K, H, W], one logit per anchor (sigmoid).
    - ``box_deltas``: FloatTensor[B, A, K, 6, H, W], `models.anchors` box code.
    - ``features``: "F" (the agent's own encoder map at the collaboration level), "H" (the map
      after collaboration, [B, A, Cc, h, w]) and "M1", "M2", ... (the decoder stages that see H,
      `models.backbone.post_collaboration_maps`: with the default collab_level 3 M1..M4 at 1/8,
      1/4, 1/2 and full resolution, 256 x 32², 128 x 64², 64 x 128², 32 x 256² in the paper
      setting; with collab_level 2 M1..M3 at 1/4, 1/2, 1/1). For methods without
      collaboration H = F.
    - ``edge_weights``: FloatTensor[B, A(i), A(j), h, w] (DiscoNet's per-cell softmax; also
      the weighted average's per-agent weights broadcast over cells), zero where i or j is
      absent; None for other methods.
    - ``attention``: FloatTensor[B, A(i), A(j)] of When2com / Who2com, the weights actually used
      (after "activated" / argmax selection in eval mode); None for other methods.
    - ``message_bytes``: bytes one agent sends per frame for this network's intermediate
      collaboration (`models.bandwidth`); 0 for no collaboration and for early fusion (whose
      bytes depend on the points: `message_bytes_per_frame(..., num_points=...)`).
    """

    cls_logits: torch.Tensor
    box_deltas: torch.Tensor
    features: dict[str, torch.Tensor] = field(default_factory=dict)
    edge_weights: torch.Tensor | None = None
    attention: torch.Tensor | None = None
    message_bytes: int = 0
