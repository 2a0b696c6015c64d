"""Training: a killed run resumes to the same weights, checkpoints refuse another config."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from bench_fixtures import FakeReader

from benchmark.cache import anchors_khw5, build_cache
from benchmark.configs import SMOKE, BenchConfig
from benchmark.data import FrameDataset, collate_frames
from benchmark.inference import predict, score
from benchmark.plan import JobFactory
from benchmark.train import (
    DistInfo,
    average_state_dicts,
    build_network,
    checkpoint_path,
    compute_loss,
    dense_box_targets,
    deterministic_algorithms,
    epoch_snapshot_path,
    head_anchors,
    is_finished,
    kd_weight,
    kept_epochs,
    load_checkpoint,
    load_trained,
    train_job,
)
from models.losses import kd_loss

TWO_EPOCHS = dataclasses.replace(
    SMOKE, train=dataclasses.replace(SMOKE.train, epochs=2, steps_per_epoch=2, milestones=(1,))
)


def _train_set(tmp: Path, config: BenchConfig) -> FrameDataset:
    cache = build_cache(FakeReader(frames=2), "fake", config, tmp / "cache", progress=False)
    return FrameDataset(cache, "train", config.grid, anchors_khw5(config), max_frames=4)


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=False)["model"]


def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    job = JobFactory(TWO_EPOCHS, "fake").plain("lower-bound")
    full = train_job(job, TWO_EPOCHS, data, tmp_path / "a", seed=3, progress=False)
    assert full.epochs == 2 and len(full.epoch_losses) == 2

    killed = train_job(
        job, TWO_EPOCHS, data, tmp_path / "b", seed=3, progress=False, stop_after_epochs=1
    )
    assert killed.epochs == 1
    assert load_checkpoint(killed.checkpoint, TWO_EPOCHS, job)["epoch"] == 1
    with pytest.raises(ValueError, match="--resume"):
        train_job(job, TWO_EPOCHS, data, tmp_path / "b", seed=3, progress=False)
    resumed = train_job(job, TWO_EPOCHS, data, tmp_path / "b", seed=3, resume=True, progress=False)
    assert resumed.epochs == 2
    assert resumed.epoch_losses == full.epoch_losses
    # the log line counts the whole training, not only the resumed part (it printed the part)
    assert resumed.resumed_from == 1 and full.resumed_from == 0
    assert resumed.recorded_seconds > resumed.seconds
    line = resumed.describe()
    assert line.startswith(f"trained in {resumed.recorded_seconds:.0f} s (")
    assert "in this run, resumed after epoch 1)" in line
    assert full.describe() == f"trained in {full.seconds:.0f} s"
    a, b = _weights(full.checkpoint), _weights(resumed.checkpoint)
    assert a.keys() == b.keys()
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)
    # a finished checkpoint is reused, not retrained
    again = train_job(job, TWO_EPOCHS, data, tmp_path / "b", seed=3, progress=False)
    assert again.reused and again.describe() == "reused"


def test_same_seed_same_scores_other_seed_other_weights(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    one = train_job(job, SMOKE, data, tmp_path / "one", seed=0, progress=False)
    two = train_job(job, SMOKE, data, tmp_path / "two", seed=0, progress=False)
    other = train_job(job, SMOKE, data, tmp_path / "other", seed=1, progress=False)
    assert one.epoch_losses == two.epoch_losses != other.epoch_losses
    cache = data.cache
    test = FrameDataset(cache, "test", SMOKE.grid, anchors_khw5(SMOKE), max_frames=3)
    runs = []
    for d in ("one", "two"):
        model = load_trained(tmp_path / d, SMOKE, job)
        preds = predict(model, test, job.input_grid, 0.0, 0.5, progress=False)
        runs.append(score(preds, test, (0.5, 0.7), False, 0.5).ap)
        assert sum(len(b) for p in preds for b in p.boxes) > 0
    assert runs[0] == runs[1]


def test_a_resumed_distillation_draws_the_uninterrupted_random_stream(tmp_path: Path) -> None:
    """Building the frozen teacher draws from torch's stream; the resume restored the saved
    state before that, so the resumed student drew other numbers than the uninterrupted one
    (no built-in method draws while training, but a plugin's dropout would; session 57)."""
    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    jobs = JobFactory(TWO_EPOCHS, "fake")
    teacher, student = jobs.teacher(), jobs.plain("disconet")
    for run in ("full", "killed"):
        train_job(teacher, TWO_EPOCHS, data, tmp_path / run, seed=3, progress=False)
    full = train_job(student, TWO_EPOCHS, data, tmp_path / "full", seed=3, progress=False)
    train_job(
        student, TWO_EPOCHS, data, tmp_path / "killed", seed=3, progress=False, stop_after_epochs=1
    )
    resumed = train_job(
        student, TWO_EPOCHS, data, tmp_path / "killed", seed=3, resume=True, progress=False
    )
    a = torch.load(full.checkpoint, map_location="cpu", weights_only=False)
    b = torch.load(resumed.checkpoint, map_location="cpu", weights_only=False)
    assert torch.equal(a["torch_rng"], b["torch_rng"])
    assert a["epoch_losses"] == b["epoch_losses"]


def test_weights_of_another_architecture_are_named_not_a_traceback(tmp_path: Path) -> None:
    """A plugin edited under the same name (a 1x1 gate made 3x3) keeps the config fingerprint:
    its old checkpoint met the new network in load_state_dict's multi-line RuntimeError."""
    torch.set_num_threads(1)
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    trained = train_job(job, SMOKE, data, tmp_path, seed=0, progress=False)
    ckpt = torch.load(trained.checkpoint, map_location="cpu", weights_only=False)
    name = next(k for k, v in ckpt["model"].items() if v.dim() == 4)
    out_ch, in_ch, k, _ = ckpt["model"][name].shape
    ckpt["model"][name] = torch.zeros(out_ch, in_ch, k + 2, k + 2)  # a wider kernel
    torch.save(ckpt, trained.checkpoint)
    with pytest.raises(ValueError) as info:
        load_trained(tmp_path, SMOKE, job)
    message = str(info.value)
    assert message.startswith(f"checkpoint {trained.checkpoint} holds weights of another")
    assert name in message and "use another --out or delete it" in message
    assert "\n" not in message


def test_a_long_mismatch_is_cut_at_a_space() -> None:
    """The detail was cut at 160 characters mid-token ("torch.Size([16, 32); use another
    --out"), which read as a typo in the shapes (a plugin audit)."""
    from benchmark.train import load_weights

    line = "size mismatch for gate.weight: copying a param with shape torch.Size([16, 32, 3, 3]) "

    class Mismatched(torch.nn.Module):
        def load_state_dict(self, state, strict=True):
            raise RuntimeError("Error(s) in loading state_dict:\n\t" + line * 3)

    with pytest.raises(ValueError) as info:
        load_weights(Mismatched(), {}, Path("x.pt"))
    detail = str(info.value).split(" builds now (", 1)[1].rsplit("); use another", 1)[0]
    assert detail.endswith(" ...") and len(detail) <= 164
    kept = detail.removesuffix(" ...")
    assert (line * 3).startswith(kept + " ")  # whole words only


def test_loader_workers_train_the_same_weights(tmp_path: Path) -> None:
    """`train.num_workers` (4 in `paper`) moves batch assembly into other processes; the
    sampler still orders the frames, so the weights are those of loading in the trainer."""
    torch.set_num_threads(1)
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    workers = dataclasses.replace(SMOKE, train=dataclasses.replace(SMOKE.train, num_workers=2))
    one = train_job(job, SMOKE, data, tmp_path / "in-process", seed=0, progress=False)
    two = train_job(job, workers, data, tmp_path / "workers", seed=0, progress=False)
    assert one.epoch_losses == two.epoch_losses
    a, b = _weights(one.checkpoint), _weights(two.checkpoint)
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)


