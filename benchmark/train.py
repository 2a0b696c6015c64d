"""Training recipe (outside the model package): Adam + MultiStepLR, seeded data order, a
checkpoint every epoch (atomic), resume, knowledge distillation from a frozen teacher, DDP.

One `TrainJob` = one network to train (a run name, a registered method, its `ModelConfig`,
which grid it reads). `train_job` trains it to the config's epochs, or reuses the finished
checkpoint `<out>/checkpoints/<run_name>.pt`. Under `torchrun` (WORLD_SIZE > 1) it runs DDP
(gloo on CPU, nccl on GPU) with a DistributedSampler; only rank 0 writes.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path

import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, DistributedSampler
from tqdm import tqdm

from benchmark.configs import BenchConfig, TrainConfig
from benchmark.data import FrameBatch, FrameDataset, collate_frames
from benchmark.hardware import (
    machine_name,
    training_precision,
    uses_autocast,
    uses_channels_last,
)
from models.config import ModelConfig
from models.losses import CountShare
from v2xsim.files import atomic_output
from v2xsim.provenance import source_revision

CHECKPOINT_FORMAT = 1
#: which occupancy grid a network reads
INPUT_OWN = "own"
INPUT_TEACHER = "teacher"


@dataclass(frozen=True)
class TrainJob:
    """One network to train."""

    run_name: str  #: checkpoint name, e.g. "upper-bound", "disconet", "disconet-r16", "sum-nokd"
    method: str  #: `models.registry` name
    model_config: ModelConfig
    input_grid: str = INPUT_OWN  #: "own" scans, or "teacher" (all agents' points: upper-bound)
    teacher: TrainJob | None = None  #: distil from this (finished) job's network
    kd_layers: tuple[str, ...] = ()
    data_fingerprint: str = (
        ""  #: the dataset it is trained on (`benchmark.cache.dataset_fingerprint`)
    )

    def describe(self) -> dict:
        return {
            "run_name": self.run_name,
            "data_fingerprint": self.data_fingerprint,
            "method": self.method,
            "input_grid": self.input_grid,
            "teacher": self.teacher.run_name if self.teacher else None,
            "kd_layers": list(self.kd_layers),
            "compression_ratio": self.model_config.compression_ratio,
            "pose_aware": self.model_config.pose_aware,
        }


@dataclass
class TrainResult:
    checkpoint: Path
    epochs: int
    epoch_losses: list[float] = field(default_factory=list)
    reused: bool = False
    seconds: float = 0.0  #: spent training in this call (0 for a reused network)
    #: the whole training's seconds as its checkpoint records them (over resumes; None for
    #: checkpoints written before they recorded it) and its torch thread count
    recorded_seconds: float | None = None
    threads: int | None = None
    #: `benchmark.hardware.training_precision` and the machine it trained on (None: a checkpoint
    #: written before they were recorded)
    precision: str | None = None
    machine: str | None = None
    #: the code that trained it (`v2xsim.provenance.source_revision`; None: not a git checkout,
    #: or a checkpoint written before it was recorded)
    revision: str | None = None
    resumed_from: int = 0  #: the epochs a checkpoint already held when this call went on from it

    def describe(self) -> str:
        """How the network came to be, for a log line: reused, or trained in how many seconds
        in all (over resumes, as the checkpoint records them) and how many of them in this run."""
        if self.reused:
            return "reused"
        total = self.seconds if self.recorded_seconds is None else self.recorded_seconds
        text = f"trained in {total:.0f} s"
        if self.resumed_from:
            text += f" ({self.seconds:.0f} s in this run, resumed after epoch {self.resumed_from})"
        return text


# --------------------------------------------------------------------------- distributed
@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")

    @property
    def is_main(self) -> bool:
        return self.rank == 0


#: how long a rank waits at a collective: the others wait while rank 0 alone builds the cache
#: (minutes at `paper`'s 10,000 frames) and scores every row, past NCCL's default 10 minutes
DDP_TIMEOUT = timedelta(hours=4)


#: whether `setup_distributed` made the process group (then `teardown_distributed` ends it)
_made_group = False


def setup_distributed() -> DistInfo:
    """Join the torchrun process group when WORLD_SIZE > 1; pick the device (GPU when there)."""
    global _made_group
    world = int(os.environ.get("WORLD_SIZE", "1"))
    use_cuda = torch.cuda.is_available()
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if use_cuda else "gloo", timeout=DDP_TIMEOUT)
        _made_group = True
    if world > 1:
        rank = dist.get_rank()
        local = int(os.environ.get("LOCAL_RANK", rank))
        device = torch.device(f"cuda:{local}") if use_cuda else torch.device("cpu")
        if use_cuda:
            torch.cuda.set_device(device)
        return DistInfo(rank=rank, world_size=dist.get_world_size(), device=device)
    return DistInfo(device=torch.device("cuda" if use_cuda else "cpu"))


def barrier(info: DistInfo) -> None:
    """Wait for every rank (nothing to wait for in one process)."""
    if info.world_size > 1:
        dist.barrier()


def wait_for_main(info: DistInfo) -> None:
    """A non-main rank waits for rank 0 (scoring alone) to finish; if rank 0 stops with an
    error instead, one line says so here too, not the barrier's traceback."""
    try:
        barrier(info)
    except RuntimeError:
        raise ValueError(
            f"rank {info.rank}: rank 0 stopped before the end (its error says why)"
        ) from None


