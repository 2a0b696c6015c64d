import math

import pytest
import torch

from models.losses import corner_loss, detection_loss, focal_loss, kd_loss
from models.outputs import DetectorOutput


def test_focal_loss_matches_hand_computation():
    logits = torch.tensor([0.5, -1.0, 3.0])
    targets = torch.tensor([1.0, 0.0, -1.0])
    loss = focal_loss(logits, targets, alpha=0.25, gamma=2.0)
    p = 1 / (1 + math.exp(-0.5))
    pos = 0.25 * (1 - p) ** 2 * -math.log(p)  # 0.0168934
    q = 1 / (1 + math.exp(1.0))
    neg = 0.75 * q**2 * -math.log(1 - q)  # 0.0169935
    assert loss.tolist() == pytest.approx([pos, neg, 0.0], rel=1e-5)
    assert pos == pytest.approx(0.016893, abs=1e-6) and neg == pytest.approx(0.016994, abs=1e-6)


def _output(b=1, a=2, k=2, h=3, w=3, seed=0) -> DetectorOutput:
    g = torch.Generator().manual_seed(seed)
    return DetectorOutput(
        cls_logits=torch.randn(b, a, k, h, w, generator=g),
        box_deltas=torch.randn(b, a, k, 6, h, w, generator=g),
    )


def test_detection_loss_ignores_absent_agents_and_normalises_by_positives():
    out = _output()
    cls_t = torch.zeros(1, 2, 2, 3, 3)
    cls_t[0, 0, 1, 2, 0] = 1
    reg_t = torch.zeros(1, 2, 2, 6, 3, 3)
    mask = torch.tensor([[True, False]])
    total, parts = detection_loss(out, cls_t, reg_t, mask)
    expected_cls = focal_loss(out.cls_logits[0, 0], cls_t[0, 0]).sum()
    pred = out.box_deltas[0, 0, 1, :, 2, 0]
    beta = 1 / 9
    expected_box = torch.where(pred.abs() < beta, 0.5 * pred**2 / beta, pred.abs() - 0.5 * beta)
    assert parts["num_positives"] == 1
    assert parts["cls"].item() == pytest.approx(expected_cls.item(), rel=1e-5)
    assert parts["box"].item() == pytest.approx(expected_box.sum().item(), rel=1e-5)
    assert total.item() == pytest.approx((expected_cls + expected_box.sum()).item(), rel=1e-5)
    # a positive marked on the absent agent changes nothing
    cls_t[0, 1, 0, 0, 0] = 1
    total2, parts2 = detection_loss(out, cls_t, reg_t, mask)
    assert parts2["num_positives"] == 1 and total2.item() == pytest.approx(total.item())


def test_corner_loss_zero_on_target_and_positive_elsewhere():
    anchors = torch.tensor([[0.0, 0.0, 2.0, 4.0, 0.0], [3.0, 1.0, 3.0, 12.0, 1.0]])
    target = torch.tensor([[0.1, -0.2, 0.05, 0.1, 0.0, 1.0], [0.0, 0.1, 0.0, 0.0, 0.6, 0.8]])
    assert corner_loss(target, target, anchors).abs().max() < 1e-5
    shifted = target.clone()
    shifted[:, 0] += 0.5  # x moves by 0.5 * anchor w: every corner moves by that much
    loss = corner_loss(shifted, target, anchors)
    assert loss.tolist() == pytest.approx([4 * 0.5 * 2.0, 4 * 0.5 * 3.0], rel=1e-4)
    out = _output(k=1, h=1, w=2)
    cls_t = torch.tensor([1.0, 0.0]).view(1, 1, 1, 1, 2).expand(1, 2, 1, 1, 2).clone()
    _, parts = detection_loss(
        out, cls_t, torch.zeros(1, 2, 1, 6, 1, 2), torch.ones(1, 2, dtype=torch.bool),
        anchors=torch.tensor([[[[0.0, 0, 2, 4, 0]], [[1.0, 0, 2, 4, 0]]]]), box_loss="corner",
    )  # fmt: skip
    assert parts["box"] > 0 and parts["num_positives"] == 2


def _reference_kl_mean(log_student: torch.Tensor, teacher: torch.Tensor) -> torch.Tensor:
    """The reference code's ``KLDivLoss(reduction="mean")``: the sum over every element divided
    by their count. Spelled out, since torch warns that its "mean" is to become "batchmean"
    (divided by the rows only), which would change this reference, not the paper's loss."""
    return torch.nn.functional.kl_div(log_student, teacher, reduction="sum") / teacher.numel()


