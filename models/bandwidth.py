"""Bytes one agent sends per frame, for every method and setting (paper Fig. 5's x axis).

- lower-bound: 0 (with ``late=True``: its boxes).
- early (upper-bound): its points, ``num_points x POINT_BYTES`` (x, y, z, intensity as float32:
  16 B a point; the ring index is not needed by the receiver).
- late (``late=True``, any method name): its boxes, ``num_boxes x BOX_BYTES`` ((x, y, w, l,
  yaw, score) as float32: 24 B a box).
- intermediate: the message map ``(Cc / r) x h x w x value_bytes`` (4 for float32, 2 for
  float16), times ``v2v_rounds`` for V2VNet; When2com / Who2com add the handshake's query and
  key vectors (``(query_size + key_size) x 4``). Paper setting: DiscoNet 256 x 32 x 32 x 4 =
  1,048,576 B; DiscoNet(64) 16,384 B; V2VNet 3,145,728 B (192 x DiscoNet(64), as the paper).
"""

from __future__ import annotations

from models.config import ModelConfig

POINT_BYTES = 16
BOX_BYTES = 24
FLOAT32_BYTES = 4


def intermediate_map_bytes(config: ModelConfig) -> int:
    """Bytes of one sent collaboration map (the autoencoder's bottleneck)."""
    side = config.backbone.collab_size
    return config.message_channels * side * side * config.message_value_bytes


def message_bytes_per_frame(
    method_name: str,
    *,
    config: ModelConfig,
    num_points: int | None = None,
    num_boxes: int | None = None,
    late: bool = False,
) -> int:
    """Bytes one agent sends per frame for `method_name` (a `models.registry.METHODS` name)."""
    from models.registry import METHODS, check_method_name

    check_method_name(method_name)
    spec = METHODS[method_name]
    config = spec.pinned(config)  # what its network is built from (its rounds, compression)
    if late:
        if num_boxes is None or num_boxes < 0:
            raise ValueError(f"late fusion needs num_boxes >= 0, got {num_boxes!r}")
        return num_boxes * BOX_BYTES
    if spec.collaboration == "none":
        return 0
    if spec.collaboration == "early":
        if num_points is None or num_points < 0:
            raise ValueError(
                f"early fusion ({method_name}) needs num_points >= 0, got {num_points!r}"
            )
        return num_points * POINT_BYTES
    total = intermediate_map_bytes(config) * spec.message_rounds(config)
    if spec.handshake:
        total += (config.when2com_query_size + config.when2com_key_size) * FLOAT32_BYTES
    return total
