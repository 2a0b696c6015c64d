"""Frozen configuration of the networks: backbone sizes, message, method options.

Two presets: the paper's (13 x 256 x 256 BEV, widths 32..512, message 256 x 32 x 32) and the
CPU setting (13 x 128 x 128 at 0.5 m, widths 16..256, message 128 x 16 x 16, the 1/8 map).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from models.anchors import AnchorConfig
from models.bev_geometry import BevGridSpec

COMPRESSION_RATIOS: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64)
MESSAGE_DTYPES: tuple[str, ...] = ("float32", "float16")
NUM_LEVELS = 5  # encoder levels: 1, 1/2, 1/4, 1/8, 1/16 of the input grid
UPSAMPLE_MODES: tuple[str, ...] = ("nearest", "bilinear")
HEAD_MAPS: tuple[int, ...] = (1, 2)
#: V2VNet's ConvGRU state: "own" (h_i, V2VNet's paper) or "zeros" (the DiscoNet reference code)
V2V_HIDDEN_STATES: tuple[str, ...] = ("own", "zeros")


def check_v2v_hidden(value: str, prefix: str = "") -> None:
    """ValueError naming a `v2v_hidden` that is not one of `V2V_HIDDEN_STATES`."""
    if value not in V2V_HIDDEN_STATES:
        raise ValueError(f"{prefix}v2v_hidden={value!r}; allowed: {V2V_HIDDEN_STATES}")


def check_decoder_options(sizes: object, prefix: str = "") -> None:
    """ValueError naming a bad `upsample` / `cls_head_maps` / `box_head_maps` of `sizes` (any
    object with those attributes: `BackboneConfig`, the bench config's model section)."""
    if sizes.upsample not in UPSAMPLE_MODES:
        raise ValueError(f"{prefix}upsample={sizes.upsample!r}; allowed: {UPSAMPLE_MODES}")
    for name in ("cls_head_maps", "box_head_maps"):
        if getattr(sizes, name) not in HEAD_MAPS:
            raise ValueError(f"{prefix}{name}={getattr(sizes, name)}; allowed: {HEAD_MAPS}")


@dataclass(frozen=True)
class BackboneConfig:
    """MotionNet-style U-Net sizes (paper appendix).

    ``widths[k]`` is the channel count at encoder level k (resolution ``grid_size / 2**k``);
    collaboration happens on level ``collab_level`` (3 = the 1/8 map, the paper's 256 x 32 x 32).
    """

    in_channels: int = 13
    grid_size: int = 256
    widths: tuple[int, ...] = (32, 64, 128, 256, 512)
    collab_level: int = 3
    #: how the decoder upsamples its coarser map before the skip concatenation
    upsample: str = "nearest"
    #: decoder maps the classification / box branch of the head reads: 1 = the full-resolution
    #: one; 2 = it and the 1/2 one upsampled (more than the full-resolution map's few channels)
    cls_head_maps: int = 1
    box_head_maps: int = 1

    def __post_init__(self) -> None:
        check_decoder_options(self)
        if len(self.widths) != NUM_LEVELS or any(w <= 0 for w in self.widths):
            raise ValueError(f"widths={self.widths!r}: need {NUM_LEVELS} positive channel counts")
        if not 0 <= self.collab_level < NUM_LEVELS:
            raise ValueError(f"collab_level={self.collab_level}: allowed 0..{NUM_LEVELS - 1}")
        if self.grid_size % 2 ** (NUM_LEVELS - 1):
            raise ValueError(f"grid_size={self.grid_size} must be a multiple of 16")
        if self.in_channels <= 0:
            raise ValueError(f"in_channels={self.in_channels} must be > 0")

    @classmethod
    def paper(cls) -> BackboneConfig:
        return cls()

    @classmethod
    def cpu(cls) -> BackboneConfig:
        return cls(grid_size=128, widths=(16, 32, 64, 128, 256))

    @property
    def collab_channels(self) -> int:
        """Cc, channels of the collaboration map."""
        return self.widths[self.collab_level]

    @property
    def collab_size(self) -> int:
        """h = w of the collaboration map."""
        return self.grid_size // 2**self.collab_level


PAPER_BACKBONE = BackboneConfig.paper()
CPU_BACKBONE = BackboneConfig.cpu()


@dataclass(frozen=True)
class ModelConfig:
    """Everything a method's network needs.

    - ``grid``: the BEV crop (for warping: metres -> affine_grid units); its shape must match
      ``backbone`` (in_channels, grid_size, grid_size). None (the default): the paper's
      64 m x 64 m x 5 m crop at ``cell_m = 64 / grid_size``.
    - ``compression_ratio`` r: the message is ``Cc / r`` channels (r = 1: no autoencoder).
    - ``message_dtype``: values sent as float32 or float16 (rounded, gradient passes through).
    - ``pose_aware``: False turns warping off for every method (an ablation); the pose-agnostic
      When2com / Who2com are never warped whatever this says.
    - ``v2v_rounds``: V2VNet message-passing rounds; ``v2v_hidden``: its ConvGRU's state
      (`models.collaboration.v2vnet`); ``when2com_threshold``: "activated"
      inference keeps partners whose attention is above it; ``when2com_key_size`` /
      ``when2com_query_size``: lengths of the key and query vectors.
    """

    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    anchors: AnchorConfig = field(default_factory=AnchorConfig)
    grid: BevGridSpec | None = None
    compression_ratio: int = 1
    message_dtype: str = "float32"
    pose_aware: bool = True
    v2v_rounds: int = 3
    v2v_hidden: str = "own"
    when2com_threshold: float = 0.2
    when2com_key_size: int = 1024
    when2com_query_size: int = 32

    def __post_init__(self) -> None:
        if self.grid is None:
            object.__setattr__(self, "grid", BevGridSpec(cell_m=64.0 / self.backbone.grid_size))
        if self.compression_ratio not in COMPRESSION_RATIOS:
            raise ValueError(
                f"compression_ratio={self.compression_ratio}; allowed: {COMPRESSION_RATIOS}"
            )
        if self.backbone.collab_channels % self.compression_ratio:
            raise ValueError(
                f"compression_ratio={self.compression_ratio} does not divide the "
                f"{self.backbone.collab_channels} message channels"
            )
        if self.message_dtype not in MESSAGE_DTYPES:
            raise ValueError(f"message_dtype={self.message_dtype!r}; allowed: {MESSAGE_DTYPES}")
        expected = (self.backbone.in_channels, self.backbone.grid_size, self.backbone.grid_size)
        if self.grid.shape != expected:
            raise ValueError(
                f"grid shape {self.grid.shape} does not match the backbone's (in_channels, "
                f"grid_size, grid_size) = {expected}"
            )
        if self.v2v_rounds < 1:
            raise ValueError(f"v2v_rounds={self.v2v_rounds} must be >= 1")
        check_v2v_hidden(self.v2v_hidden)
        if not 0.0 <= self.when2com_threshold < 1.0:
            raise ValueError(f"when2com_threshold={self.when2com_threshold}: allowed [0, 1)")

    @classmethod
    def paper(cls, **overrides: object) -> ModelConfig:
        """The paper's sizes (13 x 256 x 256, widths 32..512)."""
        return cls(backbone=PAPER_BACKBONE, grid=BevGridSpec.paper(), **overrides)

    @classmethod
    def cpu(cls, **overrides: object) -> ModelConfig:
        """The CPU setting (13 x 128 x 128 at 0.5 m, widths 16..256, message on 16 x 16)."""
        return cls(backbone=CPU_BACKBONE, grid=BevGridSpec.cpu(), **overrides)

    @property
    def message_channels(self) -> int:
        """Channels of what is sent: Cc / r."""
        return self.backbone.collab_channels // self.compression_ratio

    @property
    def message_value_bytes(self) -> int:
        return 2 if self.message_dtype == "float16" else 4