def test_kd_loss_zero_when_equal_grows_with_difference_and_skips_absent():
    g = torch.Generator().manual_seed(0)
    teacher = {
        "H": torch.randn(2, 3, 8, 4, 4, generator=g),
        "M1": torch.randn(2, 3, 4, 8, 8, generator=g),
    }
    mask = torch.tensor([[True, True, False], [True, False, False]])
    assert kd_loss(teacher, teacher, ("H", "M1"), mask).item() == pytest.approx(0.0, abs=1e-7)
    noise = {k: torch.randn(v.shape, generator=g) for k, v in teacher.items()}
    small = {k: v + 0.1 * noise[k] for k, v in teacher.items()}
    large = {k: v + 1.0 * noise[k] for k, v in teacher.items()}
    l_small, l_large = (
        kd_loss(small, teacher, ("H", "M1"), mask),
        kd_loss(large, teacher, ("H", "M1"), mask),
    )
    assert 0 < l_small < l_large
    # absent agents' maps do not count
    garbage = {k: v.clone() for k, v in teacher.items()}
    garbage["H"][0, 2] += 100.0
    assert kd_loss(garbage, teacher, ("H",), mask).item() == pytest.approx(0.0, abs=1e-7)
    # the reference's KLDivLoss(mean) value: mean over every element of present cells
    s = small["H"][mask].permute(0, 2, 3, 1).reshape(-1, 8)
    t = teacher["H"][mask].permute(0, 2, 3, 1).reshape(-1, 8)
    ref = _reference_kl_mean(torch.log_softmax(s, 1), torch.softmax(t, 1))
    assert kd_loss(small, teacher, ("H",), mask).item() == pytest.approx(ref.item(), rel=1e-5)
    with pytest.raises(ValueError, match="M4"):
        kd_loss(small, teacher, ("M4",), mask)


def test_kd_car_weight_one_is_the_papers_mean_and_a_large_one_is_the_car_cells_mean():
    g = torch.Generator().manual_seed(2)
    teacher = {"H": torch.randn(1, 2, 6, 4, 4, generator=g)}
    student = {"H": torch.randn(1, 2, 6, 4, 4, generator=g)}
    mask = torch.tensor([[True, False]])
    cars = torch.zeros(1, 2, 8, 8, dtype=torch.bool)  # finer than H: max-pooled onto it
    cars[0, 0, 2, 5] = True  # H cell (1, 2) of the present agent
    cars[0, 1] = True  # the absent agent's cells count for nothing
    plain = kd_loss(student, teacher, ("H",), mask)
    assert kd_loss(student, teacher, ("H",), mask, cars, 1.0) == plain
    assert kd_loss(student, teacher, ("H",), mask, torch.zeros_like(cars), 20.0) == pytest.approx(
        float(plain), rel=1e-6
    )
    s, t = student["H"][0, 0, :, 1, 2], teacher["H"][0, 0, :, 1, 2]
    one_cell = (torch.softmax(t, 0) * (torch.log_softmax(t, 0) - torch.log_softmax(s, 0))).sum()
    heavy = kd_loss(student, teacher, ("H",), mask, cars, 1e6)
    assert float(heavy) == pytest.approx(float(one_cell) / 6, rel=1e-4)
    # in between: the weighted mean of the car cell's and the other 15 cells' KL
    rest = (float(plain) * 16 * 6 - float(one_cell)) / 6
    expected = (20 * float(one_cell) / 6 + rest) / (20 + 15)
    assert float(kd_loss(student, teacher, ("H",), mask, cars, 20.0)) == pytest.approx(
        expected, rel=1e-5
    )


def test_kd_temperature_one_is_the_papers_loss_and_others_are_hintons_scaled_kl():
    """T = 1 is the paper's KL; T = 2 is KL(σ(t/2) || σ(s/2)) x 4; a large T tends to half the
    squared distance of the channel-centred maps, averaged over cells x channels and / C."""
    g = torch.Generator().manual_seed(5)
    teacher = {"H": 3 * torch.randn(1, 2, 6, 4, 4, generator=g)}
    student = {"H": 3 * torch.randn(1, 2, 6, 4, 4, generator=g)}
    mask = torch.tensor([[True, False]])
    assert kd_loss(student, teacher, ("H",), mask, temperature=1.0) == kd_loss(
        student, teacher, ("H",), mask
    )
    s = student["H"][mask].permute(0, 2, 3, 1).reshape(-1, 6)
    t = teacher["H"][mask].permute(0, 2, 3, 1).reshape(-1, 6)
    ref = _reference_kl_mean(torch.log_softmax(s / 2, 1), torch.softmax(t / 2, 1))
    got = kd_loss(student, teacher, ("H",), mask, temperature=2.0)
    assert float(got) == pytest.approx(4 * float(ref), rel=1e-5)
    assert float(got) != pytest.approx(float(kd_loss(student, teacher, ("H",), mask)), rel=0.01)
    d = t - s
    centred = d - d.mean(dim=1, keepdim=True)
    limit = 0.5 * (centred**2).mean() / 6
    far = kd_loss(student, teacher, ("H",), mask, temperature=1e3)
    assert float(far) == pytest.approx(float(limit), rel=1e-2)


