"""Training losses: focal classification, box regression (smooth-L1 or corner), and KD.

Conventions: ``cls_targets`` FloatTensor/LongTensor[B, A, K, H, W] with 1 = positive anchor,
0 = negative, -1 = ignored; ``reg_targets`` [B, A, K, 6, H, W] (`models.anchors.encode_boxes`
of each positive anchor's box; other entries unused). Absent agents never count.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F

from models.outputs import DetectorOutput

DEFAULT_KD_LAYERS: tuple[str, ...] = ("H", "M1", "M2", "M3")
BOX_LOSSES = ("smooth_l1", "corner")
#: what the summed detection loss is divided by: "agents", the present agents (the reference
#: code divides by the batch's agent slots, the paper's loss is a sum over agents, and its
#: lambda_kd 1e5 is set against that scale); "positives", the positive anchors (RetinaNet's
#: rule, which `cpu` was tuned with: about 100 positives an agent there, 7,000 at the paper's)
DET_LOSS_NORMS = ("agents", "positives")
#: maps the count of what a loss sums over (this process's positives, agents or cells; a float
#: tensor) to what the sum is divided by; None: max(1, the count). Under DDP `benchmark.train`
#: passes max(1, the count summed over the ranks) / the number of ranks: DDP averages the ranks'
#: gradients, so each rank's sum divided by it gives the gradient of the one-process loss on
#: the whole batch, whatever each rank's share of the positives.
CountShare = Callable[[torch.Tensor], torch.Tensor]


def _divisor(count: torch.Tensor, share: CountShare | None) -> torch.Tensor:
    return count.clamp(min=1) if share is None else share(count)


def _element_count(n: int, share: CountShare | None, device: torch.device) -> int | torch.Tensor:
    """`_divisor` of n elements; an int where nothing is shared, so one process divides as it
    always did (bit for bit: a float32 count would round above 2^24 elements)."""
    if share is None:
        return max(1, n)
    return share(torch.tensor(float(n), dtype=torch.float64, device=device)).float()


def focal_loss(
    logits: torch.Tensor, targets: torch.Tensor, *, alpha: float = 0.25, gamma: float = 2.0
) -> torch.Tensor:
    """Per-anchor sigmoid focal loss (same shape as ``logits``), 0 where ``targets == -1``.

    FL = -α_t (1 - p_t)^γ log p_t with p = σ(logit), p_t = p for positives and 1 - p for
    negatives, α_t = α for positives, 1 - α for negatives (RetinaNet). Equivalent to the
    reference's 2-class softmax focal loss on the logit difference.
    """
    logits = logits.float()  # bf16 autocast outputs: the log terms need float32
    valid = targets >= 0
    y = (targets > 0).to(logits.dtype)
    ce = F.binary_cross_entropy_with_logits(logits, y, reduction="none")
    p = torch.sigmoid(logits)
    p_t = p * y + (1 - p) * (1 - y)
    alpha_t = alpha * y + (1 - alpha) * (1 - y)
    loss = alpha_t * (1 - p_t).pow(gamma) * ce
    return loss * valid.to(loss.dtype)


def box_regression_loss(
    pred: torch.Tensor, target: torch.Tensor, *, beta: float = 1.0 / 9.0
) -> torch.Tensor:
    """Smooth-L1 summed over the 6 box codes: [P, 6], [P, 6] -> [P] (β = 1/9 as SECOND)."""
    return F.smooth_l1_loss(pred, target, beta=beta, reduction="none").sum(dim=-1)


def _corners(boxes: torch.Tensor) -> torch.Tensor:
    """[P, 5] (x, y, w, l, yaw) -> [P, 4, 2] corners (same order as sim.geometry.bev_box_corners)."""
    hl, hw = boxes[:, 3:4] / 2, boxes[:, 2:3] / 2
    local_x = torch.cat([hl, hl, -hl, -hl], dim=1)
    local_y = torch.cat([-hw, hw, hw, -hw], dim=1)
    c, s = torch.cos(boxes[:, 4:5]), torch.sin(boxes[:, 4:5])
    x = local_x * c - local_y * s + boxes[:, 0:1]
    y = local_x * s + local_y * c + boxes[:, 1:2]
    return torch.stack([x, y], dim=-1)


def corner_loss(pred: torch.Tensor, target: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """Sum over the 4 corners of the distance (m) between decoded boxes: [P, 6] x2, [P, 5] -> [P]."""
    from models.anchors import decode_boxes

    d = _corners(decode_boxes(pred, anchors)) - _corners(decode_boxes(target, anchors))
    return torch.sqrt((d * d).sum(dim=-1) + 1e-12).sum(dim=-1)


def detection_loss(
    out: DetectorOutput,
    cls_targets: torch.Tensor,
    reg_targets: torch.Tensor,
    agent_mask: torch.Tensor,
    *,
    anchors: torch.Tensor | None = None,
    box_loss: str = "smooth_l1",
    alpha: float = 0.25,
    gamma: float = 2.0,
    box_weight: float = 1.0,
    normalize: str = "positives",
    count_share: CountShare | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """(total, {"cls", "box", "num_positives"}): sums over present agents / max(1, #positives),
    or / max(1, #present agents) with ``normalize="agents"`` (`DET_LOSS_NORMS`); the count goes
    through ``count_share`` (`CountShare`) first.

    ``anchors`` FloatTensor[H, W, K, 5] (`models.anchors.make_anchors`) is needed for the
    corner loss.
    """
    if box_loss not in BOX_LOSSES:
        raise ValueError(f"box_loss={box_loss!r}; allowed: {BOX_LOSSES}")
    if normalize not in DET_LOSS_NORMS:
        raise ValueError(f"normalize={normalize!r}; allowed: {DET_LOSS_NORMS}")
    present = agent_mask.to(torch.bool)
    mask = present[:, :, None, None, None]
    cls_t = torch.where(mask, cls_targets, torch.full_like(cls_targets, -1))
    positive = cls_t > 0  # [B, A, K, H, W]
    num_pos = positive.sum()
    count = num_pos if normalize == "positives" else present.sum()
    norm = _divisor(count.float(), count_share)
    cls = focal_loss(out.cls_logits, cls_t, alpha=alpha, gamma=gamma).sum() / norm
    b, a, k, h, w = positive.nonzero(as_tuple=True)
    pred = out.box_deltas[b, a, k, :, h, w].float()  # [P, 6]
    tgt = reg_targets[b, a, k, :, h, w].to(pred.dtype)
    if box_loss == "smooth_l1":
        box = box_regression_loss(pred, tgt).sum() / norm
    else:
        if anchors is None:
            raise ValueError("box_loss='corner' needs anchors [H, W, K, 5]")
        box = corner_loss(pred, tgt, anchors.to(pred.device)[h, w, k]).sum() / norm
    total = cls + box_weight * box
    return total, {"cls": cls.detach(), "box": box.detach(), "num_positives": num_pos}


def cell_kl(student: torch.Tensor, teacher: torch.Tensor, temperature: float = 1.0) -> torch.Tensor:
    """KL(σ(teacher / T) || σ(student / T)) x T² of every row ([n, C]: a cell's channel vector),
    summed over the channels: FloatTensor[n]. `kd_loss` is their mean over cells x channels.
    T² keeps the gradient's scale as T grows (Hinton et al. 2015); T = 1 is the paper's."""
    if temperature != 1.0:
        student, teacher = student / temperature, teacher / temperature
    log_s, log_t = F.log_softmax(student, dim=1), F.log_softmax(teacher, dim=1)
    kl = (log_t.exp() * (log_t - log_s)).sum(dim=1)
    return kl if temperature == 1.0 else kl * temperature**2


def car_cells(cls_targets: torch.Tensor) -> torch.Tensor:
    """BoolTensor[B, A, H, W]: the cells holding a positive anchor (a car) of ``cls_targets``."""
    return cls_targets.amax(dim=2) > 0


def cells_on_map(cells: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """BoolTensor[B, A, H, W] pooled to a coarser map: a cell of ``size`` (h, w) is True where
    any fine cell it covers is."""
    pooled = F.adaptive_max_pool2d(cells.float().flatten(0, 1)[:, None], size)
    return pooled.reshape(*cells.shape[:2], *size) > 0


def kd_loss(
    student_feats: dict[str, torch.Tensor],
    teacher_feats: dict[str, torch.Tensor],
    layers: tuple[str, ...] = DEFAULT_KD_LAYERS,
    agent_mask: torch.Tensor | None = None,
    car_cells: torch.Tensor | None = None,
    car_weight: float = 1.0,
    temperature: float = 1.0,
    count_share: CountShare | None = None,
) -> torch.Tensor:
    """Σ over ``layers`` of the per-cell KL divergence between channel softmaxes.

    For each layer ([B, A, C, h, w] maps) and each present agent's cell n: KL(σ(T_n) || σ(S_n))
    as ``torch.nn.KLDivLoss(reduction="mean")(log σ(S), σ(T))`` in the reference code: the mean
    over every element (cells x channels) of all present agents (the reference's runs over the
    padding slots too). The paper's λ_kd = 1e5 is set against a detection loss summed per agent
    (`detection_loss(..., normalize="agents")`); against one divided by the positive anchors it
    is thousands of times stronger. The teacher is detached. Multiply by λ_kd yourself.

    ``car_cells`` BoolTensor[B, A, H, W] (at the finest map's resolution or finer) with
    ``car_weight`` != 1: a weighted mean instead, car cells (any covered fine cell, max-pooled to
    each map) weighing ``car_weight`` and the others 1 (not the paper's loss).

    ``temperature`` T != 1: both maps divided by T before the softmaxes and the KL multiplied by
    T² (`cell_kl`; not the paper's loss). As T grows this tends to the mean over cells x
    channels of half the squared distance between the channel-centred maps, divided by C.

    ``count_share`` (`CountShare`): each mean's count of elements (or weight) goes through it.
    """
    total = None
    for name in layers:
        if name not in student_feats or name not in teacher_feats:
            raise ValueError(f"KD layer {name!r} missing; available: {sorted(student_feats)}")
        s, t = student_feats[name], teacher_feats[name].detach()
        weighted = car_cells is not None and car_weight != 1.0
        if weighted:
            cars = cells_on_map(car_cells, tuple(s.shape[-2:])).float()
        if agent_mask is not None:
            m = agent_mask.to(torch.bool)
            s, t = s[m], t[m]
            cars = cars[m] if weighted else None
        else:
            s, t = s.flatten(0, 1), t.flatten(0, 1)
            cars = cars.flatten(0, 1) if weighted else None
        c = s.shape[1]
        s = s.permute(0, 2, 3, 1).reshape(-1, c).float()
        t = t.permute(0, 2, 3, 1).reshape(-1, c).float()
        per_cell = cell_kl(s, t, temperature)
        if weighted:
            w = 1.0 + (car_weight - 1.0) * cars.reshape(-1)
            term = (w * per_cell).sum() / _divisor(w.sum() * c, count_share)
        else:
            term = per_cell.sum() / _element_count(s.numel(), count_share, per_cell.device)
        total = term if total is None else total + term
    if total is None:
        raise ValueError("kd_loss needs at least one layer")
    return total
