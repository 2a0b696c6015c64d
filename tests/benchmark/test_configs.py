"""`--set` overrides of a bench config: typed values, a new fingerprint, one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.configs import CPU, SMOKE, EvalConfig, get_config, with_overrides

#: `cpu` as every network until session 54 trained it: one positive of the ties of a small car
OLD_TIES = "targets.best_ties_positive=false"
CPU_53 = with_overrides(CPU, [OLD_TIES])


def test_overrides_take_the_field_types() -> None:
    c = with_overrides(
        CPU,
        [
            "train.lambda_kd=1",  # an int literal into a float field
            "train.kd_layers=H,M1",  # a comma list into a tuple field
            "train.milestones=6",  # one value into a tuple field
            "eval.merge_iou=None",
            "train.autocast_bf16=False",
            "data.max_test_frames=50",
        ],
    )
    assert c.train.lambda_kd == 1.0 and isinstance(c.train.lambda_kd, float)
    assert c.train.kd_layers == ("H", "M1") and c.train.milestones == (6,)
    assert c.eval.merge_iou is None and c.train.autocast_bf16 is False
    assert c.data.max_test_frames == 50
    assert c.name == "cpu" and c.description.startswith("overrides: train.lambda_kd=1.0, ")
    # the plain description (its "12 epochs x 150 steps") is what holds otherwise
    assert c.description.endswith("; otherwise " + CPU.description)
    # untouched fields stay, and the base config is not modified
    assert c.train.epochs == CPU.train.epochs and CPU.train.lambda_kd == 1.0
    assert with_overrides(
        SMOKE, ["anchors.shapes_wlyaw=((2.0, 4.0, 0.0),)"]
    ).anchors.shapes_wlyaw == ((2.0, 4.0, 0.0),)


def test_a_string_value_may_be_quoted() -> None:
    """`--set "train.box_loss='corner'"` kept the quotes: a value no loss has, another fingerprint."""
    quoted = get_config("cpu", ["train.box_loss='corner'"])
    assert quoted.train.box_loss == "corner"
    assert get_config("cpu", ['train.box_loss="corner"']).fingerprint() == quoted.fingerprint()
    assert get_config("cpu", ["train.box_loss=corner"]).fingerprint() == quoted.fingerprint()


def test_an_override_changes_the_fingerprint_only_where_it_matters() -> None:
    kd = get_config("cpu", ["train.lambda_kd=10"])
    assert kd.fingerprint() != CPU.fingerprint()
    assert kd.fingerprint(kd=False) == CPU.fingerprint(kd=False)  # networks without KD are kept
    assert get_config("cpu", ["eval.merge_iou=0.3"]).fingerprint() == CPU.fingerprint()
    assert get_config("cpu", []) is CPU


def test_scoring_more_or_fewer_test_frames_keeps_every_network() -> None:
    """`--set data.max_test_frames=None` (score all 1,100 test frames) retrained every network
    of `cpu`: it was hashed as if it changed what they learn (a config audit, session 64). The
    fingerprint holds it at the named config's value, so no earlier hash moves."""
    from benchmark.runner import default_out_dir

    for name, value in (("cpu", "None"), ("cpu", "1100"), ("smoke", "2")):
        plain, variant = get_config(name), get_config(name, [f"data.max_test_frames={value}"])
        assert variant.fingerprint() == plain.fingerprint()
        assert variant.fingerprint(kd=False) == plain.fingerprint(kd=False)
        assert default_out_dir(name, [f"data.max_test_frames={value}"]) == default_out_dir(name)
        assert variant.settings_fingerprint() != plain.settings_fingerprint()  # its own results
    assert CPU.fingerprint() == "65f23503d9022577"  # as before session 64
    assert get_config("cpu", ["data.max_train_frames=800"]).fingerprint() != CPU.fingerprint()


