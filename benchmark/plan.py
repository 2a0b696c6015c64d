"""What a `v2xsim bench` target trains and scores: its networks, their order, and its rows.

Targets: one registered method, `all` (paper Table 1), `ablation-fusion` (Table 3: fusion
strategies with / without KD), `ablation-kd` (Table 2: KD layer sets) and `compression` (Fig. 5:
DiscoNet's message compressed at each ratio). Every network is a `TrainJob` with a stable run
name, so its checkpoint `<out>/checkpoints/<run>.pt` is shared by every target that needs it
(`bench disconet` then `bench all` trains the teacher once).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from benchmark.configs import BenchConfig, model_config_for
from benchmark.train import INPUT_OWN, INPUT_TEACHER, TrainJob
from models.backbone import post_collaboration_maps
from models.registry import RESERVED_NAMES

#: the targets that are not a single method (no method may take their names)
SUITES: tuple[str, ...] = RESERVED_NAMES
#: Table 3's strategies ("no" = the lower-bound network)
FUSION_STRATEGIES: tuple[str, ...] = (
    "lower-bound",
    "sum",
    "mean",
    "weighted-average",
    "max",
    "cat",
    "disconet",
)


def kd_layer_sets(collab_level: int) -> tuple[tuple[str, ...], ...]:
    """Table 2's KD layer sets: none, H, H+M1, ..., H+M1..Mk, M1..Mk, where M1..Mk are the
    decoder maps after collaboration (k = 4 with the paper's message level, 3 on `cpu`)."""
    decoded = [name for name in post_collaboration_maps(collab_level) if name != "H"]
    sets = [(), ("H",)]
    sets += [("H", *decoded[:n]) for n in range(1, len(decoded) + 1)]
    return (*sets, tuple(decoded))


#: methods scored with another method's trained weights (same architecture, other inference)
SHARED_WEIGHTS: dict[str, str] = {
    "who2com": "when2com",
    "who2com-pose-aware": "when2com-pose-aware",
}


@dataclass(frozen=True)
class Row:
    """One results row: a network's weights, run as `method`, optionally late-fused."""

    key: str  #: unique in a table, e.g. "disconet-r16", "upper-bound+late"
    label: str  #: as printed, e.g. "DiscoNet(16)"
    method: str  #: registry name of the network built for inference (and bandwidth)
    job: TrainJob  #: whose trained weights it loads
    late: bool = False


class JobFactory:
    """The `TrainJob`s of one config + dataset, with stable run names."""

    def __init__(self, config: BenchConfig, data_fingerprint: str) -> None:
        self.config = config
        self.data = data_fingerprint
        self.model_config = model_config_for(config)

    def _job(self, run_name: str, method: str, **kw) -> TrainJob:
        from models.registry import METHODS

        spec = METHODS[method]
        grid = INPUT_TEACHER if spec.input_view == "holistic" else INPUT_OWN
        mc = kw.pop("model_config", self.model_config)
        return TrainJob(run_name, method, mc, input_grid=grid, data_fingerprint=self.data, **kw)

    def teacher(self) -> TrainJob:
        return self._job("upper-bound", "upper-bound")

    def plain(self, method: str) -> TrainJob:
        """The default network of a method (DiscoNet: with KD from the teacher)."""
        from models.registry import METHODS

        method = SHARED_WEIGHTS.get(method, method)
        if method == "upper-bound":
            return self.teacher()
        if METHODS[method].uses_kd_default:
            return self.with_kd(method, self.config.train.kd_layers, run_name=method)
        return self._job(method, method)

    def with_kd(
        self, method: str, layers: tuple[str, ...], run_name: str | None = None
    ) -> TrainJob:
        if not layers:
            return self._job(run_name or f"{method}-nokd", method)
        name = run_name or f"{method}-kd"
        return self._job(name, method, teacher=self.teacher(), kd_layers=tuple(layers))

    def compressed(self, method: str, ratio: int) -> TrainJob:
        mc = dataclasses.replace(self.model_config, compression_ratio=ratio)
        return self._job(
            f"{method}-r{ratio}",
            method,
            model_config=mc,
            teacher=self.teacher(),
            kd_layers=self.config.train.kd_layers,
        )


def compression_ratios(config: BenchConfig) -> tuple[int, ...]:
    """The message compression ratios of the `compression` suite (paper Fig. 5): every allowed
    ratio above 1 that divides the message's channels (up to 32 on `cpu`, 64 on `paper`)."""
    from models.config import COMPRESSION_RATIOS

    channels = model_config_for(config).backbone.collab_channels
    return tuple(r for r in COMPRESSION_RATIOS if r > 1 and channels % r == 0)


def _compressed_disconet(jobs: JobFactory, ratio: int) -> Row:
    """DiscoNet(r), keyed by its run name "disconet-r<r>" (what `report.compression_section`
    reads), in Table 1 and in the compression suite alike."""
    job = jobs.compressed("disconet", ratio)
    return Row(job.run_name, f"DiscoNet({ratio})", "disconet", job)


def _label(method: str) -> str:
    from models.registry import METHODS

    return METHODS[method].label


#: how an unknown method's error points to the way one's own is benched
OWN_METHOD_HINT = "a method of your own: --plugin MODULE, docs/models.md"


def plan_rows(target: str, jobs: JobFactory) -> list[Row]:
    """The rows of a target, in table order."""
    from models.registry import METHODS

    if target == "all":
        r16 = jobs.config.model.compression_ratio_disconet16
        return [
            Row("upper-bound", "Upper-bound", "upper-bound", jobs.teacher()),
            Row("upper-bound+late", "Upper-bound + late", "upper-bound", jobs.teacher(), late=True),
            Row(
                "when2com-pose-aware",
                "When2com*",
                "when2com-pose-aware",
                jobs.plain("when2com-pose-aware"),
            ),
            Row("when2com", "When2com", "when2com", jobs.plain("when2com")),
            Row(
                "who2com-pose-aware",
                "Who2com*",
                "who2com-pose-aware",
                jobs.plain("who2com-pose-aware"),
            ),
            Row("who2com", "Who2com", "who2com", jobs.plain("who2com")),
            Row("v2vnet", "V2VNet", "v2vnet", jobs.plain("v2vnet")),
            Row("disconet", "DiscoNet", "disconet", jobs.plain("disconet")),
            _compressed_disconet(jobs, r16),
            Row(
                "lower-bound+late",
                "Lower-bound + late",
                "lower-bound",
                jobs.plain("lower-bound"),
                late=True,
            ),
            Row("lower-bound", "Lower-bound", "lower-bound", jobs.plain("lower-bound")),
        ]
    if target == "compression":
        compressed = [_compressed_disconet(jobs, r) for r in compression_ratios(jobs.config)]
        return [
            Row("upper-bound", "Upper-bound", "upper-bound", jobs.teacher()),
            Row("v2vnet", "V2VNet", "v2vnet", jobs.plain("v2vnet")),
            Row("disconet", "DiscoNet", "disconet", jobs.plain("disconet")),
            *compressed,
            Row("lower-bound", "Lower-bound", "lower-bound", jobs.plain("lower-bound")),
        ]
    if target == "ablation-fusion":
        rows = []
        for kd in (False, True):
            for m in FUSION_STRATEGIES:
                if kd:
                    job = (
                        jobs.plain(m)
                        if m == "disconet"
                        else jobs.with_kd(m, jobs.config.train.kd_layers)
                    )
                else:
                    job = jobs.plain(m) if m == "lower-bound" else jobs.with_kd(m, ())
                name = "No fusion" if m == "lower-bound" else _label(m)
                rows.append(
                    Row(
                        f"{m}-{'kd' if kd else 'nokd'}",
                        f"{name} {'w/' if kd else 'w/o'} KD",
                        m,
                        job,
                    )
                )
        return rows
    if target == "ablation-kd":
        rows = []
        for layers in kd_layer_sets(jobs.config.model.collab_level):
            if tuple(layers) == tuple(jobs.config.train.kd_layers):
                job = jobs.plain("disconet")
            elif layers:
                job = jobs.with_kd("disconet", layers, run_name="disconet-kd-" + "+".join(layers))
            else:
                job = jobs.with_kd("disconet", ())
            label = "DiscoNet KD " + ("+".join(layers) if layers else "none")
            rows.append(Row(job.run_name if layers else "disconet-nokd", label, "disconet", job))
        return rows
    if target not in METHODS:
        allowed = ", ".join([*METHODS, *SUITES])
        raise ValueError(f"unknown method {target!r}; allowed: {allowed} ({OWN_METHOD_HINT})")
    job = jobs.plain(target)
    rows = [Row(target, _label(target), target, job)]
    if job.teacher is not None:  # trained for it anyway: scored beside it, as in Table 1
        rows.insert(0, Row("upper-bound", _label("upper-bound"), "upper-bound", job.teacher))
    if target in ("lower-bound", "upper-bound"):
        rows.append(
            Row(f"{target}+late", f"{_label(target)} + late", target, jobs.plain(target), late=True)
        )
    return rows


def training_order(rows: list[Row]) -> list[TrainJob]:
    """Distinct jobs of the rows, each teacher before its students."""
    order: list[TrainJob] = []
    seen: set[str] = set()

    def add(job: TrainJob) -> None:
        if job.teacher is not None:
            add(job.teacher)
        if job.run_name not in seen:
            seen.add(job.run_name)
            order.append(job)

    for r in rows:
        add(r.job)
    return order
