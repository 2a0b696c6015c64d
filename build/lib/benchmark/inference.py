"""Run a trained network over the test frames and score it.

Per agent of every test frame: sigmoid scores of every anchor, the best candidates decoded
(`models.anchors.decode_boxes`), then `benchmark.nms.postprocess_many` (score threshold,
rotated NMS). Late-fusion variants move every agent's final boxes into each ego agent's frame,
drop those on the ego's own vehicle or with their centre outside its crop, and run one more NMS
(`benchmark.late_fusion.late_fuse`). AP is pooled over every (frame, agent) entry
(`benchmark.evaluate.evaluate_detections`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from benchmark.data import FrameDataset, collate_frames
from benchmark.evaluate import FrameDetections, evaluate_detections, subset_matches
from benchmark.hardware import scoring_memory_format
from benchmark.late_fusion import late_fuse_many
from benchmark.nms import postprocess_many
from benchmark.train import INPUT_TEACHER
from models.anchors import decode_boxes


@dataclass
class FramePredictions:
    """Final detections of every agent slot of one test frame, each in its own LiDAR frame."""

    dataset_index: int
    boxes: list[np.ndarray]  #: per slot (N, 5) float64 (x, y, w, l, yaw)
    scores: list[np.ndarray]  #: per slot (N,) float64
    edge_weights: np.ndarray | None = None  #: (n, n, h, w) DiscoNet W_{j->i}, first frames only


@dataclass
class Scores:
    ap: dict[float, float]
    boxes_sent_per_agent: float  #: mean detections an agent has per frame (late-fusion payload)
    entries: int
    extra: dict = field(default_factory=dict)
    #: what the AP pooled, one per (frame, agent) entry (`entries` order)
    detections: list[FrameDetections] = field(default_factory=list)
    ground_truths: list[np.ndarray] = field(default_factory=list)


#: frames whose crops go through NMS together (`benchmark.nms.postprocess_many`)
POSTPROCESS_FRAMES = 16


def _candidates(
    cls_logits: torch.Tensor,
    box_deltas: torch.Tensor,
    anchors_flat: torch.Tensor,
    threshold: float,
    max_candidates: int | None,
) -> tuple[np.ndarray, np.ndarray]:
    """cls_logits [K, H, W], box_deltas [K, 6, H, W] of one agent -> the decoded boxes and
    scores of its best anchors above `threshold` (at most `max_candidates`; None = all), before
    NMS."""
    scores = torch.sigmoid(cls_logits.float()).reshape(-1)
    cand = torch.nonzero(scores > threshold).reshape(-1)
    if max_candidates is not None and cand.numel() > max_candidates:
        cand = cand[torch.topk(scores[cand], max_candidates).indices]
    if cand.numel() == 0:
        return np.zeros((0, 5)), np.zeros(0)
    k, six, h, w = box_deltas.shape
    deltas = box_deltas.float().permute(0, 2, 3, 1).reshape(-1, six)[cand]
    boxes = decode_boxes(deltas.double(), anchors_flat[cand]).cpu().numpy()
    ok = np.isfinite(boxes).all(axis=1)
    return boxes[ok], scores[cand].cpu().numpy().astype(np.float64)[ok]


@torch.no_grad()
def predict(
    model: torch.nn.Module,
    dataset: FrameDataset,
    input_grid: str,
    score_threshold: float,
    nms_iou: float,
    batch_frames: int = 2,
    device: torch.device | None = None,
    keep_edge_weights: int = 1,
    progress: bool = True,
    desc: str = "scoring",
    merge_iou: float | None = None,
    max_candidates: int | None = None,
) -> list[FramePredictions]:
    """Final detections of every agent of every frame of `dataset` (dataset order).

    `merge_iou`: weighted NMS (`benchmark.nms.postprocess_detections`); None = plain NMS.
    `max_candidates`: the best-scoring anchors above `score_threshold` an agent decodes and
    sends into NMS, at most (`EvalConfig.max_candidates`); None = every one, as the reference.
    The crops of POSTPROCESS_FRAMES frames at a time go through NMS together (same results
    as one by one, fewer numpy calls). The model is moved to `device` in the layout scoring
    runs fastest in there (`benchmark.hardware.scoring_memory_format`).
    """
    device = device or torch.device("cpu")
    model = model.to(device, memory_format=scoring_memory_format(device)).eval()
    dataset.with_teacher = input_grid == INPUT_TEACHER
    anchors_flat = torch.as_tensor(dataset.anchors_flat, dtype=torch.float64, device=device)
    loader = DataLoader(dataset, batch_size=batch_frames, shuffle=False, collate_fn=collate_frames)
    preds: list[FramePredictions] = []
    pending: list[tuple[int, list[tuple[np.ndarray, np.ndarray]], np.ndarray | None]] = []

    def flush() -> None:
        crops = [crop for _, frame_crops, _ in pending for crop in frame_crops]
        final = iter(
            postprocess_many(
                crops, score_threshold, nms_iou, pre_nms_max=max_candidates, merge_iou=merge_iou
            )
        )
        for frame_index, frame_crops, ew in pending:
            kept = [next(final) for _ in frame_crops]
            boxes, scores = [b for b, _ in kept], [s for _, s in kept]
            preds.append(FramePredictions(frame_index, boxes, scores, ew))
        pending.clear()

    for batch in tqdm(loader, desc=desc, unit="batch", disable=not progress, leave=False):
        batch = batch.to(device)
        bev = batch.teacher_bev if input_grid == INPUT_TEACHER else batch.bev
        out = model(bev, batch.agent_mask, batch.lidar_i_SE3_lidar_j)
        for b in range(batch.batch_size):
            n = int(batch.agent_mask[b].sum())
            crops = [
                _candidates(
                    out.cls_logits[b, a],
                    out.box_deltas[b, a],
                    anchors_flat,
                    score_threshold,
                    max_candidates,
                )
                for a in range(n)
            ]
            ew = None
            if out.edge_weights is not None and len(preds) + len(pending) < keep_edge_weights:
                ew = out.edge_weights[b, :n, :n].float().cpu().numpy()
            pending.append((int(batch.frame_index[b]), crops, ew))
        if len(pending) >= POSTPROCESS_FRAMES:
            flush()
    flush()
    return preds


def entries(
    preds: list[FramePredictions], dataset: FrameDataset, late: bool, nms_iou: float
) -> tuple[list[FrameDetections], list[np.ndarray]]:
    """(detections, ground truths), one entry per agent of every frame; late = late fusion
    (every ego of every frame fused at once: `benchmark.late_fusion.late_fuse_many`)."""
    dets: list[FrameDetections] = []
    gts: list[np.ndarray] = []
    fusions = []  # late: (boxes, scores, T(k -> i)) of every ego i of every frame
    own_boxes = []  # late: the ego's own vehicle, which partners' boxes of are dropped
    for p in preds:
        frame = dataset.frame_labels(p.dataset_index)
        n = len(p.boxes)
        for i in range(n):
            gts.append(frame.boxes_of(i).astype(np.float64))
            if late:
                transforms = [frame.lidar_i_SE3_lidar_j[i, k].astype(np.float64) for k in range(n)]
                fusions.append((p.boxes, p.scores, transforms))
                own_boxes.append(frame.own_boxes[i].astype(np.float64))
            else:
                dets.append(FrameDetections(p.boxes[i], p.scores[i]))
    if late:
        region = (dataset.grid.x_range_m, dataset.grid.y_range_m)
        for boxes, scores in late_fuse_many(fusions, nms_iou, own_boxes, region):
            dets.append(FrameDetections(boxes, scores))
    return dets, gts


def entry_keys(preds: list[FramePredictions], dataset: FrameDataset) -> list[tuple[str, int]]:
    """(sample token, agent k) of every entry, in `entries` order."""
    keys = []
    for p in preds:
        labels = dataset.frame_labels(p.dataset_index)
        keys += [(labels.sample_token, int(labels.agent_indices[i])) for i in range(len(p.boxes))]
    return keys


def score(
    preds: list[FramePredictions],
    dataset: FrameDataset,
    iou_thresholds: tuple[float, ...],
    late: bool,
    nms_iou: float,
    others_only: list[np.ndarray] | None = None,
) -> Scores:
    """AP at every IoU threshold, pooled over every agent of every frame.

    `others_only`: one bool mask per entry (`entries` order) of the ground truth that only
    other agents' points hit (`benchmark.visibility.seen_by_self`, negated); when given, the AP
    on those cars alone goes to `extra["ap_others_only"]` (`evaluate.subset_matches`).
    """
    dets, gts = entries(preds, dataset, late, nms_iou)
    ap = evaluate_detections(dets, gts, iou_thresholds)
    sent = [len(b) for p in preds for b in p.boxes]
    extra = {}
    if others_only is not None:
        subset = subset_matches(dets, gts, others_only, iou_thresholds)
        extra["ap_others_only"] = {t: curve.ap for t, (_, curve) in subset.items()}
        extra["others_only_cars"] = int(sum(int(np.count_nonzero(m)) for m in others_only))
    return Scores(
        ap=ap,
        boxes_sent_per_agent=float(np.mean(sent)) if sent else 0.0,
        entries=len(dets),
        extra=extra,
        detections=dets,
        ground_truths=gts,
    )