def test_training_runs_torchs_deterministic_kernels_and_gives_the_setting_back(
    tmp_path: Path,
) -> None:
    """DiscoNet trained on 2 threads diverged from its own rerun (session 48): the backward of a
    repeated index added its terms in parallel, in a different order each run."""
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")

    def setting() -> tuple[bool, bool]:
        return (
            torch.are_deterministic_algorithms_enabled(),
            torch.utils.deterministic.fill_uninitialized_memory,
        )

    before = setting()
    assert before == (False, True)  # torch's defaults
    inside: list[tuple[bool, bool]] = []
    train_job(
        job,
        SMOKE,
        data,
        tmp_path / "a",
        progress=False,
        on_epoch_end=lambda *_: inside.append(setting()),
    )
    # the deterministic kernels, without torch's NaN fill of new tensors (15-20 % a step)
    assert inside == [(True, False)] * SMOKE.train.epochs
    assert setting() == before  # the caller's setting, back


def test_a_gpu_training_keeps_torchs_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    """CUDA's grid_sample backward has no deterministic kernel: the mode would only slow it."""
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    with deterministic_algorithms():
        assert not torch.are_deterministic_algorithms_enabled()
        assert torch.utils.deterministic.fill_uninitialized_memory


def test_a_repeated_index_backward_repeats_on_two_threads_under_the_deterministic_kernels() -> None:
    """What the collaboration modules do (agent i's map read once per partner): bit for bit."""
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        gen = torch.Generator().manual_seed(0)
        maps = torch.randn(8, 64, 32, 32, generator=gen, requires_grad=True)
        rows = torch.randint(0, 8, (40,), generator=gen)  # big enough for the parallel kernel
        upstream = torch.randn(40, 64, 32, 32, generator=gen)

        def grad() -> torch.Tensor:
            maps.grad = None
            (maps[rows] * upstream).sum().backward()
            return maps.grad.clone()

        with deterministic_algorithms():
            first = grad()
            assert all(torch.equal(first, grad()) for _ in range(10))
    finally:
        torch.set_num_threads(threads)