def teardown_distributed() -> None:
    """After a run that ended well: leave the process group `setup_distributed` made (NCCL
    warns, or hangs, at an exit without it). Not after an error, where a peer may sit in a
    collective and the destroy can block until the timeout (torchtitan#1342); nor a group the
    caller made itself."""
    global _made_group
    if _made_group and dist.is_initialized():
        dist.destroy_process_group()
    _made_group = False


def data_parallel(model: torch.nn.Module, info: DistInfo, model_config: ModelConfig):
    """`model` wrapped for DDP across `info`'s ranks. A compressed message's codec runs only on
    frames with a pair of agents, so a rank whose batch holds one agent leaves its parameters
    without a gradient, which DDP refuses unless told to look for them (a gloo test)."""
    return torch.nn.parallel.DistributedDataParallel(
        model,
        device_ids=[info.device.index] if info.device.type == "cuda" else None,
        find_unused_parameters=model_config.compression_ratio > 1,
    )


# --------------------------------------------------------------------------- checkpoints
def checkpoint_path(out_dir: Path, run_name: str) -> Path:
    return Path(out_dir) / "checkpoints" / f"{run_name}.pt"


def epoch_snapshot_path(out_dir: Path, run_name: str, epoch: int) -> Path:
    """Where `train_job(..., keep_epochs=True)` keeps the weights after `epoch` (1-based): a
    learning curve on val (`benchmarks/val_curve.py`) needs every epoch, the checkpoint holds
    only the last."""
    return Path(out_dir) / "checkpoints" / "epochs" / run_name / f"epoch-{epoch:03d}.pt"


def kept_epochs(out_dir: Path, run_name: str) -> list[int]:
    """The epochs whose snapshots `keep_epochs` left under `out_dir`, in order."""
    folder = epoch_snapshot_path(out_dir, run_name, 1).parent
    found = (p.stem.removeprefix("epoch-") for p in folder.glob("epoch-*.pt"))
    return sorted(int(e) for e in found if e.isdigit())


def _atomic_torch_save(obj: dict, path: Path) -> None:
    with atomic_output(path) as f:
        torch.save(obj, f)