def test_detection_loss_per_agent_is_the_sum_over_present_agents_divided_by_their_number():
    """The reference divides the summed detection loss by the agents, which the paper's
    lambda_kd 1e5 is set against; "positives" divides by the positive anchors instead."""
    out = _output(b=2, a=3)
    cls_t = torch.zeros(2, 3, 2, 3, 3)
    cls_t[0, 0, 1, 2, 0] = cls_t[0, 1, 0, 1, 1] = cls_t[0, 1, 0, 0, 0] = cls_t[1, 0, 0, 0, 0] = 1
    cls_t[1, 2, 1, 1, 1] = 1  # on an absent agent: left out of both
    reg_t = torch.zeros(2, 3, 2, 6, 3, 3)
    mask = torch.tensor([[True, True, False], [True, False, False]])
    by_pos, p_parts = detection_loss(out, cls_t, reg_t, mask)
    by_agent, a_parts = detection_loss(out, cls_t, reg_t, mask, normalize="agents")
    assert p_parts["num_positives"] == a_parts["num_positives"] == 4
    assert by_agent.item() == pytest.approx(by_pos.item() * 4 / 3, rel=1e-6)  # 4 pos., 3 agents
    summed = focal_loss(out.cls_logits, cls_t)[mask].sum()
    assert a_parts["cls"].item() == pytest.approx(summed.item() / 3, rel=1e-6)
    with pytest.raises(
        ValueError, match=r"normalize='anchors'; allowed: \('agents', 'positives'\)"
    ):
        detection_loss(out, cls_t, reg_t, mask, normalize="anchors")


def test_detection_loss_without_positives_is_the_summed_focal_loss_not_nan():
    """A frame without a car is common: the normaliser is max(1, #positives)."""
    out = _output()
    cls_t = torch.zeros(1, 2, 2, 3, 3)
    total, parts = detection_loss(
        out, cls_t, torch.zeros(1, 2, 2, 6, 3, 3), torch.ones(1, 2, dtype=torch.bool)
    )
    assert parts["num_positives"] == 0 and parts["box"] == 0
    assert total.item() == pytest.approx(focal_loss(out.cls_logits, cls_t).sum().item(), rel=1e-6)


def test_detection_loss_box_weight_scales_only_the_box_term():
    out = _output()
    cls_t = torch.zeros(1, 2, 2, 3, 3)
    cls_t[0, 1, 0, 1, 2] = 1
    reg_t = torch.zeros(1, 2, 2, 6, 3, 3)
    mask = torch.ones(1, 2, dtype=torch.bool)
    total, parts = detection_loss(out, cls_t, reg_t, mask, box_weight=2.5)
    assert parts["box"] > 0
    assert total.item() == pytest.approx((parts["cls"] + 2.5 * parts["box"]).item(), rel=1e-6)


def test_kd_loss_sums_its_layers_and_sends_no_gradient_to_the_teacher():
    g = torch.Generator().manual_seed(1)
    student = {
        k: torch.randn(1, 2, 4, s, s, generator=g, requires_grad=True)
        for k, s in [("H", 4), ("M1", 8)]
    }
    teacher = {k: torch.randn(v.shape, generator=g, requires_grad=True) for k, v in student.items()}
    mask = torch.tensor([[True, True]])
    both = kd_loss(student, teacher, ("H", "M1"), mask)
    parts = [kd_loss(student, teacher, (k,), mask).item() for k in ("H", "M1")]
    assert both.item() == pytest.approx(sum(parts), rel=1e-6)
    both.backward()
    assert all(v.grad is None for v in teacher.values())  # the teacher is frozen
    assert all(v.grad.abs().sum() > 0 for v in student.values())


def test_focal_loss_of_bfloat16_logits_is_computed_in_float32():
    """Under bf16 autocast the head's logits are bfloat16; the log terms are not."""
    logits = torch.tensor([0.5, -1.0, 6.0, -7.0]).to(torch.bfloat16)
    targets = torch.tensor([1.0, 0.0, 0.0, 1.0])
    loss = focal_loss(logits, targets)
    assert loss.dtype == torch.float32
    torch.testing.assert_close(loss, focal_loss(logits.float(), targets), rtol=0, atol=0)


def test_corner_loss_has_a_finite_gradient_where_the_box_is_exact():
    anchors = torch.tensor([[0.0, 0.0, 2.0, 4.0, 0.0]])
    target = torch.tensor([[0.1, -0.2, 0.05, 0.1, 0.0, 1.0]])
    pred = target.clone().requires_grad_(True)
    corner_loss(pred, target, anchors).sum().backward()
    assert torch.isfinite(pred.grad).all()