def test_settings_added_later_keep_old_fingerprints_at_their_old_value() -> None:
    """train.box_weight and the model's upsample / head maps came after networks were trained:
    at the value those networks had implicitly the fingerprint is the one they were saved with."""
    before_14 = [OLD_TIES, "model.box_head_maps=1", "train.lambda_kd=10"]
    session_13 = get_config("cpu", before_14)
    assert session_13.fingerprint() == "8ede7259be742fc5"  # runs/full-s0's networks
    same = ["train.box_weight=1.0", "model.upsample=nearest", "model.cls_head_maps=1"]
    assert with_overrides(session_13, same).fingerprint() == session_13.fingerprint()
    for changed in ("train.box_weight=2.0", "model.upsample=bilinear", "model.box_head_maps=2"):
        c = with_overrides(session_13, [changed])
        assert c.fingerprint() != session_13.fingerprint()
        assert c.fingerprint(kd=False) != session_13.fingerprint(kd=False)


def test_the_training_stride_keeps_old_fingerprints_and_folders_when_unset() -> None:
    """data.train_frame_stride came in session 39: unset, every hash is the one networks, caches
    and variants' results folders were saved under; set, it changes the network and the cache."""
    variant = get_config(
        "cpu", [OLD_TIES, "train.float32_steps_per_epoch=150", "train.float32_lambda_kd=1"]
    )
    assert variant.settings_fingerprint()[:8] == "97f2209d"  # runs/curve-s8/disconet-97f2209d
    assert CPU_53.cache_fingerprint() == "50899efa911e4631"
    assert CPU_53.fingerprint() == "336bb947a726e988"
    same = with_overrides(CPU_53, ["data.train_frame_stride=None"])
    assert same.fingerprint() == CPU_53.fingerprint()
    assert same.cache_fingerprint() == CPU_53.cache_fingerprint()
    more = with_overrides(CPU_53, ["data.train_frame_stride=1", "data.max_train_frames=8000"])
    assert more.data.stride("train") == 1 and more.data.stride("val") == 5
    assert more.fingerprint() != CPU_53.fingerprint()
    assert more.cache_fingerprint() != CPU_53.cache_fingerprint()


def test_the_val_stride_changes_only_the_val_frames() -> None:
    """data.val_frame_stride (session 41) picks which val frames are scored: whatever its value,
    a network, its checkpoint and the train / test cache keep their hashes, so the networks
    session 40 trained are scored on all 900 val frames; only the val cache moves."""
    variant = get_config(
        "cpu", [OLD_TIES, "train.float32_steps_per_epoch=150", "train.float32_lambda_kd=1"]
    )
    assert variant.settings_fingerprint()[:8] == "97f2209d"
    every = with_overrides(CPU_53, ["data.val_frame_stride=1"])
    assert (every.data.stride("val"), every.data.stride("train"), every.data.stride("test")) == (
        1,
        5,
        5,
    )
    assert CPU_53.data.stride("val") == 5
    assert every.fingerprint() == CPU_53.fingerprint() == "336bb947a726e988"
    assert every.fingerprint(kd=False) == CPU_53.fingerprint(kd=False)
    assert every.cache_fingerprint() == CPU_53.cache_fingerprint() == "50899efa911e4631"
    # session 40's val caches
    assert CPU_53.cache_fingerprint(("val",)) == CPU_53.cache_fingerprint()
    assert every.cache_fingerprint(("val",)) != CPU_53.cache_fingerprint(("val",))
    assert every.settings_fingerprint() != CPU_53.settings_fingerprint()