def load_checkpoint(
    path: Path, config: BenchConfig, job: TrainJob, seed: int | None = None
) -> dict:
    """The checkpoint dict; ValueError when it belongs to another config or network, or (when
    `seed` is given) was trained with another seed: reusing it would file a seed-0 network's
    scores under seed 1."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a truncated or foreign file
        raise ValueError(
            f"checkpoint {path} is unreadable ({type(exc).__name__}); delete it"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"checkpoint {path} is not a v2xsim bench checkpoint; delete it")
    expected = config.fingerprint(kd=bool(job.kd_layers))
    if ckpt.get("config_fingerprint") != expected:
        if ckpt.get("config_name") == config.name:  # the same name: a --set, or a newer v2xsim
            trained_with = (
                f"other settings of config {config.name!r} ({ckpt.get('config_fingerprint')}, "
                f"now {expected}: a --set override, or a version of the config or of the KD "
                "maps before this one)"
            )
        else:
            trained_with = (
                f"config {ckpt.get('config_name')!r} ({ckpt.get('config_fingerprint')}), "
                f"not {config.name!r} ({expected})"
            )
        raise ValueError(
            f"checkpoint {path} was trained with {trained_with}; use another --out or delete it"
        )
    trained_on = (ckpt.get("job") or {}).get("data_fingerprint")
    if trained_on != job.data_fingerprint:
        raise ValueError(
            f"checkpoint {path} was trained on another dataset ({trained_on}, this one is "
            f"{job.data_fingerprint}); use another --out or delete it"
        )
    if ckpt.get("job") != job.describe():
        raise ValueError(
            f"checkpoint {path} holds a different network ({ckpt.get('job')}); delete it"
        )
    if seed is not None and ckpt.get("seed") != seed:
        raise ValueError(
            f"checkpoint {path} was trained with seed {ckpt.get('seed')}, not {seed}; "
            "use another --out or delete it"
        )
    return ckpt


def is_finished(out_dir: Path, config: BenchConfig, job: TrainJob) -> bool:
    path = checkpoint_path(out_dir, job.run_name)
    return path.is_file() and load_checkpoint(path, config, job)["epoch"] >= config.train.epochs


def build_network(job: TrainJob, method: str | None = None) -> torch.nn.Module:
    """`job`'s architecture, or `method`'s with `job`'s model sizes."""
    from models.registry import build_model

    return build_model(method or job.method, config=job.model_config)


def load_trained(
    out_dir: Path,
    config: BenchConfig,
    job: TrainJob,
    method: str | None = None,
    epoch: int | None = None,
) -> torch.nn.Module:
    """The finished network of `job` in eval mode (CPU); ValueError when it is not trained.

    `method`: build that architecture around `job`'s weights instead (Who2com scores When2com's
    network with another inference). `epoch`: the weights after that epoch instead, from the
    snapshot a `keep_epochs` training kept (ValueError when there is none)."""
    if epoch is None:
        path = checkpoint_path(out_dir, job.run_name)
        if not path.is_file():
            raise ValueError(f"{job.run_name} is not trained yet (no {path})")
    else:
        path = epoch_snapshot_path(out_dir, job.run_name, epoch)
        if not path.is_file():
            kept = kept_epochs(out_dir, job.run_name)
            raise ValueError(
                f"{job.run_name} has no snapshot of epoch {epoch} (no {path}); kept epochs: "
                + (", ".join(map(str, kept)) or "none (train with --keep-epochs)")
            )
    ckpt = load_checkpoint(path, config, job)
    model = build_network(job, method)
    load_weights(model, ckpt["model"], path)
    model.eval()
    return model


def load_weights(model: torch.nn.Module, state: dict, path: Path) -> None:
    """`model.load_state_dict(state)`, with a one-line ValueError naming the checkpoint when
    its tensors do not fit: the method's code changed since it trained (a plugin edited under
    the same name), which the config fingerprint cannot see."""
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        detail = next(
            (line.strip() for line in str(exc).splitlines()[1:] if line.strip()), str(exc)
        )
        if len(detail) > 160:  # cut at a space: "torch.Size([16, 32); use" read as a typo
            space = detail.rfind(" ", 0, 160)
            detail = detail[: space if space > 0 else 160] + " ..."
        raise ValueError(
            f"checkpoint {path} holds weights of another architecture than "
            f"{type(model).__name__} builds now ({detail}); use another --out or delete it"
        ) from None


