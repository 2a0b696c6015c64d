"""results.json / results.md: round trip, Table 1 layout, NaN handling, atomic writes."""

from __future__ import annotations

import json
import math

import pytest

from benchmark.report import (
    MethodResult,
    compression_section,
    gap_closed,
    human_bytes,
    kd_gain_table,
    kd_layers_gain_table,
    ordering_section,
    read_results,
    read_results_document,
    results_table,
    signed,
    signed_points,
    write_results,
)

ROWS = [
    MethodResult("upper-bound", "Upper-bound", True, False, False, 0.633, 0.602, 1_000_000),
    MethodResult("disconet", "DiscoNet", False, True, False, 0.603, 0.539, 262_144, {"r": 1}),
    MethodResult("lower-bound+late", "Lower-bound", False, False, True, 0.576, 0.542, 720),
    MethodResult("lower-bound", "Lower-bound", False, False, False, 0.458, float("nan"), 0),
]


def test_round_trip(tmp_path):
    json_path, md_path = write_results(
        ROWS, tmp_path / "out", config_name="smoke", config={"epochs": 1, "sizes": (2, 3)}
    )
    assert json_path.name == "results.json" and md_path.name == "results.md"
    back = read_results(json_path)
    assert back[:3] == ROWS[:3]
    assert back[3].method == "lower-bound" and math.isnan(back[3].ap_70)
    assert read_results(tmp_path / "out")[1].extra == {"r": 1}
    doc = json.loads(json_path.read_text())
    assert doc["config_name"] == "smoke"
    assert doc["config"] == {"epochs": 1, "sizes": [2, 3]}
    assert "all-point" in doc["scoring"]["interpolation"]
    assert doc["results"][3]["ap_70"] is None  # strict JSON, no NaN literal
    assert not list((tmp_path / "out").glob(".*.tmp*"))
    whole, rows = read_results_document(tmp_path / "out")
    assert whole == doc and rows[:3] == ROWS[:3]


def test_markdown_has_table_one_layout(tmp_path):
    _, md_path = write_results(ROWS, tmp_path, config_name="cpu", config={}, title="Table 1")
    text = md_path.read_text()
    assert text.startswith("# Table 1")
    assert "| Method | Early | Intermediate | Late | AP@0.5 | AP@0.7 | Bytes per frame |" in text
    assert "| Upper-bound | ✓ | ✗ | ✗ | 63.3 | 60.2 | 1,000,000 (977 KiB) |" in text
    assert "| DiscoNet | ✗ | ✓ | ✗ | 60.3 | 53.9 | 262,144 (256 KiB) |" in text
    assert "| Lower-bound | ✗ | ✗ | ✗ | 45.8 | n/a | 0 |" in text
    assert "`cpu`" in text


def test_signed_differences_never_print_minus_zero():
    assert signed(0.3) == "+0.3" and signed(-0.3) == "-0.3"
    assert signed(-0.04) == "+0.0"  # f"{-0.04:+.1f}" is "-0.0": a loss that is not there
    assert signed(-0.0004, scale=100) == "+0.0" and signed(-0.004, 2, scale=100) == "-0.40"
    assert signed(-0.004, 2) == "+0.00" and signed(0.125, 2) == "+0.12"
    assert signed(None) == "n/a" and signed(float("nan")) == "n/a"


def test_an_interval_end_just_below_zero_keeps_its_sign():
    """Seed 10's bootstrap printed DiscoNet - V2VNet at AP@0.7 as "+1.0 [+0.0, +1.9]" with a low
    end of -0.048 points: read by "interval above zero" that is a pass that is not there."""
    assert signed_points(-0.000477, scale=100) == "-0.05"
    assert signed_points(-0.0003, scale=100) == "-0.03" and signed_points(0.0003, 100) == "+0.03"
    assert signed_points(0.0, scale=100) == "+0.0" and signed_points(-0.0123, 100) == "-1.2"


def test_kd_gain_table_prints_a_gain_that_rounds_to_nothing_as_plus_zero():
    table = kd_gain_table(
        [_kd_row("sum-nokd", "Sum", 0.9004, 0.8), _kd_row("sum-kd", "Sum", 0.9, 0.8)]
    )
    assert "| Gain (points) | +0.0/+0.0 |" in table and "-0.0" not in table