def test_a_bool_setting_takes_true_and_false_in_any_case() -> None:
    """A shell user types `--set train.channels_last=true`; it was refused as "not a value"."""
    for raw, expected in (("true", True), ("TRUE", True), ("True", True), ("false", False)):
        assert get_config("cpu", [f"train.channels_last={raw}"]).train.channels_last is expected
    assert (
        get_config("cpu", ["train.channels_last=true"]).fingerprint()
        == get_config("cpu", ["train.channels_last=True"]).fingerprint()
    )


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("train.lambda_kd", "expected SECTION.FIELD=VALUE"),
        ("lambda_kd=1", "expected SECTION.FIELD=VALUE"),
        ("training.lambda_kd=1", "unknown section 'training'; allowed: grid, anchors"),
        ("train.lamda_kd=1", "train has no field 'lamda_kd'; allowed: epochs"),
        ("train.epochs=1.5", "expected int like 12, got '1.5'"),
        ("train.lambda_kd=abc", "'abc' is not a value"),
        ("train.autocast_bf16=1", "expected True or False"),
        ("train.autocast_bf16=yes", "'yes' is not a value"),
        ("model.upsample=cubic", "allowed: ('nearest', 'bilinear')"),
        ("model.cls_head_maps=3", "allowed: (1, 2)"),
        ("train.box_loss=cornr", "allowed: ('smooth_l1', 'corner')"),
        ("train.box_weight=-1", "must be >= 0"),
        ("train.kd_car_weight=-2", "train.kd_car_weight=-2.0: must be >= 0"),
        ("data.train_frame_stride=0", "data.train_frame_stride=0: must be a whole number >= 1"),
        ("data.frame_stride=-1", "data.frame_stride=-1: must be a whole number >= 1"),
        ("data.val_frame_stride=0", "data.val_frame_stride=0: must be a whole number >= 1"),
        # accepted until session 50: they trained and scored, and gave junk or failed at scoring
        ("eval.score_threshold=2", "eval.score_threshold=2.0: allowed [0, 1)"),
        ("eval.score_threshold=-1", "eval.score_threshold=-1.0: allowed [0, 1)"),
        ("eval.nms_iou=1.5", "eval.nms_iou=1.5: allowed [0, 1]"),
        ("eval.iou_thresholds=()", "eval.iou_thresholds=(): need one or more distinct IoUs"),
        ("eval.iou_thresholds=(0.5,1.5)", "eval.iou_thresholds=(0.5, 1.5): need one or more"),
        ("eval.iou_thresholds=(0.5,0.5)", "eval.iou_thresholds=(0.5, 0.5): need one or more"),
        ("eval.merge_iou=0", "eval.merge_iou=0.0: allowed a number in (0, 1] or None"),
        ("eval.max_candidates=0", "eval.max_candidates=0: allowed a whole number >= 1 or None"),
        # accepted until session 57: they failed later, with no name or blaming the dataset
        ("anchors.shapes_wlyaw=1,2", "each anchor is three numbers (w, l, yaw), like"),
        ("anchors.shapes_wlyaw=((1.8,4.5),)", "each anchor is three numbers (w, l, yaw), like"),
        ("grid.z_range_m=", "z_range_m=(): need two numbers (min, max), like (-3, 2)"),
        ("grid.x_range_m=(1,2,3)", "x_range_m=(1, 2, 3): need two numbers (min, max)"),
        ("data.max_train_frames=0", "data.max_train_frames=0: must be a whole number >= 1 or None"),
        ("data.max_test_frames=-1", "data.max_test_frames=-1: must be a whole number >= 1 or"),
        ("eval.max_candidates=1.5", "eval.max_candidates"),
        ("targets.positive_iou=1.5", "targets.positive_iou=1.5: allowed [0, 1)"),
        ("train.milestones=(-1,)", "train.milestones=(-1,): must be epochs >= 1 in increasing"),
        ("train.milestones=(8,3)", "train.milestones=(8, 3): must be epochs >= 1 in increasing"),
        ("model.compression_ratio_disconet16=3", "compression_ratio_disconet16=3: compression_ra"),
        ("model.compression_ratio_disconet16=64", "does not divide the 32 message channels"),
        ("model.widths=(1,2)", "widths=(1, 2): need 5 positive channel counts"),
        # a tuple of another kind leaked "'>=' not supported between 'str' and 'int'" (s52)
        ("train.milestones=abc", "expected whole numbers separated by commas, like 9, got 'abc'"),
        ("train.milestones=1.5", "expected whole numbers separated by commas, like 9"),
        ("train.kd_layers=1,2", "expected names separated by commas, like H,M1,M2,M3"),
        ("eval.iou_thresholds=a,b", "expected numbers separated by commas, like 0.5,0.7"),
    ],
)
def test_bad_overrides_name_the_bad_part(assignment: str, message: str) -> None:
    with pytest.raises(ValueError, match="--set") as info:
        with_overrides(CPU, [assignment])
    assert message in str(info.value) and assignment in str(info.value)