def average_state_dicts(states: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """The element-wise mean of several snapshots' weights (a post-hoc weight average over the
    last epochs, as stochastic weight averaging takes it): every floating-point tensor, the
    BatchNorm running statistics included, is averaged; integer ones (BatchNorm's step count)
    are taken from the last. ValueError on no snapshots or snapshots of different networks."""
    if not states:
        raise ValueError("no snapshots to average")
    keys = list(states[-1])
    if any(list(s) != keys for s in states):
        raise ValueError("snapshots of different networks cannot be averaged")
    averaged = {}
    for key in keys:
        last = states[-1][key]
        if last.is_floating_point():
            averaged[key] = torch.stack([s[key].float() for s in states]).mean(0).to(last.dtype)
        else:
            averaged[key] = last.clone()
    return averaged


# --------------------------------------------------------------------------- losses
def input_bev(batch: FrameBatch, input_grid: str) -> torch.Tensor:
    return batch.teacher_bev if input_grid == INPUT_TEACHER else batch.bev


def head_anchors(dataset: FrameDataset) -> torch.Tensor:
    """FloatTensor[H, W, K, 5] the dataset's anchors indexed as `detection_loss` indexes them."""
    k, h, w = dataset.num_anchors, dataset.grid.num_rows, dataset.grid.num_cols
    flat = torch.as_tensor(dataset.anchors_flat, dtype=torch.float32)
    return flat.reshape(k, h, w, 5).permute(1, 2, 0, 3)


def dense_box_targets(batch: FrameBatch, num_anchors: int) -> torch.Tensor:
    """FloatTensor[B, A, K, 6, H, W] box codes scattered from the batch's sparse positives."""
    b, a, _, h, w = batch.bev.shape
    out = torch.zeros(b, a, num_anchors, 6, h, w, device=batch.box_targets.device)
    idx = batch.positive_index
    k, rem = idx[:, 2] // (h * w), idx[:, 2] % (h * w)
    out[idx[:, 0], idx[:, 1], k, :, rem // w, rem % w] = batch.box_targets
    return out


def compute_loss(
    output,
    batch: FrameBatch,
    teacher_output=None,
    kd_layers: tuple[str, ...] = (),
    lambda_kd: float = 0.0,
    box_loss: str = "smooth_l1",
    box_weight: float = 1.0,
    anchors: torch.Tensor | None = None,
    kd_car_weight: float = 1.0,
    det_loss_norm: str = "positives",
    kd_temperature: float = 1.0,
    count_share: CountShare | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Detection loss (focal + box_weight x box regression, divided as ``det_loss_norm`` says)
    + lambda_kd x KD against the teacher's features. ``anchors`` FloatTensor[H, W, K, 5]:
    needed by the corner loss. ``count_share``: `ranks_count_share` under DDP."""
    from models.losses import car_cells, detection_loss, kd_loss

    reg = dense_box_targets(batch, int(batch.cls_targets.shape[2]))
    det, _ = detection_loss(
        output,
        batch.cls_targets,
        reg,
        batch.agent_mask,
        anchors=anchors,
        box_loss=box_loss,
        box_weight=box_weight,
        normalize=det_loss_norm,
        count_share=count_share,
    )
    parts = {"det": float(det.detach())}
    total = det
    if teacher_output is not None and kd_layers:
        cars = car_cells(batch.cls_targets) if kd_car_weight != 1.0 else None
        kd = kd_loss(
            output.features,
            teacher_output.features,
            tuple(kd_layers),
            batch.agent_mask,
            car_cells=cars,
            car_weight=kd_car_weight,
            temperature=kd_temperature,
            count_share=count_share,
        )
        parts["kd"] = float(kd.detach()) * lambda_kd
        total = total + lambda_kd * kd
    return total, parts


def ranks_count_share(info: DistInfo) -> CountShare | None:
    """Under DDP, every loss divides by max(1, its count (positives, agents, cells) summed over
    the ranks) / their number, so that DDP's mean of the ranks' gradients is the one-process
    gradient of the whole batch (a rank's count alone weighed a positive on a rank with few of
    them more than one on a rank with many). None in one process. Every rank computes the same
    losses in the same order, so the counts' all-reduces pair up."""
    if info.world_size <= 1:
        return None

    def share(count: torch.Tensor) -> torch.Tensor:
        total = count.detach().clone()
        dist.all_reduce(total)
        return total.clamp(min=1) / info.world_size

    return share


def kd_weight(lambda_kd: float, warmup_epochs: int, epoch: int, step: int, steps: int) -> float:
    """lambda_kd at optimiser step `step` (0-based) of epoch `epoch` (0-based) of `steps`: it
    ramps linearly over the first `warmup_epochs` epochs (reaching lambda_kd at the last step of
    the ramp), then stays; `warmup_epochs` 0 keeps it constant, the paper's recipe."""
    if warmup_epochs <= 0:
        return lambda_kd
    done = epoch * steps + step + 1
    return lambda_kd * min(1.0, done / (warmup_epochs * steps))


# --------------------------------------------------------------------------- the loop
def _seed_everything(seed: int) -> None:
    torch.manual_seed(seed)


@contextmanager
def deterministic_algorithms() -> Iterator[None]:
    """Torch's deterministic kernels while it runs, then the caller's setting back.

    Seeds alone do not make a training repeatable on 2+ CPU threads: the backward of an
    advanced index with repeated indices (the collaboration modules read agent i's map once per
    partner j) adds into the same cells with parallel atomic float adds, in an order that
    changes from run to run. DiscoNet trained on 2 threads diverged from its own rerun at a
    random step (session 48); with these kernels it repeats bit for bit. On 1 thread torch adds
    in order anyway, so networks trained on 1 thread come out as they did before. Torch's
    filling of every new tensor with NaN, a debugging aid of that mode, stays off: it cost a
    DiscoNet step 15-20 % on 2 CPU threads, and nothing here reads memory it did not write.

    Where a GPU is there (`setup_distributed` trains on it) torch's defaults stay: CUDA's
    grid_sample backward, which every warp of a message goes through, has no deterministic
    kernel, so the mode could not make a GPU training repeat and would only slow cuDNN down.
    """
    from torch.utils import deterministic

    if torch.cuda.is_available():
        yield
        return
    was_on = torch.are_deterministic_algorithms_enabled()
    was_warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    was_fill = deterministic.fill_uninitialized_memory
    torch.use_deterministic_algorithms(True, warn_only=True)
    deterministic.fill_uninitialized_memory = False
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was_on, warn_only=was_warn_only)
        deterministic.fill_uninitialized_memory = was_fill


def _autocast(precision: str, device: torch.device):
    enabled = uses_autocast(precision)
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=enabled)


def _reuse_or_resume(
    path: Path, config: BenchConfig, job: TrainJob, seed: int, resume: bool
) -> tuple[int, dict | None, TrainResult | None]:
    """(epoch to start from, the checkpoint to continue, the result of a finished one): a
    finished checkpoint is reused, an unfinished one continues only with `resume`."""
    if not path.is_file():
        return 0, None, None
    ckpt = load_checkpoint(path, config, job, seed)
    if ckpt["epoch"] >= config.train.epochs:
        finished = TrainResult(
            path,
            ckpt["epoch"],
            list(ckpt["epoch_losses"]),
            reused=True,
            recorded_seconds=ckpt.get("train_seconds"),
            threads=ckpt.get("threads"),
            precision=ckpt.get("precision"),
            machine=ckpt.get("machine"),
            revision=ckpt.get("source_revision"),
        )
        return int(ckpt["epoch"]), ckpt, finished
    if not resume:
        raise ValueError(
            f"{path} is an unfinished training ({ckpt['epoch']}/{config.train.epochs} epochs); "
            "rerun with --resume to continue it, or delete it"
        )
    return int(ckpt["epoch"]), ckpt, None


def _frozen_teacher(out_dir: Path, config: BenchConfig, job: TrainJob, device, memory_format):
    """The trained teacher of a KD job, frozen (None for a job without one)."""
    if job.teacher is None:
        return None
    teacher = load_trained(out_dir, config, job.teacher).to(device, memory_format=memory_format)
    for p in teacher.parameters():
        p.requires_grad_(False)
    return teacher


def _train_loader(
    train_set: FrameDataset, tc, info: DistInfo, seed: int
) -> tuple[DistributedSampler, DataLoader, int]:
    """(sampler, loader, steps an epoch): each process takes its share of every batch, in an
    order fixed by the seed and the epoch (`sampler.set_epoch`)."""
    sampler = DistributedSampler(
        train_set,
        num_replicas=info.world_size,
        rank=info.rank,
        shuffle=True,
        seed=seed,
        drop_last=False,
    )
    loader = DataLoader(
        train_set,
        batch_size=tc.batch_frames // info.world_size,
        sampler=sampler,
        collate_fn=collate_frames,
        num_workers=tc.num_workers,
        drop_last=False,
    )
    steps = len(loader) if tc.steps_per_epoch is None else min(len(loader), tc.steps_per_epoch)
    return sampler, loader, steps


def _save_epoch(
    out_dir: Path,
    job: TrainJob,
    config: BenchConfig,
    seed: int,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    scheduler,
    state: dict,
    keep_epochs: bool = False,
) -> None:
    """The checkpoint after an epoch (atomically: a kill leaves the last whole one), and with
    `keep_epochs` that epoch's weights beside it. `state`: precision, machine, epoch,
    epoch_losses, train_seconds and source_revision."""
    identity = {
        "format": CHECKPOINT_FORMAT,
        "config_name": config.name,
        "config_fingerprint": config.fingerprint(kd=bool(job.kd_layers)),
        "job": job.describe(),
        "model_config": dataclasses.asdict(job.model_config),
        "seed": seed,
        "threads": torch.get_num_threads(),  # its last digits depend on it
        "precision": state["precision"],  # and on this
        "machine": state["machine"],
        "source_revision": state["source_revision"],
        "epoch": state["epoch"],
        "epoch_losses": state["epoch_losses"],
        "model": model.state_dict(),
    }
    if keep_epochs:  # first: a kill between the two saves leaves the epoch to redo
        _atomic_torch_save(identity, epoch_snapshot_path(out_dir, job.run_name, state["epoch"]))
    _atomic_torch_save(
        {
            **identity,
            "train_seconds": state["train_seconds"],
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "torch_rng": torch.get_rng_state(),
        },
        checkpoint_path(out_dir, job.run_name),
    )


@dataclass
class _Training:
    """What one network's training loop works with, built in the order the random stream is
    drawn (the network, then the teacher, then a resumed run's state), so a resume draws what
    the uninterrupted run drew."""

    model: torch.nn.Module
    net: torch.nn.Module  #: the model, or its DDP wrapper
    teacher: torch.nn.Module | None
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.MultiStepLR
    sampler: DistributedSampler
    loader: DataLoader
    steps: int  #: optimiser steps an epoch
    anchors_hwk5: torch.Tensor
    step_precision: str  #: what this machine trains in (`benchmark.hardware`)
    epoch_losses: list[float]
    count_share: CountShare | None  #: `ranks_count_share`


def _check_batch_split(batch_frames: int, info: DistInfo) -> None:
    if batch_frames % info.world_size:
        # each process takes batch_frames / world_size frames a step: a remainder would train
        # another batch than the config says (and than a single process trains)
        raise ValueError(
            f"train.batch_frames={batch_frames} does not split over {info.world_size} "
            "processes; run a number of processes that divides it, or set "
            "train.batch_frames to a multiple of it"
        )


def _start_training(
    job: TrainJob,
    config: BenchConfig,
    train_set: FrameDataset,
    out_dir: Path,
    seed: int,
    info: DistInfo,
    ckpt: dict | None,
    path: Path,
) -> _Training:
    """The network, optimiser, schedule, teacher and data order, fresh or from `ckpt`."""
    tc = config.train
    _seed_everything(seed)
    step_precision = training_precision(tc.autocast_bf16, info.device)
    memory_format = (
        torch.channels_last
        if uses_channels_last(step_precision, tc.channels_last)
        else torch.contiguous_format
    )
    model = build_network(job).to(info.device, memory_format=memory_format)
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.lr)
    scheduler = torch.optim.lr_scheduler.MultiStepLR(
        optimizer, milestones=list(tc.milestones), gamma=tc.gamma
    )
    epoch_losses: list[float] = []
    teacher = _frozen_teacher(out_dir, config, job, info.device, memory_format)
    if ckpt is not None:
        load_weights(model, ckpt["model"], path)
        optimizer.load_state_dict(ckpt["optimizer"])
        scheduler.load_state_dict(ckpt["scheduler"])
        epoch_losses = list(ckpt["epoch_losses"])
        # after the teacher is built (its initialisation draws from the stream): a resumed run
        # then draws what the uninterrupted one drew from here on
        torch.set_rng_state(ckpt["torch_rng"])

    net = model
    if info.world_size > 1:
        net = data_parallel(model, info, job.model_config)
    sampler, loader, steps = _train_loader(train_set, tc, info, seed)
    anchors_hwk5 = head_anchors(train_set).to(info.device)  # the corner loss decodes boxes
    need_teacher_grid = job.input_grid == INPUT_TEACHER or teacher is not None
    train_set.with_teacher = need_teacher_grid  # skip unpacking grids nobody reads
    return _Training(
        model=model,
        net=net,
        teacher=teacher,
        optimizer=optimizer,
        scheduler=scheduler,
        sampler=sampler,
        loader=loader,
        steps=steps,
        anchors_hwk5=anchors_hwk5,
        step_precision=step_precision,
        epoch_losses=epoch_losses,
        count_share=ranks_count_share(info),
    )


