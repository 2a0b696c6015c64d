"""benchmarks/box_fit.py: each car's best-overlapping box and its errors, on hand-made boxes."""

from __future__ import annotations

import numpy as np
import pytest
from bench_fixtures import benchmark_script

from benchmark.evaluate import FrameDetections


@pytest.fixture(scope="module")
def best_fits():
    with benchmark_script("box_fit") as module:
        yield module.best_fits


def test_best_box_whatever_its_score_and_its_errors(best_fits):
    car_a = [0.0, 0.0, 2.0, 4.0, 0.0]
    car_b = [20.0, 0.0, 2.0, 4.0, 0.0]
    dets = [
        FrameDetections(
            boxes=np.array(
                [
                    [0.5, 0.0, 2.0, 4.0, 0.0],  # a worse fit of car a, best score
                    [0.0, 0.0, 2.0, 4.4, np.pi],  # car a's best fit (yaw pi is the same box)
                    [40.0, 0.0, 2.0, 4.0, 0.0],  # nothing
                ]
            ),
            scores=np.array([0.9, 0.1, 0.5]),
        ),
        FrameDetections(boxes=np.zeros((0, 5)), scores=np.zeros(0)),  # car of a frame with no boxes
    ]
    gts = [np.array([car_a, car_b]), np.array([car_a])]
    best, errors = best_fits(dets, gts)
    np.testing.assert_allclose(best, [4.0 / 4.4, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(errors, [[0.0, 0.4, 0.0, 0.0]], atol=1e-6)


def test_no_detections_anywhere_is_empty_not_an_error(best_fits):
    dets = [FrameDetections(boxes=np.zeros((0, 5)), scores=np.zeros(0))]
    best, errors = best_fits(dets, [np.array([[0.0, 0.0, 2.0, 4.0, 0.0]])])
    assert best.tolist() == [0.0] and errors.shape == (0, 4)