@pytest.mark.parametrize(
    "assignment, message",
    [
        # a field whose default is None takes any literal; these were accepted until session 64
        ("train.steps_per_epoch=2.5", "train.steps_per_epoch=2.5: must be a whole number >= 1"),
        ("train.steps_per_epoch=True", "train.steps_per_epoch=True: must be a whole number"),
        ("train.float32_steps_per_epoch=2.5", "float32_steps_per_epoch=2.5: must be a whole"),
        ("train.float32_lambda_kd=True", "train.float32_lambda_kd=True: must be a number >= 0"),
        ("train.float32_lambda_kd='x'", "train.float32_lambda_kd='x': must be a number >= 0"),
        ("eval.merge_iou=True", "eval.merge_iou=True: allowed a number in (0, 1] or None"),
    ],
)
def test_fields_that_default_to_none_still_check_their_type(assignment: str, message: str) -> None:
    """`paper` leaves these None, so `--set` has no default's type to check them against:
    2.5 steps printed "2.5 steps" and trained 3; `merge_iou=True` was IoU 1."""
    with pytest.raises(ValueError, match="--set") as info:
        get_config("paper", [assignment])
    assert message in str(info.value)
    for good in ("train.steps_per_epoch=3", "train.float32_lambda_kd=2", "eval.merge_iou=0.5"):
        get_config("paper", [good])
    assert "\n" not in str(info.value)


def test_kd_layers_must_name_maps_after_the_collaboration() -> None:
    """On `cpu` the message is on 1/4: three decoder maps follow it (M1..M3), there is no M4;
    moving the message level renames the maps, so a distilled network's fingerprint moves."""
    with pytest.raises(ValueError, match=r"M4 is not a map after collaboration.*H, M1, M2, M3"):
        get_config("cpu", ["train.kd_layers=H,M4"])
    with pytest.raises(ValueError, match="F is not"):
        get_config("paper", ["train.kd_layers=F"])  # the un-fused map: not the paper's KD
    with pytest.raises(ValueError, match="repeated"):
        get_config("cpu", ["train.kd_layers=H,H"])
    assert get_config("paper", ["train.kd_layers=H,M4"]).train.kd_layers == ("H", "M4")
    moved = get_config("cpu", ["model.collab_level=3"])
    assert moved.fingerprint(kd=True) != CPU.fingerprint(kd=True)


def test_the_float32_fallback_trains_its_own_steps_under_that_schedule_s_fingerprint() -> None:
    """`cpu` keeps the fingerprint its networks were saved with (with KD: that of the `--set
    train.lambda_kd=1` networks of sessions 28-29; without KD: session 14's), and its float32
    fallback is the same config as `--set train.steps_per_epoch=60 --set train.lambda_kd=L`."""
    assert CPU_53.fingerprint() == "336bb947a726e988"
    assert CPU_53.fingerprint(kd=False) == "4e6573784ba9c3c3"
    fallback = CPU_53.for_float32_fallback()
    assert fallback.train.steps_per_epoch == CPU_53.train.float32_steps_per_epoch == 60
    kd = CPU_53.train.float32_lambda_kd
    assert fallback.train.lambda_kd == kd != CPU_53.train.lambda_kd
    by_hand = get_config("cpu", [OLD_TIES, "train.steps_per_epoch=60", f"train.lambda_kd={kd}"])
    assert fallback.fingerprint() == by_hand.fingerprint() != CPU_53.fingerprint()
    # a network without KD does not depend on lambda_kd: session 20's 60-step ones stay valid
    steps_only = get_config("cpu", [OLD_TIES, "train.steps_per_epoch=60"])
    assert fallback.fingerprint(kd=False) == steps_only.fingerprint(kd=False)
    assert fallback.fingerprint() != steps_only.fingerprint()
    # a setting asked for by name trains in any precision, the other one still falls back
    asked = get_config("cpu", [OLD_TIES, "train.steps_per_epoch=150", "train.lambda_kd=1"])
    assert asked.for_float32_fallback().fingerprint() == asked.fingerprint() == CPU_53.fingerprint()
    kd_only = get_config("cpu", [OLD_TIES, "train.lambda_kd=10"]).for_float32_fallback().train
    assert (kd_only.steps_per_epoch, kd_only.lambda_kd) == (60, 10.0)
    assert get_config("smoke").for_float32_fallback() == get_config("smoke")


