"""DDP: two CPU processes (gloo) train the smoke config together; rank 0 alone writes."""

from __future__ import annotations

import dataclasses
import json
import os
import socket
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from bench_fixtures import FakeReader

from benchmark.cache import BevCache, anchors_khw5, build_cache
from benchmark.configs import SMOKE
from benchmark.data import FrameBatch, FrameDataset, collate_frames
from benchmark.plan import JobFactory
from benchmark.train import compute_loss, ranks_count_share, setup_distributed, train_job
from models.outputs import DetectorOutput


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world: int, port: int, cache_dir: str, out_dir: str) -> None:
    os.environ.update(
        {
            "MASTER_ADDR": "127.0.0.1",
            "MASTER_PORT": str(port),
            "WORLD_SIZE": str(world),
            "RANK": str(rank),
        }
    )
    torch.set_num_threads(1)
    info = setup_distributed()
    wrapped = []  # this rank's own network: the checkpoint is rank 0's alone, so the ranks'
    real_ddp = torch.nn.parallel.DistributedDataParallel  # weights were compared with itself

    def keep(model, **kwargs):
        wrapped.append(model)
        return real_ddp(model, **kwargs)

    torch.nn.parallel.DistributedDataParallel = keep
    try:
        assert info.world_size == world and info.rank == rank
        cache = BevCache(Path(cache_dir))
        data = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=8)
        job = JobFactory(SMOKE, "fake").plain("lower-bound")
        result = train_job(job, SMOKE, data, Path(out_dir), seed=0, progress=False, dist_info=info)
        (model,) = wrapped
        # parameters, not buffers: batch norm's running statistics follow each rank's own batch
        total = sum(float(v.detach().double().sum()) for v in model.parameters())
        Path(out_dir, f"rank{rank}.txt").write_text(f"{total!r} {result.epoch_losses[0]!r}")
    finally:
        torch.nn.parallel.DistributedDataParallel = real_ddp
        dist.destroy_process_group()


def test_two_process_gloo_training(tmp_path: Path) -> None:
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    out = tmp_path / "out"
    mp.spawn(_worker, args=(2, _free_port(), str(cache.folder), str(out)), nprocs=2, join=True)
    files = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert files == ["lower-bound.pt"]  # one checkpoint, no temp files left by a second writer
    r0, r1 = (Path(out, f"rank{r}.txt").read_text().split() for r in (0, 1))
    # the same weights on both ranks (gradients all-reduced: without DDP's sync they differ,
    # session 63) and the same all-reduced epoch loss
    assert r0 == r1
    ckpt = torch.load(out / "checkpoints" / "lower-bound.pt", weights_only=False)
    assert ckpt["epoch"] == SMOKE.train.epochs