def test_human_bytes():
    assert human_bytes(0) == "0 B"
    assert human_bytes(720) == "720 B"
    assert human_bytes(1536) == "1.50 KiB"
    assert human_bytes(4 * 1024 * 1024) == "4.00 MiB"
    assert human_bytes(256 * 32 * 32 * 4) == "1.00 MiB"
    with pytest.raises(ValueError):
        human_bytes(-1)


def test_bad_files(tmp_path):
    with pytest.raises(ValueError, match="no results file"):
        read_results(tmp_path / "missing.json")
    (tmp_path / "results.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="is not a"):
        read_results(tmp_path)
    (tmp_path / "results.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_results(tmp_path)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        (
            "cpu",
            "score > 0.3 (an agent's 1,000 best), weighted rotated NMS at IoU 0.01 (each kept "
            "box becomes the "
            "score-weighted mean of the candidates overlapping it at IoU >= 0.5",
        ),
        ("paper", "score > 0.7, rotated NMS at IoU 0.01, at most 100 boxes an agent; late fusion"),
    ],
)
def test_results_file_states_the_post_processing_its_config_ran(tmp_path, name, expected):
    """Bug: every results.json said "score > 0.7, rotated NMS at IoU 0.01", the reference's,
    also for the `cpu` config that keeps scores > 0.3 and merges boxes (weighted NMS)."""
    from benchmark.configs import get_config

    config = get_config(name).to_dict()
    json_path, _ = write_results(ROWS, tmp_path, config_name=name, config=config)
    scoring = json.loads(json_path.read_text())["scoring"]
    assert scoring["post_processing"].startswith(expected)
    assert scoring["iou_thresholds"] == [0.5, 0.7]


def _kd_row(key: str, label: str, ap50: float, ap70: float) -> MethodResult:
    return MethodResult("sum", label, False, True, False, ap50, ap70, 4096, {"row": key})


def test_kd_gain_table_has_table_three_layout(tmp_path):
    rows = [
        _kd_row("lower-bound-nokd", "No fusion w/o KD", 0.458, 0.423),
        _kd_row("sum-nokd", "Sum w/o KD", 0.557, 0.509),
        _kd_row("solo-nokd", "Solo w/o KD", 0.5, 0.5),  # no w/ KD partner: not a column
        _kd_row("lower-bound-kd", "No fusion w/ KD", 0.465, 0.429),
        _kd_row("sum-kd", "Sum w/ KD", 0.544, 0.463),
    ]
    table = kd_gain_table(rows)
    assert table.splitlines() == [
        "| Collaboration strategy | No fusion | Sum |",
        "|---|--:|--:|",
        "| w/o KD (AP@0.5/0.7) | 45.8/42.3 | 55.7/50.9 |",
        "| w/ KD (AP@0.5/0.7) | 46.5/42.9 | 54.4/46.3 |",
        "| Gain (points) | +0.7/+0.6 | -1.3/-4.6 |",
        "| Gain (%) | +1.5/+1.4 | -2.3/-9.0 |",  # the paper's Table 3 figures
    ]
    assert kd_gain_table(ROWS) == ""
    # rows scored on the cars only other agents see get three more lines
    for r, hidden in zip(rows, (0.08, 0.70, 0.5, 0.09, 0.73), strict=True):
        r.extra["ap_others_only"] = {"0.5": hidden, "0.7": hidden / 2}
    assert kd_gain_table(rows).splitlines()[-3:] == [
        "| Others only, w/o KD | 8.0/4.0 | 70.0/35.0 |",
        "| Others only, w/ KD | 9.0/4.5 | 73.0/36.5 |",
        "| Others only, gain (points) | +1.0/+0.5 | +3.0/+1.5 |",
    ]
    _, md_path = write_results(rows, tmp_path, config_name="cpu", config={}, sections=[table])
    text = md_path.read_text()
    assert text.index("| Method |") < text.index("| Collaboration strategy |")