def test_a_step_count_below_one_is_refused_by_name() -> None:
    with pytest.raises(
        ValueError, match=r"train.float32_steps_per_epoch=0: must be a whole number >= 1 or None"
    ):
        get_config("cpu", ["train.float32_steps_per_epoch=0"])
    with pytest.raises(
        ValueError, match=r"train.float32_lambda_kd=-1.0: must be a number >= 0 or None"
    ):
        get_config("cpu", ["train.float32_lambda_kd=-1"])
    with pytest.raises(ValueError, match=r"train.lambda_kd=-3.0: must be >= 0"):
        get_config("cpu", ["train.lambda_kd=-3"])
    with pytest.raises(ValueError, match=r"train.kd_warmup_epochs=-2: must be >= 0"):
        get_config("cpu", ["train.kd_warmup_epochs=-2"])


@pytest.mark.parametrize(
    "assignment, message",
    [
        ("train.batch_frames=0", "train.batch_frames=0: must be >= 1"),
        ("train.epochs=0", "train.epochs=0: must be >= 1"),
        ("train.lr=-0.001", "train.lr=-0.001: must be > 0"),
        ("train.gamma=0", "train.gamma=0.0: must be > 0"),
    ],
)
def test_a_schedule_that_cannot_train_is_refused_by_name(assignment: str, message: str) -> None:
    """These were accepted: a batch of 0 frames and a negative lr fail only later, inside torch's
    DataLoader and Adam; 0 epochs trains nothing (no checkpoint is written) and gamma 0 sets the
    learning rate to 0 at the first milestone."""
    with pytest.raises(ValueError, match=message):
        get_config("cpu", [assignment])


def test_v2v_hidden_reaches_the_network_and_keeps_old_fingerprints_at_own() -> None:
    """model.v2v_hidden came in session 47: "own" (the default) hashes as before it; "zeros"
    (the reference code's V2VNet) is another network, built with a zero GRU state."""
    from benchmark.configs import model_config_for
    from models.registry import build_model

    assert with_overrides(CPU_53, ["model.v2v_hidden=own"]).fingerprint() == CPU_53.fingerprint()
    variant = get_config(
        "cpu", [OLD_TIES, "train.float32_steps_per_epoch=150", "train.float32_lambda_kd=1"]
    )
    assert (
        with_overrides(variant, ["model.v2v_hidden=own"]).settings_fingerprint()[:8] == "97f2209d"
    )
    ref = get_config("smoke", ["model.v2v_hidden=zeros"])
    assert ref.fingerprint() != SMOKE.fingerprint()
    assert ref.fingerprint(kd=False) != SMOKE.fingerprint(kd=False)
    assert build_model("v2vnet", config=model_config_for(ref)).collaboration.hidden == "zeros"
    assert build_model("v2vnet", config=model_config_for(SMOKE)).collaboration.hidden == "own"
    with pytest.raises(ValueError, match=r"model.v2v_hidden='zero'; allowed: \('own', 'zeros'\)"):
        get_config("cpu", [OLD_TIES, "model.v2v_hidden=zero"])


