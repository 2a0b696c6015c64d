"""DDP: two CPU processes (gloo) train the smoke config together; rank 0 alone writes."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from bench_fixtures import FakeReader

from benchmark.cache import BevCache, anchors_khw5, build_cache
from benchmark.configs import SMOKE
from benchmark.data import FrameDataset
from benchmark.plan import JobFactory
from benchmark.train import setup_distributed, train_job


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
