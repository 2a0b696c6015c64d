"""Benchmark configs: `paper` (the paper's sizes and schedule, for a GPU), `cpu` (Table 1 on two
CPU cores within 90 minutes), `demo` (`make demo`: a real if rough result in minutes) and `smoke`
(seconds, for tests).

A `BenchConfig` is a tree of frozen dataclasses; its `fingerprint()` is stored in every
checkpoint and results file, and `cache_fingerprint()` (the part that changes the cached grids
and targets) names the cache folder.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field

from models.anchors import REFERENCE_ANCHORS_WLYAW, AnchorConfig
from models.backbone import post_collaboration_maps
from models.bev_geometry import BevGridSpec
from models.config import BackboneConfig, ModelConfig, check_decoder_options, check_v2v_hidden
from models.losses import BOX_LOSSES, DET_LOSS_NORMS
from sim.config import is_number


def _is_count(value: object) -> bool:
    """A whole number >= 1 (a bool is an int to Python, not to a config)."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


@dataclass(frozen=True)
class DataConfig:
    """Which key frames are used (a subset keeps the CPU budget)."""

    frame_stride: int = 1  #: every n-th key frame of each scene is cached and used
    max_train_frames: int | None = None  #: evenly spread subset of the training frames
    max_test_frames: int | None = None  #: evenly spread subset of the test frames
    max_agents: int = 5  #: A, agent slots a frame is padded to
    #: every n-th key frame of the *training* scenes (None: `frame_stride`), so a network can
    #: train on more (or fewer) distinct frames while val and test stay the frames it is
    #: compared on
    train_frame_stride: int | None = None
    #: every n-th key frame of the *val* scenes (None: `frame_stride`): val scores networks
    #: and never trains them, so it can hold more frames (1: all) without changing any network
    val_frame_stride: int | None = None

    def __post_init__(self) -> None:
        for name in ("frame_stride", "train_frame_stride", "val_frame_stride", "max_agents"):
            value = getattr(self, name)
            if value is None and name in SPLIT_STRIDES.values():
                continue
            if not _is_count(value):
                raise ValueError(f"data.{name}={value!r}: must be a whole number >= 1")
        for name in ("max_train_frames", "max_test_frames"):  # None: every frame
            value = getattr(self, name)
            if value is not None and not _is_count(value):
                raise ValueError(f"data.{name}={value!r}: must be a whole number >= 1 or None")

    def stride(self, split: str) -> int:
        """Every how many key frames of a `split` scene are cached and used."""
        own = getattr(self, SPLIT_STRIDES.get(split, "frame_stride"))
        return self.frame_stride if own is None else own


#: the splits with a stride of their own (`DataConfig.stride`) and the field that holds it
SPLIT_STRIDES: dict[str, str] = {"train": "train_frame_stride", "val": "val_frame_stride"}


@dataclass(frozen=True)
class TargetConfig:
    """Anchor assignment (reference code: IoU > 0 near the box centre, best anchor always)."""

    positive_iou: float = (
        0.0  #: an anchor whose cell centre is inside a box is positive above this IoU
    )
    #: every anchor that ties a box's best IoU is positive, not one of them (mmdetection's
    #: `gt_max_assign_all`). Matters where a box's best IoU is below `positive_iou`: a 1.5 x
    #: 2.2 m car reaches 0.41 with a 2 x 4 m anchor, the same at every cell where the anchor
    #: covers it, and all but one of those anchors were trained as background (session 54)
    best_ties_positive: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.positive_iou < 1.0:
            raise ValueError(f"targets.positive_iou={self.positive_iou}: allowed [0, 1)")


@dataclass(frozen=True)
class ModelSizes:
    """Network sizes handed to `models.config` (paper: widths 32..512, message on 32 x 32)."""

    widths: tuple[int, ...] = (32, 64, 128, 256, 512)
    #: encoder level of the message map: 3 = 1/8 of the grid (the paper's 32 x 32 at 2 m cells)
    collab_level: int = 3
    compression_ratio_disconet16: int = 16
    upsample: str = "nearest"  #: the decoder's x2 upsampling (models.config.BackboneConfig)
    cls_head_maps: int = 1  #: decoder maps the head's branches read (models.config.BackboneConfig)
    box_head_maps: int = 1
    #: V2VNet's ConvGRU state (`models.collaboration.v2vnet`): "own" = V2VNet's paper,
    #: "zeros" = the DiscoNet reference code, with which the paper's V2VNet row was measured
    v2v_hidden: str = "own"

    def __post_init__(self) -> None:
        check_decoder_options(self, prefix="model.")
        check_v2v_hidden(self.v2v_hidden, prefix="model.")