def test_settings_lines_show_each_section_as_set_names_its_fields() -> None:
    """What `bench` prints at the start: one line a section, each field as `--set` takes it."""
    lines = CPU.settings_lines()
    sections = {k: v for k, v in CPU.to_dict().items() if isinstance(v, dict)}
    assert [line.split()[0] for line in lines] == list(sections)
    for line, fields in zip(lines, sections.values(), strict=True):
        for name, value in fields.items():
            assert f"{name}={value!r}" in line
    # a printed value goes back through --set unchanged
    for printed in ("train.kd_layers=('H', 'M1', 'M2', 'M3')", "model.widths=(8, 16, 32, 64, 128)"):
        assert get_config("cpu", [printed]).settings_fingerprint() == CPU.settings_fingerprint()


def test_checks_across_sections_see_every_assignment_whatever_their_order() -> None:
    """A message of 8 channels cannot be compressed 16x: on its own the first assignment is
    refused, and with the ratio changed too it is a valid config in either order."""
    with pytest.raises(ValueError, match="does not divide the 8 message channels"):
        get_config("cpu", ["model.widths=(8,16,8,64,128)"])
    narrow = ["model.widths=(8,16,8,64,128)", "model.compression_ratio_disconet16=8"]
    one, other = get_config("cpu", narrow), get_config("cpu", narrow[::-1])
    assert one.model == other.model and one.model.compression_ratio_disconet16 == 8


def test_the_detection_loss_norm_is_the_references_in_paper_and_keeps_cpus_networks() -> None:
    """`paper` divided the detection loss by the positive anchors (about 7,000 an agent at its
    rule) while its lambda_kd 1e5 is the reference's, set against a loss divided by the agents:
    its KD was thousands of times too strong. `cpu`, `demo` and `smoke` keep per positive."""
    assert get_config("paper").train.det_loss_norm == "agents"
    for name in ("cpu", "demo", "smoke"):
        assert get_config(name).train.det_loss_norm == "positives"
    assert CPU_53.fingerprint() == "336bb947a726e988"  # as before the setting existed
    assert (
        CPU_53.settings_fingerprint()
        == get_config("cpu", [OLD_TIES, "train.det_loss_norm=positives"]).settings_fingerprint()
    )
    per_agent = get_config("cpu", [OLD_TIES, "train.det_loss_norm=agents"])
    assert per_agent.fingerprint() != CPU_53.fingerprint()
    assert per_agent.fingerprint(kd=False) != CPU_53.fingerprint(kd=False)
    with pytest.raises(
        ValueError, match=r"train.det_loss_norm='anchors'; allowed: \('agents', 'positives'\)"
    ):
        get_config("cpu", [OLD_TIES, "train.det_loss_norm=anchors"])


def test_cpu_makes_every_anchor_tying_a_cars_best_positive_under_new_fingerprints() -> None:
    """Session 54: a small car's tied anchors are positive; its networks and cache are new."""
    assert CPU.targets.best_ties_positive and get_config("demo").targets.best_ties_positive
    assert not get_config("paper").targets.best_ties_positive
    assert CPU.fingerprint() != CPU_53.fingerprint() == "336bb947a726e988"
    assert CPU.fingerprint(kd=False) != CPU_53.fingerprint(kd=False)
    assert CPU.cache_fingerprint() != CPU_53.cache_fingerprint() == "50899efa911e4631"


def test_the_candidate_cap_is_the_references_none_in_paper_and_keeps_cpus_folder_names() -> None:
    """Session 57: every config capped an agent's candidates at 1,000, which at `paper`'s
    positives (IoU > 0, hundreds a car) held one or two cars. `paper` has no cap now; `cpu`,
    `demo` and `smoke` keep 1,000, and a variant's results folder keeps its name."""
    assert get_config("paper").eval.max_candidates is None
    for name in ("cpu", "demo", "smoke"):
        assert get_config(name).eval.max_candidates == 1000
    assert get_config("cpu", ["eval.max_candidates=None"]).eval.max_candidates is None
    assert get_config("cpu", ["eval.max_candidates=5000"]).eval.max_candidates == 5000
    same = with_overrides(CPU, ["eval.max_candidates=1000"])
    assert same.settings_fingerprint() == CPU.settings_fingerprint()
    uncapped = with_overrides(CPU, ["eval.max_candidates=None"])
    assert uncapped.settings_fingerprint() != CPU.settings_fingerprint()
    assert uncapped.fingerprint() == CPU.fingerprint()  # scoring only: the networks are kept