def _train_step(
    run: _Training,
    job: TrainJob,
    tc: TrainConfig,
    batch: FrameBatch,
    epoch: int,
    step: int,
    device: torch.device,
) -> tuple[float, dict[str, float]]:
    """One optimiser step on `batch`: (its loss, the loss's parts for the progress bar)."""
    batch = batch.to(device)
    with _autocast(run.step_precision, device):
        out = run.net(input_bev(batch, job.input_grid), batch.agent_mask, batch.lidar_i_SE3_lidar_j)
        t_out = None
        if run.teacher is not None:
            with torch.no_grad():
                t_out = run.teacher(batch.teacher_bev, batch.agent_mask, batch.lidar_i_SE3_lidar_j)
    loss, parts = compute_loss(
        _float_output(out),
        batch,
        _float_output(t_out),
        job.kd_layers,
        kd_weight(tc.lambda_kd, tc.kd_warmup_epochs, epoch, step, run.steps),
        tc.box_loss,
        tc.box_weight,
        run.anchors_hwk5,
        kd_car_weight=tc.kd_car_weight,
        det_loss_norm=tc.det_loss_norm,
        kd_temperature=tc.kd_temperature,
        count_share=run.count_share,
    )
    run.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    run.optimizer.step()
    value = float(loss.detach())
    if not math.isfinite(value):
        raise ValueError(f"{job.run_name}: loss became {value} at epoch {epoch + 1} step {step}")
    return value, parts