def test_kd_layers_gain_table_gives_each_layer_set_against_no_kd():
    rows = [
        _kd_row("disconet-nokd", "DiscoNet KD none", 0.919, 0.805),
        _kd_row("disconet-kd-H", "DiscoNet KD H", 0.916, 0.792),
        _kd_row("disconet", "DiscoNet KD H+M1+M2+M3", 0.925, 0.810),
    ]
    assert kd_layers_gain_table(rows).splitlines() == [
        "| KD layers | AP@0.5 | AP@0.7 | Gain over no KD (points, AP@0.5/0.7) |",
        "|---|--:|--:|--:|",
        "| none | 91.9 | 80.5 |  |",
        "| H | 91.6 | 79.2 | -0.3/-1.3 |",
        "| H+M1+M2+M3 | 92.5 | 81.0 | +0.6/+0.5 |",
    ]
    assert kd_layers_gain_table(rows[1:]) == ""  # no network without KD to compare with


def _row(key: str, ap_50: float, ap_70: float, method: str | None = None) -> MethodResult:
    return MethodResult(
        method or key, key.title(), False, True, False, ap_50, ap_70, 1, {"row": key}
    )


def test_ordering_section_judges_each_link_and_the_gap_disconet_closes() -> None:
    rows = [
        _row("upper-bound", 0.90, 0.80),
        _row("upper-bound+late", 0.99, 0.99, method="upper-bound"),  # not a link of the chain
        _row("when2com-pose-aware", 0.85, 0.70),
        _row("v2vnet", 0.8620, 0.7500),
        _row("disconet", 0.86, 0.7498),
        _row("lower-bound", 0.70, 0.60),
    ]
    text = ordering_section(rows)
    links = [line for line in text.splitlines() if "≥" in line]
    assert links == [
        "| Upper-Bound ≥ Disconet | +4.0 | ✓ | +5.0 | ✓ |",
        "| Disconet ≥ V2Vnet | -0.2 | ✗ | -0.02 | ✗ |",  # 0.02 points: shown, not "+0.0 ✗"
        "| V2Vnet ≥ When2Com-Pose-Aware | +1.2 | ✓ | +5.0 | ✓ |",
        "| When2Com-Pose-Aware ≥ Lower-Bound | +15.0 | ✓ | +10.0 | ✓ |",
    ]
    # (86 - 70) / (90 - 70) = 80 % at AP@0.5; (74.98 - 60) / (80 - 60) = 75 % at AP@0.7
    assert "closes 80 % of the lower-bound → upper-bound gap at AP@0.5 (the paper: 83 %)" in text
    assert "and 75 % at AP@0.7" in text
    assert gap_closed(0.5, 0.5, 0.5) != gap_closed(0.5, 0.5, 0.5)  # no gap: NaN


def test_ordering_section_skips_absent_rows_and_needs_two() -> None:
    text = ordering_section([_row("upper-bound", 0.9, 0.8), _row("v2vnet", 0.8, 0.7)])
    assert "| Upper-Bound ≥ V2Vnet | +10.0 | ✓ | +10.0 | ✓ |" in text
    assert "closes" not in text  # no DiscoNet / lower-bound: no gap line
    assert ordering_section([_row("disconet", 0.9, 0.8)]) == ""


def test_compression_section_compares_each_ratio_with_disconet_and_v2vnet() -> None:
    def row(key: str, ap_50: float, ap_70: float, sent: int) -> MethodResult:
        label = f"DiscoNet({key[10:]})" if key.startswith("disconet-r") else key.title()
        method = "disconet" if key.startswith("disconet") else key
        return MethodResult(method, label, False, True, False, ap_50, ap_70, sent, {"row": key})

    rows = [
        row("v2vnet", 0.870, 0.700, 393_216),
        row("disconet-r16", 0.848, 0.701, 8_192),  # out of order: sorted by ratio
        row("disconet", 0.860, 0.690, 131_072),
        row("disconet-r2", 0.871, 0.700, 65_536),
        row("lower-bound", 0.75, 0.59, 0),
    ]
    lines = [line for line in compression_section(rows).splitlines() if line.startswith("| D")]
    assert lines == [
        "| Disconet | 131,072 | 86.0 | 69.0 | — | 3x | -1.0 ✗ / -1.0 ✗ |",
        "| DiscoNet(2) | 65,536 | 87.1 | 70.0 | +1.1 / +1.0 | 6x | +0.1 ✓ / +0.0 ✓ |",
        "| DiscoNet(16) | 8,192 | 84.8 | 70.1 | -1.2 / +1.1 | 48x | -2.2 ✗ / +0.1 ✓ |",
    ]
    # without V2VNet or the plain DiscoNet their columns go; without a compressed row, nothing
    alone = compression_section([rows[1]])
    assert "| DiscoNet(16) | 8,192 | 84.8 | 70.1 |" in alone and "V2VNet's bytes" not in alone
    assert compression_section([rows[0], rows[2]]) == ""