def test_loader_workers_keep_every_hash_and_paper_loads_beside_the_gpu() -> None:
    """`train.num_workers` changes how batches are loaded, not the weights (test_train.py): a
    network trained with workers is the same network, under the same fingerprint."""
    assert get_config("paper").train.num_workers == 4 and CPU.train.num_workers == 0
    workers = get_config("cpu", ["train.num_workers=2"])
    assert workers.fingerprint() == CPU.fingerprint()
    assert workers.fingerprint(kd=False) == CPU.fingerprint(kd=False)
    assert CPU_53.fingerprint() == "336bb947a726e988"  # as every earlier network's
    with pytest.raises(ValueError, match=r"train.num_workers=-1: must be >= 0"):
        get_config("cpu", ["train.num_workers=-1"])


def test_a_field_set_twice_is_refused_rather_than_the_last_winning_unseen() -> None:
    with pytest.raises(ValueError, match=r"train.lambda_kd is set twice; give it once") as info:
        get_config("cpu", ["train.lambda_kd=1", "train.lambda_kd=2"])
    assert "\n" not in str(info.value)
    both = get_config("cpu", ["train.lambda_kd=2", "eval.merge_iou=None"])  # two fields: fine
    assert both.train.lambda_kd == 2.0 and both.eval.merge_iou is None


def test_paper_refuses_a_candidate_cap_that_is_not_a_whole_number() -> None:
    """`paper`'s cap is None, so `--set` takes any literal: 1.5 passed and would fail in topk."""
    with pytest.raises(ValueError, match=r"eval.max_candidates=1.5: allowed a whole number >= 1"):
        get_config("paper", ["eval.max_candidates=1.5"])
    assert get_config("paper", ["eval.max_candidates=5000"]).eval.max_candidates == 5000


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("train.milestones=8,8", "train.milestones=(8, 8): must be epochs >= 1 in increasing"),
        ("train.milestones=0", "train.milestones=(0,): must be epochs >= 1 in increasing"),
        ("eval.score_threshold=1", "eval.score_threshold=1.0: allowed [0, 1)"),
        ("eval.iou_thresholds=0,0.5", "eval.iou_thresholds=(0, 0.5): need one or more distinct"),
        ("train.kd_warmup_epochs=-1", "train.kd_warmup_epochs=-1: must be >= 0"),
        ("train.kd_temperature=0", "train.kd_temperature=0.0: must be a finite number > 0"),
        ("train.kd_temperature=-2", "train.kd_temperature=-2.0: must be a finite number > 0"),
        ("train.kd_temperature=1e999", "train.kd_temperature=inf: must be a finite number > 0"),
    ],
)
def test_the_edges_of_the_allowed_ranges_are_refused(assignment: str, message: str) -> None:
    with pytest.raises(ValueError, match="--set") as info:
        with_overrides(CPU, [assignment])
    assert message in str(info.value)


@pytest.mark.parametrize(
    "assignment",
    [
        "eval.nms_iou=0",
        "eval.nms_iou=1",
        "eval.merge_iou=1",
        "eval.score_threshold=0",
        "eval.iou_thresholds=1",
        "train.box_weight=0",
        "train.lambda_kd=0",
        "train.kd_car_weight=0",
        "train.kd_temperature=0.5",
    ],
)
def test_the_edges_the_ranges_include_are_accepted(assignment: str) -> None:
    field, value = assignment.split("=")
    section, name = field.split(".")
    config = with_overrides(CPU, [assignment])
    assert float(np.atleast_1d(getattr(getattr(config, section), name))[0]) == float(value)


def test_a_bool_candidate_cap_is_refused_from_python_too() -> None:
    with pytest.raises(ValueError, match="eval.max_candidates=True: allowed a whole number"):
        EvalConfig(max_candidates=True)