def _train_epoch(
    run: _Training, job: TrainJob, tc: TrainConfig, epoch: int, info: DistInfo, bar: tqdm
) -> float:
    """One epoch (at most `run.steps` steps); the mean loss over every process's steps."""
    run.sampler.set_epoch(epoch)
    run.net.train()
    total, count = 0.0, 0
    for step, batch in enumerate(run.loader):
        if step >= run.steps:
            break
        value, parts = _train_step(run, job, tc, batch, epoch, step, info.device)
        total += value
        count += 1
        bar.set_postfix(loss=f"{value:.4f}", **{k: f"{v:.4f}" for k, v in parts.items()})
        bar.update(1)
    run.scheduler.step()
    return _mean_across_ranks(total, count, info)


@deterministic_algorithms()
def train_job(
    job: TrainJob,
    config: BenchConfig,
    train_set: FrameDataset,
    out_dir: Path,
    seed: int = 0,
    resume: bool = False,
    stop_after_epochs: int | None = None,
    progress: bool = True,
    dist_info: DistInfo | None = None,
    on_epoch_end: Callable[[int, float], None] | None = None,
    progress_position: int = 0,
    keep_epochs: bool = False,
) -> TrainResult:
    """Train `job` to `config.train.epochs` epochs, checkpointing each; reuse a finished one.

    `stop_after_epochs` stops after that many epochs of this call (what a kill leaves behind);
    `resume` continues an unfinished checkpoint, without it one is an error (never overwritten).
    `progress_position`: the progress bar's line (`benchmark.scheduler` trains several at once).
    `keep_epochs`: also keep each epoch's weights (`epoch_snapshot_path`, about the size of the
    weights each); they change nothing in the training or its checkpoint.
    """
    import time

    info = dist_info or setup_distributed()
    tc = config.train
    _check_batch_split(tc.batch_frames, info)
    path = checkpoint_path(out_dir, job.run_name)
    start_epoch, ckpt, finished = _reuse_or_resume(path, config, job, seed, resume)
    if finished is not None:
        return finished
    run = _start_training(job, config, train_set, out_dir, seed, info, ckpt, path)

    precision, machine = run.step_precision, machine_name(info.device)
    if ckpt is not None and ckpt.get("precision") not in (None, precision):
        precision = f"{ckpt['precision']}, resumed in {precision}"  # a resume on another machine
    revision = source_revision() if info.is_main else None
    if ckpt is not None and ckpt.get("source_revision") not in (None, revision):
        revision = f"{ckpt['source_revision']}, resumed at {revision or 'unknown code'}"
    t0 = time.perf_counter()
    earlier_seconds = float((ckpt or {}).get("train_seconds") or 0.0)  # before a resume
    done_here = 0
    for epoch in range(start_epoch, tc.epochs):
        if stop_after_epochs is not None and done_here >= stop_after_epochs:
            break
        bar = tqdm(
            total=run.steps,
            desc=f"{job.run_name} epoch {epoch + 1}/{tc.epochs}",
            unit="step",
            disable=not (progress and info.is_main),
            leave=False,
            position=progress_position,
        )
        try:
            mean_loss = _train_epoch(run, job, tc, epoch, info, bar)
        finally:
            bar.close()
        run.epoch_losses.append(mean_loss)
        done_here += 1
        if info.is_main:
            state = {
                "precision": precision,
                "machine": machine,
                "source_revision": revision,
                "epoch": epoch + 1,
                "epoch_losses": run.epoch_losses,
                "train_seconds": earlier_seconds + time.perf_counter() - t0,
            }
            _save_epoch(
                out_dir,
                job,
                config,
                seed,
                run.model,
                run.optimizer,
                run.scheduler,
                state,
                keep_epochs,
            )
        barrier(info)
        if on_epoch_end is not None:
            on_epoch_end(epoch + 1, mean_loss)
    seconds = time.perf_counter() - t0
    return TrainResult(
        path,
        start_epoch + done_here,
        run.epoch_losses,
        seconds=seconds,
        recorded_seconds=earlier_seconds + seconds,
        resumed_from=start_epoch,
        threads=torch.get_num_threads(),
        precision=precision,
        machine=machine,
        revision=revision,
    )


def _float_output(out, feature_names: tuple[str, ...] = ()):
    """The output with the tensors the losses read in float32 (autocast leaves bfloat16)."""
    if out is None:
        return None
    feats = dict(out.features)
    for name in feature_names:
        if name in feats:
            feats[name] = feats[name].float()
    return dataclasses.replace(
        out, cls_logits=out.cls_logits.float(), box_deltas=out.box_deltas.float(), features=feats
    )


def _mean_across_ranks(total: float, count: int, info: DistInfo) -> float:
    if info.world_size > 1:
        t = torch.tensor([total, float(count)], dtype=torch.float64, device=info.device)
        dist.all_reduce(t)
        total, count = float(t[0]), int(t[1])
    return total / max(count, 1)