def test_others_only_columns_follow_their_headers_and_count_the_cars() -> None:
    """AP@0.5 under "Others only AP@0.5", AP@0.7 under its own header, n/a for a row scored
    without the split (a table with some rows from before it), and the note counts the cars."""
    split = {"ap_others_only": {"0.5": 0.31, "0.7": 0.12}, "others_only_cars": 1234}
    rows = [
        MethodResult("disconet", "DiscoNet", False, True, False, 0.6, 0.5, 512, split),
        MethodResult("lower-bound", "Lower-bound", False, False, False, 0.4, 0.3, 0),
    ]
    lines = results_table(rows).splitlines()
    assert lines[0] == (
        "| Method | Early | Intermediate | Late | AP@0.5 | AP@0.7 | Others only AP@0.5 "
        "| Others only AP@0.7 | Bytes per frame |"
    )
    assert lines[2] == "| DiscoNet | ✗ | ✓ | ✗ | 60.0 | 50.0 | 31.0 | 12.0 | 512 (512 B) |"
    assert lines[3] == "| Lower-bound | ✗ | ✗ | ✗ | 40.0 | 30.0 | n/a | n/a | 0 |"
    assert "Others only: the 1,234 ground-truth cars that none" in results_table(rows)
    assert "Others only: the ground-truth cars" in results_table(
        [MethodResult("v2vnet", "V2VNet", False, True, False, 0.5, 0.4, 8, {"ap_others_only": {}})]
    )  # a row without the count: no number


def test_kd_gain_table_has_no_others_only_lines_unless_every_row_scored_them() -> None:
    rows = [
        _kd_row("sum-nokd", "Sum w/o KD", 0.557, 0.509),
        _kd_row("sum-kd", "Sum w/ KD", 0.544, 0.463),
    ]
    rows[0].extra["ap_others_only"] = {"0.5": 0.2, "0.7": 0.1}
    assert "Others only" not in kd_gain_table(rows)


def test_a_tie_holds_and_an_inverted_gap_closes_nothing() -> None:
    """A link whose two APs are equal holds (the chain is ">="); with the lower-bound above the
    upper-bound there is no gap to close: n/a, not a share."""
    text = ordering_section([_row("upper-bound", 0.8, 0.7), _row("disconet", 0.8, 0.6)])
    assert "| Upper-Bound ≥ Disconet | +0.0 | ✓ | +10.0 | ✓ |" in text
    assert math.isnan(gap_closed(0.6, 0.7, 0.5))
    inverted = ordering_section(
        [_row("upper-bound", 0.5, 0.5), _row("disconet", 0.6, 0.6), _row("lower-bound", 0.7, 0.7)]
    )
    assert "DiscoNet closes n/a of the lower-bound → upper-bound gap at AP@0.5" in inverted


def test_human_bytes_drops_the_decimal_from_100_up() -> None:
    assert human_bytes(100 * 1024) == "100 KiB"
    assert human_bytes(99 * 1024 + 512) == "99.5 KiB"
    assert human_bytes(10 * 1024) == "10.0 KiB"