@dataclass(frozen=True)
class TrainConfig:
    """Training schedule (reference: Adam 1e-3, MultiStepLR [50,100,150,200] x 0.5, 100 epochs)."""

    epochs: int = 100
    batch_frames: int = 4
    lr: float = 1e-3
    milestones: tuple[int, ...] = (50, 100, 150, 200)
    gamma: float = 0.5
    lambda_kd: float = 1e5
    kd_layers: tuple[str, ...] = ("H", "M1", "M2", "M3")
    #: epochs over which lambda_kd ramps linearly from ~0 to its value, step by step (0: none),
    #: so that a short schedule's student learns to detect before it is held to the teacher
    kd_warmup_epochs: int = 0
    #: weight of the car cells (those covering a positive anchor) in the KD mean against 1 for
    #: the others; 1: every cell alike, the paper's loss (not the paper's otherwise: docs/benchmark.md)
    kd_car_weight: float = 1.0
    #: T of the KD softmaxes, KL(σ(t/T) || σ(s/T)) x T² (Hinton's; the gradient keeps its scale);
    #: 1: the paper's loss. A large T tends to half the squared distance of the channel-centred
    #: maps (mean over cells x channels, / C)
    kd_temperature: float = 1.0
    box_loss: str = "smooth_l1"  #: the paper's; "corner" is the reference code's
    box_weight: float = 1.0  #: weight of the box loss against the focal loss
    #: what the detection loss is divided by (`models.losses.DET_LOSS_NORMS`): "agents" is the
    #: reference's, which lambda_kd 1e5 is set against; `cpu` and its lambda_kd use "positives"
    det_loss_norm: str = "agents"
    steps_per_epoch: int | None = None  #: cap on optimiser steps an epoch (None: the whole set)
    autocast_bf16: bool = False  #: bfloat16 autocast on CPUs that support it
    #: steps_per_epoch where autocast_bf16 is asked but the CPU has no bfloat16 and training
    #: falls back to float32 (`BenchConfig.for_float32_fallback`); None: steps_per_epoch
    float32_steps_per_epoch: int | None = None
    #: lambda_kd of that float32 schedule (its fewer steps may want another); None: lambda_kd
    float32_lambda_kd: float | None = None
    channels_last: bool = False
    #: processes assembling batches beside training (same weights as 0, tested): `paper`'s batch
    #: of 4 with the teacher's grids took 0.5 s on one CPU core, about a GPU step (session 57)
    num_workers: int = 0

    def __post_init__(self) -> None:
        if self.box_loss not in BOX_LOSSES:
            raise ValueError(f"train.box_loss={self.box_loss!r}; allowed: {BOX_LOSSES}")
        if self.det_loss_norm not in DET_LOSS_NORMS:
            raise ValueError(
                f"train.det_loss_norm={self.det_loss_norm!r}; allowed: {DET_LOSS_NORMS}"
            )
        if not self.box_weight >= 0:
            raise ValueError(f"train.box_weight={self.box_weight}: must be >= 0")
        for name in ("epochs", "batch_frames"):
            if not getattr(self, name) >= 1:
                raise ValueError(f"train.{name}={getattr(self, name)}: must be >= 1")
        for name in ("lr", "gamma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"train.{name}={getattr(self, name)}: must be > 0")
        for name in ("steps_per_epoch", "float32_steps_per_epoch"):
            # a None default takes any literal: 2.5 steps printed "2.5 steps" and trained 3
            value = getattr(self, name)
            if value is not None and not _is_count(value):
                raise ValueError(f"train.{name}={value!r}: must be a whole number >= 1 or None")
        if not self.lambda_kd >= 0:
            raise ValueError(f"train.lambda_kd={self.lambda_kd}: must be >= 0")
        if not self.kd_car_weight >= 0:
            raise ValueError(f"train.kd_car_weight={self.kd_car_weight}: must be >= 0")
        if not (is_number(self.kd_temperature) and 0 < self.kd_temperature < float("inf")):
            raise ValueError(
                f"train.kd_temperature={self.kd_temperature!r}: must be a finite number > 0"
            )
        if not self.kd_warmup_epochs >= 0:
            raise ValueError(f"train.kd_warmup_epochs={self.kd_warmup_epochs}: must be >= 0")
        if not self.num_workers >= 0:
            raise ValueError(f"train.num_workers={self.num_workers}: must be >= 0")
        steps = self.milestones
        if any(not m >= 1 for m in steps) or any(
            b <= a for a, b in zip(steps[:-1], steps[1:], strict=True)
        ):
            raise ValueError(
                f"train.milestones={steps}: must be epochs >= 1 in increasing order, e.g. (8, 11)"
            )
        value = self.float32_lambda_kd
        if value is not None and not (is_number(value) and value >= 0):
            raise ValueError(f"train.float32_lambda_kd={value!r}: must be a number >= 0 or None")


@dataclass(frozen=True)
class EvalConfig:
    """Post-processing and scoring (reference: score > 0.7, rotated NMS at IoU 0.01)."""

    score_threshold: float = 0.7
    nms_iou: float = 0.01
    iou_thresholds: tuple[float, ...] = (0.5, 0.7)
    #: weighted NMS (not the reference's): each kept box becomes the score-weighted mean of the
    #: candidates overlapping it at IoU >= this; None = plain NMS
    merge_iou: float | None = None
    #: the best-scoring anchors above the threshold an agent decodes and sends into NMS, at most
    #: (bounds the work); None = every one, as the reference. A cap must hold every car's
    #: positives: with positives at IoU > 0 (the reference's rule, `paper`) a car has hundreds,
    #: and 1,000 candidates covered one or two cars of an agent's dozen (session 57)
    max_candidates: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.score_threshold < 1.0:
            raise ValueError(f"eval.score_threshold={self.score_threshold}: allowed [0, 1)")
        if not 0.0 <= self.nms_iou <= 1.0:
            raise ValueError(f"eval.nms_iou={self.nms_iou}: allowed [0, 1]")
        t = self.iou_thresholds
        if not t or any(not 0.0 < x <= 1.0 for x in t) or len(set(t)) != len(t):
            raise ValueError(
                f"eval.iou_thresholds={t}: need one or more distinct IoUs in (0, 1], e.g. (0.5, 0.7)"
            )
        merge = self.merge_iou
        if merge is not None and not (is_number(merge) and 0.0 < merge <= 1.0):
            raise ValueError(f"eval.merge_iou={merge!r}: allowed a number in (0, 1] or None")
        if self.max_candidates is not None and not _is_count(self.max_candidates):
            raise ValueError(
                f"eval.max_candidates={self.max_candidates}: allowed a whole number >= 1 or None"
            )


#: the `TrainConfig` fields that only distillation reads
KD_SETTINGS = ("lambda_kd", "kd_layers", "kd_warmup_epochs", "kd_car_weight", "kd_temperature")

#: settings added after networks were trained without them, with the value they had implicitly:
#: left out of `BenchConfig.fingerprint` at that value, so those checkpoints stay valid
FIELDS_ADDED_LATER: dict[str, dict[str, object]] = {
    "train": {
        "box_weight": 1.0,
        "kd_warmup_epochs": 0,
        "kd_car_weight": 1.0,
        "kd_temperature": 1.0,
        "det_loss_norm": "positives",
    },
    "model": {"upsample": "nearest", "cls_head_maps": 1, "box_head_maps": 1, "v2v_hidden": "own"},
    "data": {"train_frame_stride": None, "val_frame_stride": None},
    "targets": {"best_ties_positive": False},
    # scoring only (never in `fingerprint`): every config capped at 1,000 until session 57
    "eval": {"max_candidates": 1000},
}

#: the FIELDS_ADDED_LATER that came after `BenchConfig.settings_fingerprint` named variants'
#: folders: left out of it at their old value, so those folders keep their names
ADDED_AFTER_VARIANT_NAMES: dict[str, tuple[str, ...]] = {
    "data": ("train_frame_stride", "val_frame_stride"),
    "model": ("v2v_hidden",),
    "train": ("det_loss_norm", "kd_temperature"),
    "targets": ("best_ties_positive",),
    "eval": ("max_candidates",),
}


def without_old_values(section: str, values: dict, names: Sequence[str] | None = None) -> dict:
    """`values` (one section of a config dict) without its FIELDS_ADDED_LATER (of ``names``
    only, when given) that hold the value they had before they existed."""
    old = FIELDS_ADDED_LATER.get(section, {})
    return {
        k: v
        for k, v in values.items()
        if not (k in old and (names is None or k in names) and v == old[k])
    }


#: settings that change which frames are scored, never what a network learns: left out of
#: `BenchConfig.fingerprint` whatever their value
SCORING_ONLY_DATA = ("val_frame_stride",)
#: the same, but hashed until session 64 (`--set data.max_test_frames=None` retrained every
#: network): `BenchConfig.fingerprint` holds them at the named config's own value, so every
#: earlier hash stays what it was
PINNED_SCORING_DATA = ("max_test_frames",)

#: settings of how batches are loaded, never what a network learns: `settings_as_trained` (and
#: so `BenchConfig.fingerprint`) holds them at one value, whatever theirs
LOADING_ONLY_TRAIN = ("num_workers",)


def model_config_for(config: BenchConfig, **overrides: object) -> ModelConfig:
    """The `ModelConfig` of a bench config's grid and widths."""
    c, h, w = config.grid.shape
    if h != w:
        raise ValueError(f"grid {config.grid.shape}: only square BEV grids are supported")
    backbone = BackboneConfig(
        in_channels=c,
        grid_size=h,
        widths=tuple(config.model.widths),
        collab_level=config.model.collab_level,
        upsample=config.model.upsample,
        cls_head_maps=config.model.cls_head_maps,
        box_head_maps=config.model.box_head_maps,
    )
    overrides = {"v2v_hidden": config.model.v2v_hidden, **overrides}
    return ModelConfig(backbone=backbone, grid=config.grid, anchors=config.anchors, **overrides)


@dataclass(frozen=True)
class BenchConfig:
    name: str
    description: str
    grid: BevGridSpec = field(default_factory=BevGridSpec)
    anchors: AnchorConfig = field(default_factory=AnchorConfig)
    data: DataConfig = field(default_factory=DataConfig)
    targets: TargetConfig = field(default_factory=TargetConfig)
    model: ModelSizes = field(default_factory=ModelSizes)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        check_kd_layers(self.train.kd_layers, self.model.collab_level)
        # the network's sizes, checked now rather than after the cache is built
        model = model_config_for(self)
        r = self.model.compression_ratio_disconet16
        try:
            dataclasses.replace(model, compression_ratio=r)
        except ValueError as err:
            raise ValueError(f"model.compression_ratio_disconet16={r}: {err}") from None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def settings_lines(self) -> list[str]:
        """One line a section, as `--set SECTION.FIELD=VALUE` names the fields: what `bench`
        prints at the start (the whole tree is in every results.json)."""
        sections = {k: v for k, v in self.to_dict().items() if isinstance(v, dict)}
        width = max(map(len, sections))
        return [
            f"  {name:<{width}}  " + ", ".join(f"{k}={v!r}" for k, v in fields.items())
            for name, fields in sections.items()
        ]

    def fingerprint(self, kd: bool = True) -> str:
        """Hash of everything that changes a trained model (16 hex digits).

        `kd=False`: of a network trained without distillation, whose weights do not depend on
        the KD settings (`KD_SETTINGS`), so changing those keeps it valid.
        """
        # without the FIELDS_ADDED_LATER at their old values: old checkpoints stay valid
        payload = {k: v for k, v in settings_as_trained(self.to_dict()).items() if k != "eval"}
        payload["data"] = {k: v for k, v in payload["data"].items() if k not in SCORING_ONLY_DATA}
        named = CONFIGS.get(self.name)
        if named is not None:
            payload["data"].update({k: getattr(named.data, k) for k in PINNED_SCORING_DATA})
        if not kd:
            payload["train"] = {k: v for k, v in payload["train"].items() if k not in KD_SETTINGS}
        else:
            # what the KD layer names mean (name -> encoder level): until session 12 "M1" was
            # decoder stage 1 whatever the collaboration level, on `cpu` a map computed before
            # the fusion; this keeps a network distilled under that naming from being reused
            payload["kd_maps"] = post_collaboration_maps(self.model.collab_level)
        return _hash(payload)

    def for_float32_fallback(self) -> BenchConfig:
        """This config as it trains where `train.autocast_bf16` is asked but the CPU has no
        bfloat16 (`benchmark.hardware.training_precision`): a network takes 3-4.3x as long in
        float32 there, so `train.float32_steps_per_epoch` (where set) replaces `steps_per_epoch`
        to keep the config's wall-clock budget, and `train.float32_lambda_kd` (where set) the
        lambda_kd chosen for that shorter schedule; its fingerprint is that of the schedule it
        trains."""
        tc = self.train
        changes = {
            name: getattr(tc, alternative)
            for name, alternative in FLOAT32_ALTERNATIVES.items()
            if getattr(tc, alternative) is not None
        }
        if not changes:
            return self
        return dataclasses.replace(self, train=dataclasses.replace(tc, **changes))

    def settings_fingerprint(self) -> str:
        """Hash of every setting, post-processing included: names a `--set` variant's results."""
        payload = {k: v for k, v in self.to_dict().items() if k != "description"}
        for section, names in ADDED_AFTER_VARIANT_NAMES.items():  # old folders keep their names
            payload[section] = without_old_values(section, payload[section], names)
        return _hash(payload)

    def cache_fingerprint(self, splits: Sequence[str] = ("train", "test")) -> str:
        """Hash of what changes the cached grids / targets of `splits` (grid, anchors rule,
        frame subset)."""
        payload = {
            "grid": dataclasses.asdict(self.grid),
            "anchors": dataclasses.asdict(self.anchors),
            # older caches stay valid
            "targets": without_old_values("targets", dataclasses.asdict(self.targets)),
            "frame_stride": self.data.frame_stride,
            "max_agents": self.data.max_agents,
        }
        if self.data.train_frame_stride is not None:  # caches from before it stay valid
            payload["train_frame_stride"] = self.data.train_frame_stride
        if self.data.val_frame_stride is not None and "val" in splits:  # train / test caches
            payload["val_frame_stride"] = self.data.val_frame_stride  # stay put
        return _hash(payload)


#: train fields and the `float32_*` field that replaces each one in the float32 schedule
FLOAT32_ALTERNATIVES: dict[str, str] = {
    "steps_per_epoch": "float32_steps_per_epoch",
    "lambda_kd": "float32_lambda_kd",
}


def settings_as_trained(config: dict) -> dict:
    """A config dict (`BenchConfig.to_dict`, or as a results.json stores it) as far as it decides
    what trained: without the description, without the `train.float32_*` alternatives (what
    trained is `steps_per_epoch` and `lambda_kd`, in place after `for_float32_fallback`; results
    from before those fields lack them), with the `LOADING_ONLY_TRAIN` at 0, and without the
    `FIELDS_ADDED_LATER` that hold the value they had before they existed. Anything that is not
    such a dict is returned as it is."""
    if not isinstance(config, dict) or not isinstance(config.get("train"), dict):
        return config
    train = {k: v for k, v in config["train"].items() if k not in FLOAT32_ALTERNATIVES.values()}
    # at the 0 every network trained with until session 57, whatever their value: old hashes stay
    train.update({k: 0 for k in LOADING_ONLY_TRAIN if k in train})
    out = {**{k: v for k, v in config.items() if k != "description"}, "train": train}
    for section in FIELDS_ADDED_LATER:
        if isinstance(out.get(section), dict):
            out[section] = without_old_values(section, out[section])
    return out


def check_kd_layers(layers: Sequence[str], collab_level: int) -> None:
    """ValueError unless each of `layers` names a distinct map after collaboration at this level."""
    allowed = post_collaboration_maps(collab_level)
    bad = [name for name in layers if name not in allowed]
    if bad or len(set(layers)) != len(layers):
        shown = ",".join(layers)
        raise ValueError(
            f"train.kd_layers={shown}: {', '.join(bad) or 'a repeated name'} is not a map after "
            f"collaboration on level {collab_level}; allowed: {', '.join(allowed)} (distinct)"
        )


def _hash(payload: dict) -> str:
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


PAPER = BenchConfig(
    name="paper",
    description="the paper's sizes and schedule: 13x256x256 BEV, widths 32..512, 100 epochs (GPU)",
    train=TrainConfig(num_workers=4),
)

CPU = BenchConfig(
    name="cpu",
    description=(
        "two CPU cores, `bench all` in <= 90 min on a 100-scene dataset: 13x128x128 BEV at 0.5 m, "
        "widths 8..128 (message 32 x 32 x 32 on 2 m cells, as the paper's), the box branch also "
        "reading the 1/2 map, every 5th key frame, "
        "12 epochs x 150 steps of 4 frames per network with bfloat16 autocast (x 60 steps where "
        "the CPU has no bfloat16 and trains in float32), 3 car anchors a cell, positives at IoU > "
        "0.45 or tying a car's best, lambda_kd 1 (3 in float32), score threshold 0.3, weighted "
        "NMS (merge IoU 0.5)"
    ),
    grid=BevGridSpec(cell_m=0.5),
    # the three car-sized reference anchors (2 x 4 m at 0, 90, -45 deg): our cars are 2.2-6.3 m
    # long (1.5-2.6 m wide), the 3 x 12 m ones never pass the IoU rule, and K = 3 halves the
    # head + loss cost
    anchors=AnchorConfig(shapes_wlyaw=REFERENCE_ANCHORS_WLYAW[:3]),
    data=DataConfig(frame_stride=5, max_train_frames=1600, max_test_frames=220),
    # IoU > 0 makes every anchor inside a box positive; after a short CPU schedule that left
    # AP@0.7 near 0 (synthetic data, 300 steps: 0.0001 vs 0.44 at 0.45), see docs/benchmark.md.
    # The 1.48 x 2.21 m Isetta never passes 0.45 with a 2 x 4 m anchor (0.41 at best), so every
    # anchor tying its best is positive since session 54 (before, one was and the others were
    # background: 5 % of the cars, detected at IoU 0.7 by no network)
    targets=TargetConfig(positive_iou=0.45, best_ties_positive=True),
    # the message on the 1/4 map: 32 x 32 cells of 2 m, the paper's metric resolution (its
    # 32 x 32 map of a 64 m crop). On the 1/8 map (16 x 16 cells of 4 m) bilinear warping blurred
    # a neighbour's cars over whole cells: DiscoNet closed 21 % of the lower -> upper gap at
    # AP@0.5 (docs/results/cpu-8ep); a training step costs about the same (docs/benchmark.md)
    # the box branch also reads the 1/2 map: the full-resolution map has 8 channels here (the
    # paper's 32), and through them alone the box codes were a lottery: on some networks the
    # centre codes regressed, on others (the seed-0 lower-bound, upper-bound, DiscoNet) they
    # stayed near constant (slope 0.2 of predicted on target, `benchmarks/box_regression.py`),
    # so AP@0.7 swung by ~10 points between draws; with it the seed-0 lower-bound went from
    # 81.5 / 60.7 to 81.6 / 70.6 and the upper-bound from 94.2 / 78.6 to 94.6 / 86.3, for ~7 %
    # more training time (docs/results.md, session 14)
    model=ModelSizes(widths=(8, 16, 32, 64, 128), collab_level=2, box_head_maps=2),
    train=TrainConfig(
        # 4 epochs took 34.5 min for `bench all` on an idle machine, 8 took 47.2 min and every
        # network's loss was still falling fast (docs/results.md). 12 x 200 steps took about 89 min
        # on a quiet day and 104 min on a slow one (the machine's speed swings by 20-30 %); 150
        # steps an epoch keeps a slow day inside the 90 minutes (docs/results.md)
        epochs=12,
        batch_frames=4,
        milestones=(9,),
        steps_per_epoch=150,
        autocast_bf16=True,
        # the detection loss per positive anchor (102 an agent here), not per agent as the
        # reference: every lambda_kd below was chosen against it (the reference's balance at
        # lambda_kd 1e5 is about 1e3 here; session 54, docs/benchmark.md)
        det_loss_norm="positives",
        # without native bfloat16 (most laptops; the 2.00 GHz Xeon of sessions 15-20) a network
        # in float32 takes 3-4.3x as long: 150 steps made `bench all` a ~3 h job there, 60 took
        # 75.5 min (37.5 on a 2-core AMD EPYC, session 23) with the paper's whole chain on
        # seed 0, but on seed 1 DiscoNet's KD had not converged and it fell 3.8 points behind
        # V2VNet (docs/results.md, session 20), so that schedule has its own lambda_kd
        # (float32_lambda_kd below)
        float32_steps_per_epoch=60,
        # 60 steps and lambda_kd 1e1 left seed 1's student 3.8 / 7.4 points behind V2VNet (its
        # weighted KD term 0.19 at the end, 0.019 unweighted). Chosen on the val split over
        # seeds 0 and 1 (docs/benchmark-history.md, session 21): AP@0.5 / AP@0.7 78.9 / 55.6 at 1e1,
        # 82.2 / 56.0 at 3, 82.0 / 55.5 at 1 (V2VNet 83.0 / 56.2). Over seeds 0-2 (session 22):
        # 81.2 / 54.4 at 3, 81.4 / 53.3 at 1e1 ramped over 3 epochs (train.kd_warmup_epochs),
        # 82.0 / 53.7 without KD: at 60 steps the distillation is worth nothing measurable
        float32_lambda_kd=3.0,
        # 1e5 (the paper's) swamps the detection loss for the whole short schedule: DiscoNet
        # scored AP 0.00 after 300 steps (synthetic data, docs/benchmark.md). On the 100-scene
        # dataset, 1e1 was chosen on the val split (docs/benchmark-history.md): DiscoNet AP@0.5 /
        # AP@0.7 86.9 / 55.4 at 1e2, 87.6 / 58.3 at 1e1 (weighted NMS); at 1e2 the KD term stayed
        # larger than the detection loss to the end (0.54 against 0.47). That was while "M1" here
        # was the pre-fusion 1/8 decoder stage (docs/models.md), on the 8-channel box branch. 1 was
        # chosen on val for today's head (box branch on the 1/2 map, the maps after the fusion;
        # session 29, docs/results/cpu-boxhead-kd-val/), mean of seeds 4 and 5: 88.3 / 73.9 at
        # 1, 87.7 / 73.9 at 3, 87.5 / 70.7 at 1e1 (88.1 / 71.8 without KD)
        lambda_kd=1.0,
    ),
    # a short schedule rarely scores above the reference's 0.7: keep more of the PR curve.
    # Weighted NMS: after 12 epochs the teacher's best-scoring box is often not its best-placed
    # one (its candidates reach IoU 0.7 for 85 % of the cars, its NMS output for 67 %); merging
    # the candidates at IoU >= 0.5 was chosen on the val split (docs/benchmark.md)
    eval=EvalConfig(score_threshold=0.3, merge_iou=0.5, max_candidates=1000),
)

SMOKE = BenchConfig(
    name="smoke",
    description="seconds, for tests: 13x32x32 BEV at 2 m, widths 4..64, 1 epoch, few frames",
    grid=BevGridSpec(cell_m=2.0),
    data=DataConfig(frame_stride=1, max_train_frames=8, max_test_frames=4),
    model=ModelSizes(widths=(4, 8, 16, 32, 64)),
    train=TrainConfig(
        epochs=1, batch_frames=2, milestones=(1,), steps_per_epoch=4, det_loss_norm="positives"
    ),
    eval=EvalConfig(score_threshold=0.05, max_candidates=1000),
)

DEMO = BenchConfig(
    name="demo",
    description=(
        "minutes on a laptop, for `make demo`'s 14-scene dataset: 13x64x64 BEV at 1 m, widths "
        "8..128 (message 32 x 32 x 16 on 2 m cells, as the paper's), every key frame, "
        "6 epochs over all training frames in batches of 4 per network, in float32, cpu's "
        "anchors, targets and post-processing, lambda_kd 1 on H, M1, M2"
    ),
    # `cpu`'s network on a grid half as fine: the message stays on 2 m cells (the 1/2 map here)
    grid=BevGridSpec(cell_m=1.0),
    anchors=CPU.anchors,
    data=DataConfig(frame_stride=1),
    targets=CPU.targets,
    model=dataclasses.replace(CPU.model, collab_level=1),
    train=TrainConfig(
        # float32 everywhere (no bfloat16 fallback): the same steps, and so the same result, on
        # every machine. On `make demo`'s 220 training frames: 6 x 55 steps, 47 s for the
        # teacher and 92 s for DiscoNet on a 2-core EPYC (docs/benchmark.md)
        epochs=6,
        batch_frames=4,
        milestones=(5,),
        lambda_kd=1.0,
        kd_layers=("H", "M1", "M2"),  # the maps after a fusion on the 1/2 map
        det_loss_norm="positives",  # as `cpu`, whose lambda_kd it takes
    ),
    eval=CPU.eval,
)

CONFIGS: dict[str, BenchConfig] = {c.name: c for c in (SMOKE, DEMO, CPU, PAPER)}


def get_config(name: str, overrides: Sequence[str] = ()) -> BenchConfig:
    """The named config with `overrides` applied; ValueError naming the allowed ones otherwise."""
    try:
        config = CONFIGS[name]
    except KeyError:
        raise ValueError(f"unknown config {name!r}; allowed: {', '.join(CONFIGS)}") from None
    return with_overrides(config, overrides)


#: sections of a `BenchConfig` that `--set` may change
OVERRIDABLE = ("grid", "anchors", "data", "targets", "model", "train", "eval")


def with_overrides(config: BenchConfig, assignments: Sequence[str]) -> BenchConfig:
    """`config` with each "section.field=value" assignment applied, e.g. "train.lambda_kd=1",
    "train.kd_layers=H,M1", "eval.merge_iou=None": how a variant is run from the command line
    (its fingerprint differs, so it needs its own `--out`). The value is a Python literal,
    or a comma list for a tuple field; ValueError naming the bad part otherwise."""
    changed: list[str] = []
    set_here: set[str] = set()
    parts: dict[str, object] = {}
    for text in assignments:
        key, sep, raw = text.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot:
            raise ValueError(
                f"--set {text!r}: expected SECTION.FIELD=VALUE, e.g. train.lambda_kd=1"
            )
        if section not in OVERRIDABLE:
            raise ValueError(
                f"--set {text!r}: unknown section {section!r}; allowed: {', '.join(OVERRIDABLE)}"
            )
        part = parts.get(section, getattr(config, section))
        names = [f.name for f in dataclasses.fields(part)]
        if name not in names:
            raise ValueError(
                f"--set {text!r}: {section} has no field {name!r}; allowed: {', '.join(names)}"
            )
        if f"{section}.{name}" in set_here:  # the last would win unseen
            raise ValueError(f"--set {text!r}: {section}.{name} is set twice; give it once")
        try:
            value = _parse_value(getattr(part, name), raw.strip())
            part = dataclasses.replace(part, **{name: value})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"--set {text!r}: {exc}") from None
        parts[section] = part
        changed.append(f"{section}.{name}={value!r}")
        set_here.add(f"{section}.{name}")
    if not changed:
        return config
    # the checks across sections (KD maps, network sizes) see all the assignments at once, so
    # their order on the command line does not matter
    try:
        config = dataclasses.replace(config, **parts)
    except ValueError as exc:
        shown = " ".join(f"--set {t!r}" for t in assignments)
        raise ValueError(f"{shown}: {exc}") from None
    # a setting asked for by name is the one that trains, in any precision
    cleared = {
        alternative: None
        for name, alternative in FLOAT32_ALTERNATIVES.items()
        if f"train.{name}" in set_here and f"train.{alternative}" not in set_here
    }
    if cleared:
        config = dataclasses.replace(config, train=dataclasses.replace(config.train, **cleared))
    # the overrides first: the description they change ("12 epochs x 150 steps") follows as
    # what holds otherwise, so a printout never reads as the plain config's
    return dataclasses.replace(
        config, description=f"overrides: {', '.join(changed)}; otherwise {config.description}"
    )