class _ScaledOutputs(torch.nn.Module):
    """A stand-in network for the loss: fixed random maps of each frame, scaled by three
    weights (logits, box codes, the "H" map), so the loss's gradient is three numbers."""

    def __init__(self, frame_shape: tuple[int, ...]) -> None:
        super().__init__()
        self.scales = torch.nn.Parameter(torch.tensor([1.0, 0.5, 2.0]))
        self.frame_shape = frame_shape

    @staticmethod
    def maps(frame: int, shape: tuple[int, ...]) -> dict[str, torch.Tensor]:
        g = torch.Generator().manual_seed(100 + frame)
        a, k, h, w = shape
        return {
            "cls": torch.randn(a, k, h, w, generator=g),
            "box": torch.randn(a, k, 6, h, w, generator=g),
            "H": torch.randn(a, 8, h // 4, w // 4, generator=g),
            "teacher": torch.randn(a, 8, h // 4, w // 4, generator=g),
        }

    def forward(self, frames: torch.Tensor) -> DetectorOutput:
        m = [self.maps(int(f), self.frame_shape) for f in frames]
        stack = {key: torch.stack([x[key] for x in m]) for key in m[0]}
        return DetectorOutput(
            cls_logits=self.scales[0] * stack["cls"],
            box_deltas=self.scales[1] * stack["box"],
            features={"H": self.scales[2] * stack["H"]},
        )


#: (det_loss_norm, kd_car_weight) of each gradient the ranks compare with one process's
LOSS_CASES = (("positives", 1.0), ("agents", 5.0))


def _loss_batch(data: FrameDataset, frames: list[int]) -> FrameBatch:
    """Frames 0 and 1 of `data`, frame 0 with its third agent gone: the two ranks' halves then
    differ in positives and in agents."""
    batch = collate_frames([data[i] for i in frames])
    mask = batch.agent_mask.clone()
    mask[[i for i, f in enumerate(frames) if f == 0], 2] = False
    return dataclasses.replace(batch, agent_mask=mask)


def _loss_gradients(
    net: torch.nn.Module, scales: torch.nn.Parameter, batch: FrameBatch, share
) -> list[float]:
    """d loss / d scales of each of `LOSS_CASES`, one after the other."""
    grads: list[float] = []
    for norm, car_weight in LOSS_CASES:
        out = net(batch.frame_index)
        shape = tuple(out.cls_logits.shape[1:])
        maps = [_ScaledOutputs.maps(int(f), shape) for f in batch.frame_index]
        teacher = DetectorOutput(
            cls_logits=out.cls_logits.detach(),
            box_deltas=out.box_deltas.detach(),
            features={"H": torch.stack([m["teacher"] for m in maps])},
        )
        loss, _ = compute_loss(
            out,
            batch,
            teacher,
            ("H",),
            lambda_kd=3.0,
            det_loss_norm=norm,
            kd_car_weight=car_weight,
            count_share=share,
        )
        scales.grad = None
        loss.backward()
        grads += scales.grad.tolist()
    return grads


def _loss_worker(rank: int, port: int, cache_dir: str, out_dir: str) -> None:
    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE="2", RANK=str(rank)
    )
    torch.set_num_threads(1)
    info = setup_distributed()
    try:
        data = FrameDataset(BevCache(Path(cache_dir)), "train", SMOKE.grid, anchors_khw5(SMOKE))
        batch = _loss_batch(data, [rank])  # the rank's half of the one-process batch [0, 1]
        model = _ScaledOutputs(tuple(batch.cls_targets.shape[1:]))
        net = torch.nn.parallel.DistributedDataParallel(model)
        share = ranks_count_share(info)
        grads = _loss_gradients(net, model.scales, batch, share)
        # one positive in all, on rank 0: 1 / 2, so that DDP's mean of (g / 0.5, 0) is g
        lone = float(share(torch.tensor(float(rank == 0))))
        Path(out_dir, f"rank{rank}.json").write_text(json.dumps({"grads": grads, "lone": lone}))
    finally:
        dist.destroy_process_group()


def test_two_ranks_train_on_the_gradient_of_one_process(tmp_path: Path) -> None:
    """Each rank divided its loss by its own positives (or agents, or KD cells), so DDP's mean
    of the ranks' gradients weighed a positive on a rank with few of them more than one on a
    rank with many: two ranks did not train as one process on the same frames. Now each count
    is the ranks' total over their number (`ranks_count_share`), and the DDP gradient is the
    one-process gradient of the whole batch."""
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    data = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE))
    whole = _loss_batch(data, [0, 1])
    halves = [_loss_batch(data, [f]) for f in (0, 1)]
    assert len({int((h.cls_targets[h.agent_mask] > 0).sum()) for h in halves}) == 2
    model = _ScaledOutputs(tuple(whole.cls_targets.shape[1:]))
    expected = _loss_gradients(model, model.scales, whole, None)
    mp.spawn(_loss_worker, args=(_free_port(), str(cache.folder), str(tmp_path)), nprocs=2)
    for rank in (0, 1):
        got = json.loads(Path(tmp_path, f"rank{rank}.json").read_text())
        assert got["grads"] == pytest.approx(expected, rel=1e-5)
        assert got["lone"] == 0.5


