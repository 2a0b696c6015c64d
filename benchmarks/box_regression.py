"""Does each network regress where its boxes are? The box codes on the positive anchors of the test frames.

    .venv/bin/python benchmarks/box_regression.py upper-bound@runs/full-s0 disconet@runs/full-s0 \
        v2vnet@runs/full-s0 when2com-pose-aware@runs/full-s0 lower-bound@runs/full-s0

Arguments as in bootstrap_ap.py (ROW@RUN_DIR[@SECTION.FIELD=VALUE...]). Every positive anchor
of every (test frame, agent) has a target box; the network's box codes there are decoded and
compared with it, before any score or NMS. Per network it prints the mean IoU of those boxes
with their targets and the share at IoU >= 0.7, and, for the centre codes dx = (x - x_a) / w_a
and dy = (y - y_a) / l_a, the least-squares slope of the predicted code on the target code over
the positives (pooled over the anchor shapes) and their correlation: slope 1 places the box
where the car is, slope 0 predicts one offset for every anchor, so the box stays where the
anchor is. A network whose centre slopes are near 0 has not learnt to place its boxes, and its
AP@0.7 rests on which of its anchors happen to sit on a car's centre.
"""

from __future__ import annotations

import numpy as np
import script_args  # before torch: it unsets an empty OMP_NUM_THREADS
import torch
import trained_networks
from torch.utils.data import DataLoader

from benchmark.data import collate_frames
from benchmark.rotated_iou import rotated_iou_pairs
from benchmark.train import input_bev
from models.anchors import decode_boxes


def slope_and_correlation(pred: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """Least-squares slope of `pred` on `target` and their Pearson correlation (1-D arrays)."""
    p, t = pred - pred.mean(), target - target.mean()
    slope = float((p * t).sum() / max((t * t).sum(), 1e-12))
    corr = float((p * t).sum() / max(np.sqrt((p * p).sum() * (t * t).sum()), 1e-12))
    return slope, corr


@torch.no_grad()
def positive_codes(model, input_grid: str, test) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(predicted [P, 6], target [P, 6], anchors [P, 5]) on every positive anchor of `test`."""
    test.with_teacher = True
    anchors_flat = torch.as_tensor(test.anchors_flat, dtype=torch.float64)
    preds, targets, anchors = [], [], []
    for batch in DataLoader(test, batch_size=4, shuffle=False, collate_fn=collate_frames):
        out = model(input_bev(batch, input_grid), batch.agent_mask, batch.lidar_i_SE3_lidar_j)
        b, a, flat = batch.positive_index.unbind(1)
        h, w = out.cls_logits.shape[-2:]
        k, rest = flat // (h * w), flat % (h * w)
        preds.append(out.box_deltas[b, a, k, :, rest // w, rest % w].double())
        targets.append(batch.box_targets.double())
        anchors.append(anchors_flat[flat])
    return tuple(torch.cat(x).numpy() for x in (preds, targets, anchors))


def main() -> None:
    parser = script_args.script_parser(__doc__)
    trained_networks.add_arguments(parser)
    nets = trained_networks.resolve(parser.parse_args())
    test = nets.test_set()
    width = max(len(row.label) for row, _ in nets.rows)
    for row, run, trained_with in nets.networks():
        model = trained_networks.load_network(row, run, trained_with)
        pred, target, anchors = positive_codes(model, row.job.input_grid, test)
        iou = rotated_iou_pairs(decode_boxes(pred, anchors), decode_boxes(target, anchors))
        (sx, rx), (sy, ry) = (slope_and_correlation(pred[:, c], target[:, c]) for c in (0, 1))
        print(
            f"{row.label:{width}s}  positives {len(iou)}  IoU with target: mean {iou.mean():.3f},"
            f" >= 0.7 {100 * np.mean(iou >= 0.7):.1f} %  centre slope (r): dx {sx:.2f} ({rx:.2f})"
            f"  dy {sy:.2f} ({ry:.2f})",
            flush=True,
        )


if __name__ == "__main__":
    main()
