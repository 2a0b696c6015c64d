"""benchmarks/feature_gap.py: linear CKA, and the KD term / CKA of real networks' maps."""

from __future__ import annotations

import pytest
import torch
from bench_fixtures import FakeReader, benchmark_script

from benchmark.cache import anchors_khw5, build_cache
from benchmark.configs import SMOKE
from benchmark.data import FrameDataset, collate_frames
from benchmark.plan import JobFactory
from benchmark.train import INPUT_TEACHER, build_network
from models.backbone import post_collaboration_maps
from models.losses import kd_loss


@pytest.fixture(scope="module")
def feature_gap():
    with benchmark_script("feature_gap") as module:
        yield module


def test_cka_is_one_for_a_rotated_scaled_copy_and_near_zero_for_unrelated_maps(feature_gap):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(4000, 6, generator=g) + 2.0
    q, _ = torch.linalg.qr(torch.randn(6, 6, generator=g))
    same, chunked, unrelated = (feature_gap.CrossMoments() for _ in range(3))
    same.update(x, 3.0 * x @ q + 1.0)  # a rotation, a scale and a shift of the same map
    for part in x.split(1000):  # the moments add up over batches
        chunked.update(part, 3.0 * part @ q + 1.0)
    unrelated.update(x, torch.randn(4000, 4, generator=g))
    assert same.cka() == pytest.approx(1.0, abs=1e-9)
    assert chunked.cka() == pytest.approx(same.cka(), abs=1e-9)
    assert unrelated.cka() < 0.02
    with pytest.raises(ValueError, match="no rows"):
        feature_gap.CrossMoments().cka()


def test_the_teacher_against_itself_has_no_gap_and_another_network_has_one(feature_gap, tmp_path):
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    val = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=4)
    jobs = JobFactory(SMOKE, "fake")
    torch.manual_seed(0)
    teacher = build_network(jobs.teacher()).eval()
    student = build_network(jobs.plain("v2vnet")).eval()
    layers = tuple(post_collaboration_maps(SMOKE.model.collab_level))
    itself = feature_gap.feature_gap(teacher, INPUT_TEACHER, teacher, val, layers)
    other = feature_gap.feature_gap(student, "own", teacher, val, layers)
    assert set(itself) == set(feature_gap.SUBSETS) == set(other)
    for subset in feature_gap.SUBSETS:
        assert set(itself[subset]) == set(layers) == set(other[subset])
        for name in layers:
            kl, cka = itself[subset][name]
            assert kl == pytest.approx(0.0, abs=1e-9) and cka == pytest.approx(1.0, abs=1e-6)
            kl, cka = other[subset][name]
            assert kl > 0.0 and cka < 0.99  # untrained maps are small: their softmaxes near flat


def test_all_cells_kl_is_the_kd_loss_and_car_cells_are_where_positives_are(feature_gap, tmp_path):
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    val = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=2)
    batch = collate_frames([val[0], val[1]])
    g = torch.Generator().manual_seed(1)
    b, a = batch.agent_mask.shape
    maps = {who: {"M1": 3 * torch.randn(b, a, 6, 8, 8, generator=g)} for who in ("s", "t")}
    s, t = (feature_gap.cells(maps[who]["M1"], batch.agent_mask) for who in ("s", "t"))
    expected = kd_loss(maps["s"], maps["t"], ("M1",), batch.agent_mask)
    assert float(feature_gap.cell_kl(s, t).sum()) / s.numel() == pytest.approx(
        float(expected), rel=1e-5
    )
    # a car cell of the full-resolution map is exactly a cell with a positive anchor
    h, w = batch.cls_targets.shape[-2:]
    cars = feature_gap.car_cells(batch.cls_targets, batch.agent_mask, (h, w))
    positive = batch.cls_targets.amax(dim=2)[batch.agent_mask].reshape(-1) > 0
    assert cars.any() and torch.equal(cars, positive)
    # on a coarser map a cell is a car cell when any finer cell under it is
    coarse = feature_gap.car_cells(batch.cls_targets, batch.agent_mask, (h // 4, w // 4))
    assert coarse.numel() * 16 == cars.numel() and 0 < int(coarse.sum()) <= int(cars.sum())


def test_car_cell_share_is_the_mean_of_the_car_cells(feature_gap, tmp_path):
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    val = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=2)
    h, w = SMOKE.grid.shape[1:]
    share = feature_gap.car_cell_share(val, {"full": (h, w), "quarter": (h // 4, w // 4)})
    batch = collate_frames([val[0], val[1]])
    cars = feature_gap.car_cells(batch.cls_targets, batch.agent_mask, (h, w))
    assert share["full"] == pytest.approx(float(cars.double().mean()))
    assert 0 < share["full"] <= share["quarter"] < 1
