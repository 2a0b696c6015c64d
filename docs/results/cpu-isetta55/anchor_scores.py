"""On the positive anchors of the test frames: per anchor shape k and car kind (Isetta or not),
the mean foreground probability, and the decoded box's IoU with its target (session 55):

    A='anchors.shapes_wlyaw=((2.0, 4.0, 0.0), (2.0, 4.0, 1.5707963267948966), (2.0, 4.0, -0.7853981633974483), (1.5, 2.2, 0.0))'
    python docs/results/cpu-isetta55/anchor_scores.py upper-bound@runs/isetta55-s9 --set "$A"
"""

import argparse
import sys

sys.path.insert(0, "benchmarks")
import numpy as np
import torch
import trained_networks
from torch.utils.data import DataLoader

from benchmark.data import collate_frames
from benchmark.rotated_iou import rotated_iou_pairs
from benchmark.train import input_bev
from models.anchors import decode_boxes

parser = argparse.ArgumentParser()
trained_networks.add_arguments(parser)
nets = trained_networks.resolve(parser.parse_args())
test = nets.test_set()
test.with_teacher = True
anchors_flat = torch.as_tensor(test.anchors_flat, dtype=torch.float64)
for row, run, trained_with in nets.networks():
    model = trained_networks.load_network(row, run, trained_with)
    rows = []
    with torch.no_grad():
        for batch in DataLoader(test, batch_size=4, shuffle=False, collate_fn=collate_frames):
            out = model(
                input_bev(batch, row.job.input_grid), batch.agent_mask, batch.lidar_i_SE3_lidar_j
            )
            b, a, flat = batch.positive_index.unbind(1)
            h, w = out.cls_logits.shape[-2:]
            k, rest = flat // (h * w), flat % (h * w)
            r, c = rest // w, rest % w
            pred = out.box_deltas[b, a, k, :, r, c].double()
            score = torch.sigmoid(out.cls_logits[b, a, k, r, c].float())
            best_other = torch.sigmoid(out.cls_logits[b, a, :, r, c].float())  # (P, K)
            anc = anchors_flat[flat]
            target_box = decode_boxes(batch.box_targets.double(), anc)
            iou = rotated_iou_pairs(decode_boxes(pred, anc).numpy(), target_box.numpy())
            small = target_box[:, 2].numpy() < 1.6
            for i in range(len(iou)):
                rows.append(
                    (
                        int(k[i]),
                        bool(small[i]),
                        float(score[i]),
                        float(iou[i]),
                        best_other[i].numpy(),
                    )
                )
    print(row.label, run)
    for kk in sorted({x[0] for x in rows}):
        for sm in (True, False):
            sel = [x for x in rows if x[0] == kk and x[1] == sm]
            if not sel:
                continue
            sc = np.array([x[2] for x in sel])
            io = np.array([x[3] for x in sel])
            allk = np.array([x[4] for x in sel]).mean(0)
            print(
                f"  k={kk} {'isetta' if sm else 'other '} positives {len(sel):6d}  p(fg) {sc.mean():.3f}  decoded IoU {io.mean():.3f}  p(fg) of every k at these cells {np.round(allk, 3)}"
            )
