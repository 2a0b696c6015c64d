"""Every method of the paper's Tables 1 and 3, and keyword-only builders.

Late fusion is not a network: the benchmark runs lower-bound / upper-bound and fuses boxes.
Pose-aware When2com / Who2com are the paper's "*" rows.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from torch import nn

from models.channel import MessageChannel
from models.collaboration.cat import CatFusion
from models.collaboration.disconet import DiscoGraph
from models.collaboration.identity import NoCollaboration
from models.collaboration.max import MaxFusion
from models.collaboration.mean import MeanFusion
from models.collaboration.sum import SumFusion
from models.collaboration.v2vnet import V2VNetFusion
from models.collaboration.weighted_average import WeightedAverageFusion
from models.collaboration.when2com import When2comFusion
from models.compression import MessageCodec
from models.config import ModelConfig
from models.detector import CollaborativeDetector

COLLABORATIONS = ("none", "early", "intermediate")
INPUT_VIEWS = ("single", "holistic")


@dataclass(frozen=True)
class MethodSpec:
    """What a method is; `build_collaboration` makes its fusion module from a ModelConfig.

    - ``collaboration``: "none" | "early" | "intermediate"; ``input_view``: "single" (the
      agent's own grid) or "holistic" (the teacher's grid of all agents' points).
    - ``pose_aware``: neighbours' maps are warped into the ego frame (always also subject to
      ``ModelConfig.pose_aware``); ``handshake``: sends a key/query (When2com / Who2com).
    - ``is_teacher_candidate``: can serve as the KD teacher; ``uses_kd_default``: trained
      with KD by default (DiscoNet).
    """

    name: str
    label: str
    collaboration: str
    input_view: str
    build_collaboration: Callable[[ModelConfig], nn.Module]
    is_teacher_candidate: bool = False
    uses_kd_default: bool = False
    pose_aware: bool = True
    handshake: bool = False
    rounds_from_config: bool = False  #: V2VNet: one message a round
    description: str = ""
    #: ModelConfig fields the method pins whatever the config says, as (field, value): the
    #: bench prints them where the config differs, so its printed config does not mislead
    fixed_settings: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        if self.collaboration not in COLLABORATIONS:
            raise ValueError(f"collaboration={self.collaboration!r}; allowed: {COLLABORATIONS}")
        if self.input_view not in INPUT_VIEWS:
            raise ValueError(f"input_view={self.input_view!r}; allowed: {INPUT_VIEWS}")

    def pinned(self, config: ModelConfig) -> ModelConfig:
        """`config` with the method's ``fixed_settings`` applied: what its network is built from."""
        return replace(config, **dict(self.fixed_settings)) if self.fixed_settings else config

    def message_rounds(self, config: ModelConfig) -> int:
        return config.v2v_rounds if self.rounds_from_config else 1


def _channels(config: ModelConfig) -> int:
    return config.backbone.collab_channels


def _v2vnet(config: ModelConfig) -> nn.Module:
    return V2VNetFusion(_channels(config), config.v2v_rounds, config.v2v_hidden)


def _when2com(selection: str) -> Callable[[ModelConfig], nn.Module]:
    def build(config: ModelConfig) -> nn.Module:
        return When2comFusion(
            _channels(config),
            selection=selection,
            key_size=config.when2com_key_size,
            query_size=config.when2com_query_size,
            threshold=config.when2com_threshold,
        )

    return build