def _check_elements(current: tuple, value: tuple, raw: str) -> None:
    """ValueError unless every element of `value` is of the kind of `current`'s (a whole
    number passes for a float); tuples of mixed or nested elements are left to the config."""
    kinds = {type(v) for v in current}
    if len(kinds) != 1 or next(iter(kinds)) not in (int, float, str):
        return
    kind = kinds.pop()
    allowed = (int, float) if kind is float else (kind,)
    if all(isinstance(v, allowed) and not isinstance(v, bool) for v in value):
        return
    names = {int: "whole numbers", float: "numbers", str: "names"}
    raise ValueError(
        f"expected {names[kind]} separated by commas, like {','.join(map(str, current))}, "
        f"got {raw!r}"
    )


def _parse_value(current: object, raw: str) -> object:
    """`raw` as the type of the field's `current` value (None fields take any literal)."""
    if isinstance(current, tuple):
        try:
            value = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            value = tuple(p.strip() for p in raw.split(",") if p.strip())
        value = value if isinstance(value, (tuple, list)) else (value,)
        value = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        _check_elements(current, value, raw)
        return value
    if isinstance(current, str):  # bare or quoted: corner, 'corner', "corner"
        if len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "'\"":
            return raw[1:-1]
        return raw
    if isinstance(current, bool) and raw.lower() in ("true", "false"):
        return raw.lower() == "true"  # what a shell user types: true, false, TRUE
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        raise ValueError(f"{raw!r} is not a value (a number, True/False, None)") from None
    if current is None or value is None:
        return value
    if isinstance(current, bool):
        if isinstance(value, bool):
            return value
        raise ValueError(f"expected True or False (any case), got {raw!r}")
    if not isinstance(value, bool):  # (a bool is an int to Python, not to a config)
        if isinstance(current, float) and isinstance(value, (int, float)):
            return float(value)
        if isinstance(current, int) and isinstance(value, int):
            return value
    raise ValueError(f"expected {type(current).__name__} like {current!r}, got {raw!r}")
