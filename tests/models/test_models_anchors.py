import math

import numpy as np
import pytest
import torch

from models.anchors import AnchorConfig, decode_boxes, encode_boxes, make_anchors
from models.bev_geometry import BevGridSpec


def test_anchors_sit_on_cell_centres_with_reference_shapes():
    grid = BevGridSpec(cell_m=2.0)
    anchors = make_anchors(grid, AnchorConfig())
    assert anchors.shape == (32, 32, 6, 5)
    # row 3, col 5 -> x = -32 + 5.5 * 2, y = -32 + 3.5 * 2
    assert anchors[3, 5, 0, :2].tolist() == pytest.approx([-21.0, -25.0])
    expected = [[2, 4, 0], [2, 4, math.pi / 2], [2, 4, -math.pi / 4],
                [3, 12, 0], [3, 12, math.pi / 2], [3, 12, -math.pi / 4]]  # fmt: skip
    np.testing.assert_allclose(anchors[3, 5, :, 2:].numpy(), expected, atol=1e-6)


def test_encode_decode_round_trip():
    rng = np.random.default_rng(1)
    n = 500
    anchors = np.stack(
        [rng.uniform(-30, 30, n), rng.uniform(-30, 30, n), rng.choice([2.0, 3.0], n),
         rng.choice([4.0, 12.0], n), rng.choice([0, math.pi / 2, -math.pi / 4], n)], 1
    )  # fmt: skip
    boxes = np.stack(
        [anchors[:, 0] + rng.normal(0, 1, n), anchors[:, 1] + rng.normal(0, 1, n),
         rng.uniform(1.4, 2.7, n), rng.uniform(2.2, 6.3, n), rng.uniform(-math.pi, math.pi, n)], 1
    )  # fmt: skip
    deltas = encode_boxes(boxes, anchors)
    assert isinstance(deltas, np.ndarray) and deltas.shape == (n, 6)
    back = decode_boxes(deltas, anchors)
    np.testing.assert_allclose(back[:, :4], boxes[:, :4], atol=1e-9)
    yaw_err = np.angle(np.exp(1j * (back[:, 4] - boxes[:, 4])))
    np.testing.assert_allclose(yaw_err, 0, atol=1e-9)
    assert np.all((back[:, 4] >= -math.pi) & (back[:, 4] < math.pi))
    # torch in, torch out, same numbers
    t = decode_boxes(encode_boxes(torch.from_numpy(boxes), torch.from_numpy(anchors)), anchors)
    np.testing.assert_allclose(t.numpy(), back, atol=1e-9)


def test_box_on_its_anchor_encodes_to_zero_offsets():
    anchor = np.array([1.0, 2.0, 2.0, 4.0, 0.3])
    np.testing.assert_allclose(encode_boxes(anchor, anchor), [0, 0, 0, 0, 0, 1], atol=1e-12)