_SPECS = (
    MethodSpec(
        "lower-bound", "Lower-bound", "none", "single", lambda c: NoCollaboration(),
        description="single agent, no collaboration",
    ),
    MethodSpec(
        "upper-bound", "Upper-bound", "early", "holistic", lambda c: NoCollaboration(),
        is_teacher_candidate=True,
        description="early fusion: the same network fed the holistic grid (the KD teacher)",
    ),
    MethodSpec(
        "disconet", "DiscoNet", "intermediate", "single", lambda c: DiscoGraph(_channels(c)),
        uses_kd_default=True,
        description="matrix-valued edge weights (per-cell softmax over agents) + KD",
    ),
    MethodSpec(
        "sum", "Sum", "intermediate", "single", lambda c: SumFusion(),
        description="sum of the warped maps",
    ),
    MethodSpec(
        "mean", "Average", "intermediate", "single", lambda c: MeanFusion(),
        description="mean of the warped maps",
    ),
    MethodSpec(
        "max", "Max", "intermediate", "single", lambda c: MaxFusion(),
        description="element-wise max of the warped maps",
    ),
    MethodSpec(
        "cat", "Cat", "intermediate", "single", lambda c: CatFusion(_channels(c)),
        description="mean of the others' maps concatenated with the own map, 1x1 conv",
    ),
    MethodSpec(
        "weighted-average", "Weighted Average", "intermediate", "single",
        lambda c: WeightedAverageFusion(_channels(c), c.backbone.collab_size),
        description="one learnt scalar weight per agent pair, softmax over agents",
    ),
    MethodSpec(
        "v2vnet", "V2VNet", "intermediate", "single",
        _v2vnet, rounds_from_config=True,
        description="ConvGRU message passing, v2v_rounds rounds (state: model.v2v_hidden)",
    ),
    MethodSpec(
        "v2vnet-zero-state", "V2VNet (zero state)", "intermediate", "single",
        _v2vnet, rounds_from_config=True,
        description="V2VNet as the DiscoNet reference code runs it, the paper's V2VNet row: "
        "the ConvGRU's state is zero every round",
        fixed_settings=(("v2v_hidden", "zeros"),),
    ),
    MethodSpec(
        "when2com", "When2com", "intermediate", "single", _when2com("when2com"),
        pose_aware=False, handshake=True,
        description="key/query handshake attention, activated inference; pose-agnostic",
    ),
    MethodSpec(
        "when2com-pose-aware", "When2com*", "intermediate", "single", _when2com("when2com"),
        handshake=True, description="When2com with warped maps (the paper's *)",
    ),
    MethodSpec(
        "who2com", "Who2com", "intermediate", "single", _when2com("who2com"),
        pose_aware=False, handshake=True,
        description="handshake attention, one partner by argmax; pose-agnostic",
    ),
    MethodSpec(
        "who2com-pose-aware", "Who2com*", "intermediate", "single", _when2com("who2com"),
        handshake=True, description="Who2com with warped maps (the paper's *)",
    ),
)  # fmt: skip

METHODS: dict[str, MethodSpec] = {s.name: s for s in _SPECS}

#: names a method may not take: `v2xsim bench`'s suites (`benchmark.command.SUITES`)
RESERVED_NAMES = ("all", "ablation-fusion", "ablation-kd", "compression")


_NAME_CHARACTERS = frozenset("abcdefghijklmnopqrstuvwxyz0123456789-_")  # ASCII: 'café' is not


def register_method(spec: MethodSpec) -> MethodSpec:
    """Add a method of your own to `METHODS`, so that `build_model`, the bandwidth count and
    `v2xsim bench NAME --plugin MODULE` know it (docs/models.md, "Your own method"); returns
    `spec`. ValueError if the name is taken or not a plain lower-case name."""
    name = spec.name
    if not name or not all(c in _NAME_CHARACTERS for c in name):
        raise ValueError(f"method name {name!r}: use lower-case letters, digits, '-' and '_'")
    if name in METHODS or name in RESERVED_NAMES:
        raise ValueError(
            f"method name {name!r} is taken; taken: {', '.join([*METHODS, *RESERVED_NAMES])}"
        )
    METHODS[name] = spec
    return spec


def overridden_settings(name: str, config: ModelConfig) -> list[str]:
    """ "field='config value' -> 'used value'" for each setting method `name` pins to another
    value than `config` has (empty for most methods and configs)."""
    return [
        f"model.{field}={getattr(config, field)!r} -> {value!r}"
        for field, value in METHODS[name].fixed_settings
        if getattr(config, field) != value
    ]


def check_method_name(name: str) -> None:
    """ValueError naming the allowed methods if `name` is not one."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; allowed: {', '.join(METHODS)}")


def build_model(name: str, *, config: ModelConfig) -> CollaborativeDetector:
    """The network of method `name` (a key of METHODS) for `config`."""
    from models.bandwidth import message_bytes_per_frame

    check_method_name(name)
    spec = METHODS[name]
    config = spec.pinned(config)
    channel = None
    message_bytes = 0
    if spec.collaboration == "intermediate":
        codec = MessageCodec(_channels(config), config.compression_ratio, config.message_dtype)
        channel = MessageChannel(
            codec,
            config.grid,
            spec.pose_aware and config.pose_aware,
            config.backbone.collab_level,
        )
        message_bytes = message_bytes_per_frame(name, config=config)
    return CollaborativeDetector(config, spec.build_collaboration(config), channel, message_bytes)