def test_checkpoint_from_another_seed_is_refused(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    train_job(job, SMOKE, data, tmp_path, seed=0, progress=False)
    with pytest.raises(ValueError, match="trained with seed 0, not 1"):
        train_job(job, SMOKE, data, tmp_path, seed=1, progress=False)
    assert train_job(job, SMOKE, data, tmp_path, seed=0, progress=False).reused


def test_checkpoint_from_another_config_is_refused(tmp_path: Path) -> None:
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    train_job(job, SMOKE, data, tmp_path, progress=False)
    other = dataclasses.replace(
        SMOKE, name="other", train=dataclasses.replace(SMOKE.train, lr=5e-4)
    )
    with pytest.raises(ValueError, match="trained with config 'smoke'"):
        train_job(
            JobFactory(other, "fake").plain("lower-bound"), other, data, tmp_path, progress=False
        )
    with pytest.raises(ValueError, match="another dataset"):
        load_trained(tmp_path, SMOKE, JobFactory(SMOKE, "other-data").plain("lower-bound"))
    checkpoint_path(tmp_path, "broken").write_bytes(b"not a checkpoint")
    broken = dataclasses.replace(job, run_name="broken")
    with pytest.raises(ValueError, match="unreadable"):
        load_checkpoint(checkpoint_path(tmp_path, "broken"), SMOKE, broken)


def test_kd_settings_invalidate_only_the_distilled_networks(tmp_path: Path) -> None:
    """lambda_kd / kd_layers do not enter a network trained without KD: its checkpoint stays
    valid when they change; a distilled network's does not."""
    data = _train_set(tmp_path, SMOKE)
    jobs = JobFactory(SMOKE, "fake")
    train_job(jobs.teacher(), SMOKE, data, tmp_path, progress=False)
    train_job(jobs.plain("disconet"), SMOKE, data, tmp_path, progress=False)
    other = dataclasses.replace(SMOKE, train=dataclasses.replace(SMOKE.train, lambda_kd=10.0))
    assert other.fingerprint(kd=False) == SMOKE.fingerprint(kd=False)
    assert other.fingerprint() != SMOKE.fingerprint()
    reused = train_job(JobFactory(other, "fake").teacher(), other, data, tmp_path, progress=False)
    assert reused.reused
    with pytest.raises(ValueError, match="trained with other settings of config 'smoke'"):
        train_job(
            JobFactory(other, "fake").plain("disconet"), other, data, tmp_path, progress=False
        )


def test_distillation_trains_student_from_the_frozen_teacher(tmp_path: Path) -> None:
    data = _train_set(tmp_path, SMOKE)
    jobs = JobFactory(SMOKE, "fake")
    student = jobs.plain("disconet")
    assert student.teacher is not None and student.teacher.run_name == "upper-bound"
    assert student.kd_layers == SMOKE.train.kd_layers
    with pytest.raises(ValueError, match="not trained yet"):
        train_job(student, SMOKE, data, tmp_path, progress=False)
    teacher = train_job(student.teacher, SMOKE, data, tmp_path, progress=False)
    before = {k: v.clone() for k, v in _weights(teacher.checkpoint).items()}
    result = train_job(student, SMOKE, data, tmp_path, progress=False)
    # the KD term (lambda 1e5) dominates the student's loss; the teacher stays untouched
    assert (
        result.epoch_losses[0]
        > 10 * train_job(student.teacher, SMOKE, data, tmp_path, progress=False).epoch_losses[0]
    )
    after = _weights(teacher.checkpoint)
    for name in before:
        torch.testing.assert_close(before[name], after[name], rtol=0, atol=0)


def test_kd_weight_ramps_linearly_over_the_warmup_then_stays() -> None:
    assert kd_weight(10.0, 0, epoch=0, step=0, steps=60) == 10.0
    ramp = [kd_weight(10.0, 3, epoch=e, step=s, steps=60) for e in range(12) for s in range(60)]
    assert ramp[0] == pytest.approx(10.0 / 180) and ramp[89] == pytest.approx(5.0)
    assert ramp[179] == 10.0 and set(ramp[179:]) == {10.0}
    assert all(a < b for a, b in zip(ramp[:179], ramp[1:180], strict=True))


def test_kd_warmup_lowers_the_first_epochs_kd_and_enters_only_distilled_fingerprints(
    tmp_path: Path,
) -> None:
    """`train.kd_warmup_epochs` reaches the loss (the smoke config's lambda_kd 1e5 dominates its
    first epoch without it) and, like lambda_kd, leaves the networks without KD valid."""
    data = _train_set(tmp_path, SMOKE)
    warm = dataclasses.replace(SMOKE, train=dataclasses.replace(SMOKE.train, kd_warmup_epochs=1000))
    assert warm.fingerprint(kd=False) == SMOKE.fingerprint(kd=False)
    assert warm.fingerprint() != SMOKE.fingerprint()
    jobs = JobFactory(SMOKE, "fake")
    teacher = train_job(jobs.teacher(), SMOKE, data, tmp_path / "plain", progress=False)
    plain = train_job(jobs.plain("disconet"), SMOKE, data, tmp_path / "plain", progress=False)
    (tmp_path / "warm" / "checkpoints").mkdir(parents=True)
    checkpoint_path(tmp_path / "warm", "upper-bound").write_bytes(teacher.checkpoint.read_bytes())
    warm_jobs = JobFactory(warm, "fake")
    assert train_job(warm_jobs.teacher(), warm, data, tmp_path / "warm", progress=False).reused
    ramped = train_job(warm_jobs.plain("disconet"), warm, data, tmp_path / "warm", progress=False)
    assert ramped.epoch_losses[0] < plain.epoch_losses[0] / 10


def _untrained_student_and_teacher_outputs(tmp_path: Path):
    """(batch, DiscoNet's output, the teacher's output) of two fake frames, untrained (seed 0):
    what the KD-term tests compare."""
    cache = build_cache(FakeReader(frames=2), "fake", SMOKE, tmp_path / "cache", progress=False)
    data = FrameDataset(cache, "train", SMOKE.grid, anchors_khw5(SMOKE), max_frames=2)
    batch = collate_frames([data[0], data[1]])
    jobs = JobFactory(SMOKE, "fake")
    torch.manual_seed(0)
    student, teacher = build_network(jobs.plain("disconet")), build_network(jobs.teacher())
    args = (batch.agent_mask, batch.lidar_i_SE3_lidar_j)
    with torch.no_grad():
        return batch, student(batch.bev, *args), teacher(batch.teacher_bev, *args)


def test_kd_temperature_reaches_the_loss_and_enters_only_distilled_fingerprints(
    tmp_path: Path,
) -> None:
    """`train.kd_temperature` reaches the KD term `compute_loss` returns, and, like lambda_kd,
    leaves the teacher's fingerprint (and so its checkpoint) as it was; at 1 no hash moves."""
    hot = dataclasses.replace(SMOKE, train=dataclasses.replace(SMOKE.train, kd_temperature=4.0))
    one = dataclasses.replace(SMOKE, train=dataclasses.replace(SMOKE.train, kd_temperature=1.0))
    assert one.fingerprint() == SMOKE.fingerprint()
    assert hot.fingerprint(kd=False) == SMOKE.fingerprint(kd=False)
    assert hot.fingerprint() != SMOKE.fingerprint()
    batch, out, t_out = _untrained_student_and_teacher_outputs(tmp_path)
    kd = compute_loss(out, batch, t_out, ("H", "M1"), 1.0, kd_temperature=4.0)[1]["kd"]
    expected = kd_loss(out.features, t_out.features, ("H", "M1"), batch.agent_mask, temperature=4.0)
    assert kd == pytest.approx(float(expected), rel=1e-6)
    plain = compute_loss(out, batch, t_out, ("H", "M1"), 1.0)[1]["kd"]
    assert kd != pytest.approx(plain, rel=1e-3)


def test_dense_box_targets_scatter_the_positives(tmp_path: Path) -> None:
    data = _train_set(tmp_path, SMOKE)
    batch = collate_frames([data[0], data[1]])
    k = batch.cls_targets.shape[2]
    dense = dense_box_targets(batch, k)
    positive = batch.cls_targets > 0
    assert int(positive.sum()) == len(batch.positive_index) > 0
    b, a, kk, h, w = positive.nonzero(as_tuple=True)
    gathered = dense[b, a, kk, :, h, w]
    assert np.isclose(gathered.abs().sum().item(), batch.box_targets.abs().sum().item(), rtol=1e-5)
    assert not batch.cls_targets[~batch.agent_mask].any()


def test_corner_loss_trains_and_box_weight_scales_the_box_term(tmp_path: Path) -> None:
    """`--set train.box_loss=corner` used to stop at the first step ("needs anchors")."""
    data = _train_set(tmp_path, SMOKE)
    corner = dataclasses.replace(SMOKE, train=dataclasses.replace(SMOKE.train, box_loss="corner"))
    job = JobFactory(corner, "fake").plain("lower-bound")
    result = train_job(job, corner, data, tmp_path / "corner", progress=False)
    assert all(np.isfinite(result.epoch_losses))

    batch = collate_frames([data[0], data[1]])
    b, a, flat = batch.positive_index.unbind(1)
    h, w = batch.cls_targets.shape[-2:]
    k, rest = flat // (h * w), flat % (h * w)
    anchors = head_anchors(data)
    # the head's anchor at (row, col, k) is the one the positive's target was encoded against
    torch.testing.assert_close(
        anchors[rest // w, rest % w, k],
        torch.as_tensor(data.anchors_flat[flat], dtype=torch.float32),
    )
    model = build_network(job).eval()
    with torch.no_grad():
        out = model(batch.bev, batch.agent_mask, batch.lidar_i_SE3_lidar_j)
    losses = {
        (loss, weight): compute_loss(out, batch, box_loss=loss, box_weight=weight, anchors=anchors)[
            0
        ]
        for loss in ("smooth_l1", "corner")
        for weight in (0.0, 1.0, 2.0)
    }
    for loss in ("smooth_l1", "corner"):
        box = losses[loss, 1.0] - losses[loss, 0.0]
        assert box > 0
        torch.testing.assert_close(losses[loss, 2.0] - losses[loss, 0.0], 2 * box)
    assert not torch.isclose(losses["smooth_l1", 1.0], losses["corner", 1.0])


def test_bf16_asked_on_a_cpu_without_it_trains_float32_channels_last_and_says_so(
    tmp_path: Path, monkeypatch
) -> None:
    """`cpu` asks for bfloat16 autocast; a CPU without native bf16 trains exactly as float32 in
    channels_last (1.2-1.3x faster there than NCHW; it trained NCHW before session 19), and the
    checkpoint records what was used (it was silent, with 'bfloat16 autocast' in the config's
    description, while training ran in float32)."""
    from benchmark import hardware

    torch.set_num_threads(1)
    asks = dataclasses.replace(
        TWO_EPOCHS, train=dataclasses.replace(TWO_EPOCHS.train, epochs=1, autocast_bf16=True)
    )
    nhwc = dataclasses.replace(
        asks, train=dataclasses.replace(asks.train, autocast_bf16=False, channels_last=True)
    )
    data = _train_set(tmp_path, asks)
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda cpuinfo=None: False)
    runs = {}
    for name, config in (("asks", asks), ("nhwc", nhwc)):
        job = JobFactory(config, "fake").plain("lower-bound")
        runs[name] = train_job(job, config, data, tmp_path / name, seed=1, progress=False)
    assert runs["asks"].precision == "float32, channels_last"
    assert runs["nhwc"].precision == "float32"  # asked for in the config, so in its fingerprint
    assert runs["asks"].epoch_losses == runs["nhwc"].epoch_losses
    a, b = _weights(runs["asks"].checkpoint), _weights(runs["nhwc"].checkpoint)
    for name in a:
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0, msg=name)
    saved = torch.load(runs["asks"].checkpoint, map_location="cpu", weights_only=False)
    assert saved["precision"] == "float32, channels_last" and saved["machine"]
    convs = [w for w in saved["model"].values() if w.dim() == 4 and w.shape[-1] > 1]
    assert convs and all(w.is_contiguous(memory_format=torch.channels_last) for w in convs)
    assert not all(w.is_contiguous() for w in convs)

    # where the CPU has it, the same config trains under autocast and records that
    monkeypatch.setattr(hardware, "cpu_has_bf16", lambda cpuinfo=None: True)
    monkeypatch.setattr(hardware, "cpu_has_amx", lambda cpuinfo=None: True)
    job = JobFactory(asks, "fake").plain("lower-bound")
    bf16 = train_job(job, asks, data, tmp_path / "bf16", seed=1, progress=False)
    assert bf16.precision == "bfloat16 autocast"
    assert bf16.epoch_losses != runs["asks"].epoch_losses
    reused = train_job(job, asks, data, tmp_path / "bf16", seed=1, progress=False)
    assert reused.reused and reused.precision == "bfloat16 autocast"
    assert reused.machine == bf16.machine

    # bfloat16 without AMX (Zen 4): still under autocast, in channels_last, and recorded so
    monkeypatch.setattr(hardware, "cpu_has_amx", lambda cpuinfo=None: False)
    zen4 = train_job(job, asks, data, tmp_path / "zen4", seed=1, progress=False)
    assert zen4.precision == "bfloat16 autocast, channels_last"
    assert zen4.epoch_losses != runs["asks"].epoch_losses  # bfloat16, not the float32 fallback
    saved = torch.load(zen4.checkpoint, map_location="cpu", weights_only=False)
    convs = [w for w in saved["model"].values() if w.dim() == 4 and w.shape[-1] > 1]
    assert all(w.is_contiguous(memory_format=torch.channels_last) for w in convs)


