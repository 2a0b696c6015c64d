"""benchmarks/box_regression.py: the centre-code slope, and the positives' codes of a real network."""

from __future__ import annotations

import numpy as np
import pytest
from bench_fixtures import FakeReader, benchmark_script

from benchmark.cache import anchors_khw5, build_cache
from benchmark.configs import SMOKE
from benchmark.data import FrameDataset
from benchmark.plan import JobFactory
from benchmark.train import build_network
from models.anchors import decode_boxes


@pytest.fixture(scope="module")
def box_regression():
    with benchmark_script("box_regression") as module:
        yield module


def test_slope_is_one_for_a_regressed_code_and_zero_for_a_constant(box_regression):
    t = np.random.default_rng(0).normal(size=500)
    assert box_regression.slope_and_correlation(t, t) == pytest.approx((1.0, 1.0))
    assert box_regression.slope_and_correlation(0.5 * t + 3, t) == pytest.approx((0.5, 1.0))
    slope, corr = box_regression.slope_and_correlation(np.full(500, 0.2), t)
    assert slope == pytest.approx(0.0) and corr == pytest.approx(0.0)


def test_positive_codes_are_the_targets_of_the_positive_anchors(box_regression, tmp_path):
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    test = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=4)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    pred, target, anchors = box_regression.positive_codes(build_network(job).eval(), "own", test)
    assert pred.shape == target.shape and pred.shape[1] == 6 and len(anchors) == len(pred) > 0
    # a positive's target decodes, against its anchor, to a box near that anchor (IoU rule)
    boxes = decode_boxes(target, anchors)
    assert np.all(np.hypot(*(boxes[:, :2] - anchors[:, :2]).T) < np.hypot(*anchors[:, 2:4].T))
