"""benchmarks/val_arms.py: the pre-registered choice among variants of one network on val, on
hand-made curve.json files."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from bench_fixtures import benchmark_script, write_val_curve


@pytest.fixture(scope="module")
def arms():
    with benchmark_script("val_arms") as module:
        yield module


def write_curve(folder: Path, networks: dict[str, list[float]]) -> Path:
    """A val_curve.py --out folder; each network scores AP@0.5 = the list from epoch 10 (AP@0.7 =
    AP@0.5 - 20)."""
    return write_val_curve(folder, networks, start=10, drop_at_07=20.0)


def arm_of(arms, root: Path, label: str, last: dict[str, float]):
    """An arm whose disconet ends at `last[seed]` (AP@0.5 at epoch 12), keyed as val_curve.py
    keys a variant."""
    folders = [
        write_curve(
            root / f"{label}-seed-{s}", {f"disconet@runs/{label}-s{s}@train.x=1": [ap - 1, ap, ap]}
        )
        for s, ap in last.items()
    ]
    return arms.read_arm(label, folders, "disconet", 12)


def test_the_best_arm_that_leads_on_the_mean_and_on_every_seed_is_the_candidate(
    arms, tmp_path
) -> None:
    base = arm_of(arms, tmp_path, "w1", {"8": 88.6, "7": 87.0})
    w5 = arm_of(arms, tmp_path, "w5", {"8": 89.0, "7": 87.6})  # +0.5 exactly: qualifies
    w20 = arm_of(arms, tmp_path, "w20", {"8": 90.0, "7": 88.0})  # +1.2: qualifies, better
    choice = arms.choose(base, [w5, w20])
    assert choice.qualifying == ("w5", "w20") and choice.candidate == "w20"
    assert base.scores["8"] == (88.6, 68.6) and base.mean() == pytest.approx(87.8)
    even = arm_of(arms, tmp_path, "even", {"8": 87.6, "7": 87.96})  # mean 87.78: rounds to 0
    assert "| even | 87.6 / 67.6 | 88.0 / 68.0 | 87.8 / 67.8 | +0.0 / +0.0 |" in (
        arms.reading_markdown("disconet", 12, base, [even])
    )


def test_a_tie_goes_to_the_arm_listed_first(arms, tmp_path) -> None:
    base = arm_of(arms, tmp_path, "w1", {"8": 88.0, "7": 87.0})
    a = arm_of(arms, tmp_path, "a", {"8": 89.0, "7": 88.0})
    b = arm_of(arms, tmp_path, "b", {"8": 88.5, "7": 88.5})
    assert arms.choose(base, [a, b]).candidate == "a"
    assert arms.choose(base, [b, a]).candidate == "b"


def test_a_mean_lead_carried_by_one_seed_or_below_the_margin_does_not_qualify(
    arms, tmp_path
) -> None:
    base = arm_of(arms, tmp_path, "w1", {"8": 88.6, "7": 87.0})
    one_seed = arm_of(arms, tmp_path, "big", {"8": 92.1, "7": 86.9})  # +1.7 but below on 7
    small = arm_of(arms, tmp_path, "small", {"8": 89.0, "7": 87.4})  # +0.4 on both
    choice = arms.choose(base, [one_seed, small])
    assert choice.qualifying == () and choice.candidate is None
    text = arms.reading_markdown("disconet", 12, base, [one_seed, small])
    assert "**No candidate:**" in text and "Qualifying: none." in text
    assert "| big | 92.1 / 72.1 | 86.9 / 66.9 | 89.5 / 69.5 | +1.7 / +1.7 |" in text


def test_the_markdown_shows_the_reference_and_the_late_curves(arms, tmp_path) -> None:
    folders = [
        write_curve(
            tmp_path / f"seed-{s}",
            {"disconet@runs/curve-s8": [87.5, 88.0, 88.6], "v2vnet@runs/curve-s8": [88, 89, 90]},
        )
        for s in (8, 7)
    ]
    base = arms.read_arm("w=1", folders, "disconet", 12)
    ref = arms.read_arm("v2vnet", folders, "v2vnet", 12)
    w20 = arm_of(arms, tmp_path, "w=20", {"8": 90.0, "7": 90.0})
    text = arms.reading_markdown("disconet", 12, base, [w20], ref)
    assert "| v2vnet | 90.0 / 70.0 | 90.0 / 70.0 | 90.0 / 70.0 | +1.4 / +1.4 |" in text
    assert "**Candidate: w=20.**" in text  # the reference decides nothing
    assert "| w=1 | 8 | +1.1 | 0.55 |" in text  # G = 88.6 - 87.5, J = sd(87.5, 88.0, 88.6)


def test_bad_input_is_refused_in_one_line(arms, tmp_path) -> None:
    with pytest.raises(SystemExit, match="must end in seed-<n>"):
        arms.seed_of(Path("runs/w20"))
    assert arms.seed_of(Path("docs/w-20-seed-8")) == "8"
    with pytest.raises(SystemExit, match="expected LABEL:FOLDER"):
        arms.parse_arm("w20")
    base = arm_of(arms, tmp_path, "w1", {"8": 88.0, "7": 87.0})
    other = arm_of(arms, tmp_path, "w5", {"8": 88.0, "9": 87.0})
    with pytest.raises(SystemExit, match="must be the same"):
        arms.choose(base, [other])
    with pytest.raises(SystemExit, match="no score for epoch 13"):
        arms.read_arm("w1", [tmp_path / "w1-seed-8"], "disconet", 13)


def test_main_writes_the_reading(arms, tmp_path, monkeypatch, capsys) -> None:
    for label, last in (("w1", 88.0), ("w5", 89.0)):
        for s in (8, 7):
            write_curve(tmp_path / f"{label}-seed-{s}", {"disconet@r": [last - 1, last, last]})
    out = tmp_path / "reading.md"
    argv = ["val_arms.py", "--out", str(out)]
    for label in ("w1", "w5"):
        argv += ["--arm", f"{label}:{tmp_path / f'{label}-seed-8'},{tmp_path / f'{label}-seed-7'}"]
    monkeypatch.setattr(sys, "argv", argv)
    arms.main()
    assert "**Candidate: w5.**" in out.read_text() == capsys.readouterr().out


def test_the_rule_can_read_ap07(arms, tmp_path) -> None:
    base = arm_of(arms, tmp_path, "w1", {"9": 88.4})  # AP@0.7 = AP@0.5 - 20 in these files
    w20 = arm_of(arms, tmp_path, "w20", {"9": 88.0})
    assert arms.choose(base, [w20], 2.0, iou=1).candidate is None
    w20.scores["9"] = (88.0, 70.4)  # +2.0 at AP@0.7, below at AP@0.5
    assert arms.choose(base, [w20], 2.0, iou=1).candidate == "w20"
    assert arms.choose(base, [w20], 2.0, iou=0).candidate is None
    text = arms.reading_markdown("disconet", 12, base, [w20], min_lead=2.0, iou=1)
    assert "mean AP@0.7 ≥ w1's 68.4 + 2 and it is ≥ 68.4 on seed 9" in text