def test_kd_car_weight_moves_the_kd_term_onto_the_cells_of_the_positive_anchors(
    tmp_path: Path,
) -> None:
    batch, out, t_out = _untrained_student_and_teacher_outputs(tmp_path)
    parts = {
        w: compute_loss(out, batch, t_out, ("H", "M1"), 1.0, kd_car_weight=w)[1]["kd"]
        for w in (1.0, 20.0)
    }
    cars = batch.cls_targets.amax(dim=2) > 0
    assert cars.any()
    expected = kd_loss(out.features, t_out.features, ("H", "M1"), batch.agent_mask, cars, 20.0)
    assert parts[20.0] == pytest.approx(float(expected), rel=1e-6)
    assert parts[1.0] == pytest.approx(
        float(kd_loss(out.features, t_out.features, ("H", "M1"), batch.agent_mask)), rel=1e-6
    )
    assert parts[20.0] != pytest.approx(parts[1.0], rel=1e-3)


def test_kept_epochs_change_nothing_and_hold_each_epochs_weights(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    job = JobFactory(TWO_EPOCHS, "fake").plain("lower-bound")
    plain = train_job(job, TWO_EPOCHS, data, tmp_path / "plain", seed=3, progress=False)
    # killed after one epoch and resumed: the resumed epoch keeps its snapshot too
    out = tmp_path / "kept"
    train_job(
        job, TWO_EPOCHS, data, out, seed=3, progress=False, stop_after_epochs=1, keep_epochs=True
    )
    kept = train_job(
        job, TWO_EPOCHS, data, out, seed=3, resume=True, progress=False, keep_epochs=True
    )
    assert kept.epoch_losses == plain.epoch_losses
    assert kept_epochs(out, "lower-bound") == [1, 2]
    assert kept_epochs(tmp_path / "plain", "lower-bound") == []
    last = _weights(kept.checkpoint)
    for name, value in _weights(plain.checkpoint).items():
        torch.testing.assert_close(last[name], value, rtol=0, atol=0, msg=name)
    for name, value in _weights(epoch_snapshot_path(out, "lower-bound", 2)).items():
        torch.testing.assert_close(last[name], value, rtol=0, atol=0, msg=name)
    first = load_trained(out, TWO_EPOCHS, job, epoch=1).state_dict()
    assert any(not torch.equal(first[name], last[name]) for name in last)
    with pytest.raises(ValueError, match="no snapshot of epoch 3.*kept epochs: 1, 2"):
        load_trained(out, TWO_EPOCHS, job, epoch=3)
    with pytest.raises(ValueError, match="train with --keep-epochs"):
        load_trained(tmp_path / "plain", TWO_EPOCHS, job, epoch=1)
    # a snapshot is checked like a checkpoint: another dataset's network is refused
    other = JobFactory(TWO_EPOCHS, "other-data").plain("lower-bound")
    with pytest.raises(ValueError, match="another dataset"):
        load_trained(out, TWO_EPOCHS, other, epoch=1)


def test_weight_average_is_the_mean_of_float_tensors_and_keeps_the_last_step_count() -> None:
    a = {"w": torch.tensor([1.0, 2.0]), "bn.num_batches_tracked": torch.tensor(10)}
    b = {"w": torch.tensor([3.0, 6.0]), "bn.num_batches_tracked": torch.tensor(20)}
    mean = average_state_dicts([a, b])
    torch.testing.assert_close(mean["w"], torch.tensor([2.0, 4.0]))
    assert mean["bn.num_batches_tracked"].item() == 20
    assert average_state_dicts([a])["w"].tolist() == [1.0, 2.0]
    half = {"w": torch.tensor([1.0, 3.0], dtype=torch.bfloat16), "n": torch.tensor(1)}
    assert average_state_dicts([half, half])["w"].dtype == torch.bfloat16
    with pytest.raises(ValueError, match="no snapshots"):
        average_state_dicts([])
    with pytest.raises(ValueError, match="different networks"):
        average_state_dicts([a, {"v": torch.zeros(2)}])


def test_det_loss_norm_reaches_the_loss_a_network_trains_on(tmp_path: Path) -> None:
    """`train.det_loss_norm` divides the detection loss by the present agents instead of the
    positive anchors; `paper` needs it for its lambda_kd 1e5 to mean what the reference's does."""
    data = _train_set(tmp_path, SMOKE)
    batch = collate_frames([data[0], data[1]])
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    model = build_network(job).eval()
    with torch.no_grad():
        out = model(batch.bev, batch.agent_mask, batch.lidar_i_SE3_lidar_j)
    per_pos = compute_loss(out, batch)[0]
    per_agent = compute_loss(out, batch, det_loss_norm="agents")[0]
    positives = int((batch.cls_targets[batch.agent_mask.bool()] > 0).sum())
    agents = int(batch.agent_mask.sum())
    assert positives != agents
    assert per_agent.item() == pytest.approx(per_pos.item() * positives / agents, rel=1e-5)

    losses = {}
    for norm in ("positives", "agents"):
        config = dataclasses.replace(
            SMOKE, train=dataclasses.replace(SMOKE.train, det_loss_norm=norm)
        )
        job = JobFactory(config, "fake").plain("lower-bound")
        losses[norm] = train_job(job, config, data, tmp_path / norm, progress=False).epoch_losses
    assert losses["agents"][0] > losses["positives"][0]


def test_a_batch_that_does_not_split_over_the_processes_is_refused(tmp_path: Path) -> None:
    """4 frames over 3 torchrun processes trained 1 frame a process, 3 a step, silently."""
    data = _train_set(tmp_path, SMOKE)
    job = JobFactory(SMOKE, "fake").plain("lower-bound")
    three = DistInfo(rank=0, world_size=3)
    with pytest.raises(ValueError, match=r"train.batch_frames=2 does not split over 3 processes"):
        train_job(job, SMOKE, data, tmp_path / "ddp3", progress=False, dist_info=three)
    assert not checkpoint_path(tmp_path / "ddp3", job.run_name).exists()


def _lr_after_each_epoch(tmp: Path, config: BenchConfig, data: FrameDataset, **kwargs) -> list:
    """The learning rate each epoch's checkpoint leaves for the next epoch."""
    job = JobFactory(config, "fake").plain("lower-bound")
    path = checkpoint_path(tmp, job.run_name)
    lrs = []

    def read(_epoch: int, _loss: float) -> None:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        lrs.append(ckpt["optimizer"]["param_groups"][0]["lr"])

    train_job(job, config, data, tmp, seed=0, progress=False, on_epoch_end=read, **kwargs)
    return lrs


def test_the_learning_rate_drops_by_gamma_after_each_milestone_epoch_also_on_resume(
    tmp_path: Path,
) -> None:
    """MultiStepLR steps once an epoch: milestone m is the first m epochs at lr, then lr x gamma
    (the default: halved after epochs 50, 100, 150, 200); a resume keeps the schedule."""
    tc = dataclasses.replace(
        SMOKE.train, epochs=3, steps_per_epoch=2, milestones=(2,), lr=1e-3, gamma=0.5
    )
    config = dataclasses.replace(SMOKE, train=tc)
    data = _train_set(tmp_path, config)
    assert _lr_after_each_epoch(tmp_path / "full", config, data) == pytest.approx(
        [1e-3, 5e-4, 5e-4]
    )
    first = _lr_after_each_epoch(tmp_path / "killed", config, data, stop_after_epochs=1)
    rest = _lr_after_each_epoch(tmp_path / "killed", config, data, resume=True)
    assert first + rest == pytest.approx([1e-3, 5e-4, 5e-4])


def test_the_teacher_stays_frozen_in_eval_mode_while_the_student_trains(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """KD's targets come from the teacher as it was trained: its batch-norm layers use their
    running statistics and update nothing, and it has no gradient."""
    import benchmark.train as train_mod

    data = _train_set(tmp_path, SMOKE)
    jobs = JobFactory(SMOKE, "fake")
    teacher_run = train_job(jobs.teacher(), SMOKE, data, tmp_path, progress=False)
    loaded, built, inputs = [], [], {"student": [], "teacher": []}
    load, build = train_mod.load_trained, train_mod.build_network

    def watched(kind: str, network: torch.nn.Module) -> torch.nn.Module:
        network.register_forward_pre_hook(lambda _m, args: inputs[kind].append(args[0]))
        return network

    def load_teacher(*args, **kwargs):
        loaded.append(watched("teacher", load(*args, **kwargs)))
        return loaded[-1]

    def build_student(*args, **kwargs):
        built.append(build(*args, **kwargs))  # the student first, then the teacher's
        return watched("student", built[-1]) if len(built) == 1 else built[-1]

    monkeypatch.setattr(train_mod, "load_trained", load_teacher)
    monkeypatch.setattr(train_mod, "build_network", build_student)
    train_job(jobs.plain("disconet"), SMOKE, data, tmp_path, progress=False)
    [teacher] = loaded
    assert not teacher.training and not any(p.requires_grad for p in teacher.parameters())
    saved = _weights(teacher_run.checkpoint)
    for name, value in teacher.state_dict().items():
        torch.testing.assert_close(value, saved[name], rtol=0, atol=0, msg=name)
    # the teacher reads the holistic grid of the frames the student reads its own scans of
    assert len(inputs["teacher"]) == len(inputs["student"]) > 0
    for own, holistic in zip(inputs["student"], inputs["teacher"], strict=True):
        assert (holistic >= own).all() and holistic.sum() > own.sum()


def test_steps_per_epoch_caps_the_optimiser_steps_and_finished_means_every_epoch(
    tmp_path: Path,
) -> None:
    tc = dataclasses.replace(TWO_EPOCHS.train, steps_per_epoch=1)
    config = dataclasses.replace(TWO_EPOCHS, train=tc)
    data = _train_set(tmp_path, config)  # 4 frames: 2 batches an epoch without the cap
    job = JobFactory(config, "fake").plain("lower-bound")
    train_job(job, config, data, tmp_path, progress=False, stop_after_epochs=1)
    assert not is_finished(tmp_path, config, job)
    result = train_job(job, config, data, tmp_path, progress=False, resume=True)
    assert is_finished(tmp_path, config, job)
    ckpt = torch.load(result.checkpoint, map_location="cpu", weights_only=False)
    assert {float(s["step"]) for s in ckpt["optimizer"]["state"].values()} == {2.0}
    # the checkpoint of another network under this one's name is refused by name
    other = JobFactory(config, "fake").plain("mean")
    with pytest.raises(ValueError, match="holds a different network"):
        load_checkpoint(result.checkpoint, config, other)


def test_predict_feeds_each_network_its_grid_and_keeps_each_frames_edge_weights(
    tmp_path: Path,
) -> None:
    """The upper-bound is scored on the holistic grid it was trained on, the others on their
    own scans; the pictures' edge weights of frame f are frame f's, kept for the first
    `keep_edge_weights` frames only."""
    data = _train_set(tmp_path, SMOKE)
    test = FrameDataset(data.cache, "test", SMOKE.grid, anchors_khw5(SMOKE), max_frames=2)
    jobs = JobFactory(SMOKE, "fake")
    for job in (jobs.teacher(), jobs.plain("disconet")):
        torch.manual_seed(0)
        model = build_network(job)
        seen: list = []
        model.register_forward_hook(lambda _m, args, out, seen=seen: seen.append((args[0], out)))
        preds = predict(model, test, job.input_grid, 0.5, 0.5, progress=False, keep_edge_weights=2)
        test.with_teacher = True
        batch = collate_frames([test[0], test[1]])
        [(bev, out)] = seen  # both frames in one batch
        assert not torch.equal(batch.teacher_bev, batch.bev)
        expected = batch.teacher_bev if job.method == "upper-bound" else batch.bev
        torch.testing.assert_close(bev, expected, rtol=0, atol=0)
        if out.edge_weights is None:
            continue
        for f, p in enumerate(preds):
            n = int(batch.agent_mask[f].sum())
            np.testing.assert_array_equal(p.edge_weights, out.edge_weights[f, :n, :n].numpy())
        first_only = predict(model, test, job.input_grid, 0.5, 0.5, progress=False)
        assert first_only[0].edge_weights is not None and first_only[1].edge_weights is None


def test_the_checkpoint_records_the_code_that_trained_it_and_a_resume_on_other_code(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A network's checkpoint names the commit that trained it, so a later rescoring run can
    say which code its networks came from; a resume on another commit says both."""
    from benchmark import train

    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    job = JobFactory(TWO_EPOCHS, "fake").plain("lower-bound")
    monkeypatch.setattr(train, "source_revision", lambda: "aaaaaaaaaaaa")
    first = train_job(
        job, TWO_EPOCHS, data, tmp_path / "b", seed=3, progress=False, stop_after_epochs=1
    )
    assert first.revision == "aaaaaaaaaaaa"
    saved = torch.load(first.checkpoint, map_location="cpu", weights_only=False)
    assert saved["source_revision"] == "aaaaaaaaaaaa"

    monkeypatch.setattr(train, "source_revision", lambda: "bbbbbbbbbbbb+dirty")
    resumed = train_job(job, TWO_EPOCHS, data, tmp_path / "b", seed=3, resume=True, progress=False)
    assert resumed.revision == "aaaaaaaaaaaa, resumed at bbbbbbbbbbbb+dirty"
    reused = train_job(job, TWO_EPOCHS, data, tmp_path / "b", seed=3, progress=False)
    assert reused.reused and reused.revision == resumed.revision


def test_a_resume_on_the_same_code_or_of_an_older_checkpoint_names_one_revision(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Only a resume on other code names two commits: on the same code it is that commit, from
    a checkpoint written before commits were recorded the resuming code's; a resume outside a
    checkout says so in words, not "None"."""
    from benchmark import train

    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    job = JobFactory(TWO_EPOCHS, "fake").plain("lower-bound")

    def resumed(out: Path, before: str, after: str | None, older: bool = False) -> str | None:
        monkeypatch.setattr(train, "source_revision", lambda: before)
        first = train_job(job, TWO_EPOCHS, data, out, seed=3, progress=False, stop_after_epochs=1)
        if older:  # as written before the checkpoint named its code
            ckpt = torch.load(first.checkpoint, map_location="cpu", weights_only=False)
            del ckpt["source_revision"]
            torch.save(ckpt, first.checkpoint)
        monkeypatch.setattr(train, "source_revision", lambda: after)
        return train_job(job, TWO_EPOCHS, data, out, seed=3, resume=True, progress=False).revision

    a, b = "aaaaaaaaaaaa", "bbbbbbbbbbbb"
    assert resumed(tmp_path / "same", a, a) == a
    assert resumed(tmp_path / "older", a, b, older=True) == b
    assert resumed(tmp_path / "wheel", a, None) == f"{a}, resumed at unknown code"


def test_each_step_trains_with_its_kd_weight_of_the_warmup_also_on_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A warm-up of 2 epochs of 2 steps: step s of epoch e trains with lambda_kd x (2e + s + 1)
    / 4, a quarter at the first step, the whole at the ramp's last; a resume goes on from there."""
    from benchmark import train

    torch.set_num_threads(1)
    tc = dataclasses.replace(TWO_EPOCHS.train, lambda_kd=8.0, kd_warmup_epochs=2)
    config = dataclasses.replace(TWO_EPOCHS, train=tc)
    data = _train_set(tmp_path, config)
    job = JobFactory(config, "fake").plain("lower-bound")
    weights: list[float] = []
    loss = train.compute_loss

    def watched(out, batch, t_out, layers, weight, *args, **kwargs):
        weights.append(weight)
        return loss(out, batch, t_out, layers, weight, *args, **kwargs)

    monkeypatch.setattr(train, "compute_loss", watched)
    train_job(job, config, data, tmp_path, progress=False, stop_after_epochs=1)
    assert weights == [2.0, 4.0]
    train_job(job, config, data, tmp_path, progress=False, resume=True)
    assert weights == [2.0, 4.0, 6.0, 8.0]


def test_each_epoch_draws_its_own_order_of_the_frames(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The frames come in the order the seed and the epoch fix (`DistributedSampler.set_epoch`):
    each epoch its own shuffle, not the first epoch's again."""
    from torch.utils.data import DistributedSampler

    torch.set_num_threads(1)
    config = dataclasses.replace(TWO_EPOCHS, train=dataclasses.replace(TWO_EPOCHS.train, epochs=3))
    data = _train_set(tmp_path, config)
    job = JobFactory(config, "fake").plain("lower-bound")
    seen: list[int] = []
    get = FrameDataset.__getitem__
    monkeypatch.setattr(FrameDataset, "__getitem__", lambda self, i: seen.append(i) or get(self, i))
    train_job(job, config, data, tmp_path, seed=3, progress=False)
    per_epoch = config.train.batch_frames * config.train.steps_per_epoch
    orders = []
    for epoch in range(3):
        sampler = DistributedSampler(data, num_replicas=1, rank=0, shuffle=True, seed=3)
        sampler.set_epoch(epoch)
        orders.append(list(sampler)[:per_epoch])
    assert seen == [i for order in orders for i in order]
    assert len({tuple(order) for order in orders}) > 1


def test_an_epochs_loss_is_the_mean_of_its_steps_losses(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from benchmark import train

    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    job = JobFactory(TWO_EPOCHS, "fake").plain("lower-bound")
    values: list[float] = []
    step = train._train_step

    def watched(*args, **kwargs):
        value, parts = step(*args, **kwargs)
        values.append(value)
        return value, parts

    monkeypatch.setattr(train, "_train_step", watched)
    result = train_job(job, TWO_EPOCHS, data, tmp_path, progress=False)
    assert len(values) == 4 and values[0] != values[1]
    assert result.epoch_losses == pytest.approx([np.mean(values[:2]), np.mean(values[2:])])


@pytest.mark.parametrize("bad", [float("inf"), float("nan")])
def test_a_loss_that_is_not_finite_stops_the_training_by_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, bad: float
) -> None:
    """An infinite loss is as fatal as a NaN one (its gradients make the weights NaN): the
    training stops at that step, naming it, and writes no checkpoint of it."""
    from benchmark import train

    torch.set_num_threads(1)
    data = _train_set(tmp_path, TWO_EPOCHS)
    job = JobFactory(TWO_EPOCHS, "fake").plain("lower-bound")
    loss = train.compute_loss

    def broken(*args, **kwargs):
        value, parts = loss(*args, **kwargs)
        return value * bad, parts

    monkeypatch.setattr(train, "compute_loss", broken)
    with pytest.raises(ValueError, match=f"^lower-bound: loss became {bad} at epoch 1 step 0$"):
        train_job(job, TWO_EPOCHS, data, tmp_path, progress=False)
    assert not checkpoint_path(tmp_path, job.run_name).exists()