def _compressed_worker(rank: int, port: int, out_dir: str) -> None:
    """A compressed DiscoNet's step on two ranks, rank 1's batch holding a single agent."""
    from benchmark.configs import model_config_for
    from benchmark.train import data_parallel
    from models.registry import build_model

    os.environ.update(
        MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE="2", RANK=str(rank)
    )
    torch.set_num_threads(1)
    info = setup_distributed()
    try:
        torch.manual_seed(0)
        config = dataclasses.replace(model_config_for(SMOKE), compression_ratio=4)
        net = data_parallel(build_model("disconet", config=config), info, config)
        c, h, w = SMOKE.grid.shape
        mask = torch.zeros(1, 5, dtype=torch.bool)
        mask[0, : 3 if rank == 0 else 1] = True  # rank 1: no pair, so no message to encode
        poses = torch.eye(4).repeat(1, 5, 5, 1, 1)
        for _ in range(2):
            out = net(torch.rand(1, 5, c, h, w), mask, poses)
            (out.cls_logits.sum() + out.box_deltas.sum()).backward()
        Path(out_dir, f"rank{rank}.ok").write_text("ok")
        del net
        dist.barrier()  # no rank tears down while the other's last reduction may be in flight
    finally:
        dist.destroy_process_group()


def test_a_compressed_message_trains_on_a_rank_without_a_pair(tmp_path: Path) -> None:
    """The codec runs only where two agents meet: DDP stopped the second step with "Expected to
    have finished reduction in the prior iteration" on the rank whose frame has one agent, and
    its peer waited for it until killed (a CUDA-readiness audit, confirmed on gloo)."""
    mp.spawn(_compressed_worker, args=(_free_port(), str(tmp_path)), nprocs=2, join=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rank0.ok", "rank1.ok"]


def test_bench_under_torchrun_end_to_end(tmp_path: Path) -> None:
    """`torchrun --nproc_per_node 2 -m v2xsim bench` (the README's DDP command, on gloo):
    both ranks train, rank 0 scores and summarises the seeds, every rank leaves together."""
    import subprocess
    import sys

    from v2xsim.generation import GenerateOptions, generate_dataset
    from v2xsim.sources import SyntheticSource

    data = tmp_path / "v2xsim"
    generate_dataset(
        SyntheticSource(seed=0, frames=3, range_m=20.0),
        GenerateOptions(out_dir=data, scenes=4, progress=False),
    )
    out = tmp_path / "bench"
    run = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "-m", "v2xsim"]
        + ["bench", "disconet", "--config", "smoke", "--data", str(data), "--out", str(out)]
        + ["--seeds", "0,1"],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (out / "disconet" / "seeds.json").is_file()
    for seed in (0, 1):
        assert (out / f"seed-{seed}" / "disconet" / "results.json").is_file()
    assert "Traceback" not in run.stderr


def test_teardown_ends_only_the_group_bench_made(monkeypatch) -> None:
    """`bench` called in a process whose own code made a process group destroyed it on the way
    out (a review); now only the group `setup_distributed` made is ended, and only after a run
    that ended well (`benchmark.command.run`)."""
    from benchmark import train

    dist.init_process_group(
        "gloo", init_method=f"tcp://127.0.0.1:{_free_port()}", rank=0, world_size=1
    )
    try:
        assert setup_distributed().world_size == 1  # WORLD_SIZE unset: one process, no join
        train.teardown_distributed()
        assert dist.is_initialized()
    finally:
        dist.destroy_process_group()


def test_a_rank_waiting_for_a_failed_rank_0_says_so_in_one_line(monkeypatch) -> None:
    """Rank 0 scores alone; when it stops with an error, the ranks waiting for it ended in
    gloo's "Connection closed by peer" traceback (a review, with torchrun)."""
    from benchmark import train

    def closed(info) -> None:
        raise RuntimeError("[../gloo/transport/tcp/pair.cc:534] Connection closed by peer")

    monkeypatch.setattr(train, "barrier", closed)
    with pytest.raises(ValueError, match=r"^rank 1: rank 0 stopped before the end"):
        train.wait_for_main(train.DistInfo(rank=1, world_size=2))