def test_a_row_missing_a_field_is_a_one_line_error(tmp_path):
    json_path, _ = write_results(ROWS[:1], tmp_path, config_name="cpu", config={})
    doc = json.loads(json_path.read_text())
    del doc["results"][0]["ap_70"], doc["results"][0]["extra"]
    json_path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"a result row lacks \['ap_70'\]"):
        read_results(json_path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda doc: doc.pop("results"), r'its "results" is not a list of result rows'),
        (lambda doc: doc.update(results=None), r'its "results" is not a list of result rows'),
        (lambda doc: doc.update(results=[1]), r'its "results" is not a list of result rows'),
        (lambda doc: doc["results"][0].update(ap_50="high"), r"result row 0 \('"),
        (lambda doc: doc["results"][0].update(bytes_per_frame=[1]), r"must be numbers"),
    ],
)
def test_a_truncated_or_hand_made_file_is_a_one_line_error(tmp_path, change, message):
    """With the right format but no "results" list, `v2xsim seeds` ended in a KeyError
    traceback (session 63, an audit)."""
    json_path, _ = write_results(ROWS[:1], tmp_path, config_name="cpu", config={})
    doc = json.loads(json_path.read_text())
    change(doc)
    json_path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message):
        read_results(json_path)


def _scored_at(method: str, aps: dict[float, float]) -> MethodResult:
    """A row as `bench` writes it when `eval.iou_thresholds` is not the paper's (0.5, 0.7)."""
    extra = {"row": method, "ap": {str(t): ap for t, ap in aps.items()}}
    nan = float("nan")
    return MethodResult(
        method, method.title(), False, True, False, aps.get(0.5, nan), aps.get(0.7, nan), 64, extra
    )


def test_table_one_has_a_column_for_each_threshold_the_rows_were_scored_at(tmp_path) -> None:
    """`--set eval.iou_thresholds=(0.3,0.5)` scored AP@0.3, and Table 1 still showed AP@0.5 and
    an n/a AP@0.7 column, never AP@0.3 (session 64)."""
    rows = [
        _scored_at("upper-bound", {0.3: 0.9, 0.5: 0.8}),
        _scored_at("disconet", {0.3: 0.7, 0.5: 0.6}),
        _scored_at("lower-bound", {0.3: 0.5, 0.5: 0.4}),
    ]
    lines = results_table(rows).splitlines()
    assert (
        lines[0] == "| Method | Early | Intermediate | Late | AP@0.3 | AP@0.5 | Bytes per frame |"
    )
    assert lines[3] == "| Disconet | ✗ | ✓ | ✗ | 70.0 | 60.0 | 64 (64 B) |"
    ordering = ordering_section(rows)
    assert "| Link | AP@0.3 | holds | AP@0.5 | holds |" in ordering and "AP@0.7" not in ordering
    assert (
        "DiscoNet closes 50 % of the lower-bound → upper-bound gap at AP@0.3 and 50 % at AP@0.5 "
        "(the paper: 83 %)." in ordering
    )
    _, md_path = write_results(rows, tmp_path, config_name="smoke", config={})
    text = md_path.read_text()
    assert "BEV rotated-box IoU 0.3 / 0.5," in text and "AP@0.7" not in text
    one = ordering_section(
        [_scored_at(k, {0.5: ap}) for k, ap in (("disconet", 0.6), ("v2vnet", 0.5))]
    )
    assert "| Link | AP@0.5 | holds |\n" in one


def test_rows_without_their_thresholds_are_read_at_the_papers_two() -> None:
    """Hand-made rows and `v2xsim seeds`' means carry no `extra["ap"]`: AP@0.5 and AP@0.7."""
    from benchmark.report import ap_at, scored_thresholds

    assert scored_thresholds(ROWS) == (0.5, 0.7) and scored_thresholds([]) == (0.5, 0.7)
    row = _scored_at("disconet", {0.3: 0.7, 0.5: 0.6, 0.7: 0.4})
    assert scored_thresholds([row]) == (0.3, 0.5, 0.7)
    assert (ap_at(row, 0.3), ap_at(row, 0.5), ap_at(row, 0.7)) == (0.7, 0.6, 0.4)
    assert math.isnan(ap_at(row, 0.9))
    closes = ordering_section([_scored_at(k, {0.3: a, 0.5: a, 0.7: a}) for k, a in (
        ("upper-bound", 0.9), ("disconet", 0.7), ("lower-bound", 0.5))])  # fmt: skip
    assert "at AP@0.3, 50 % at AP@0.5 (the paper: 83 %) and 50 % at AP@0.7." in closes
