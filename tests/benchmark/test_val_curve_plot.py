"""benchmarks/val_curve.py's picture: the legend must not cover the curves it names."""

from __future__ import annotations

from pathlib import Path

import pytest
from bench_fixtures import benchmark_script


@pytest.fixture(scope="module")
def val_curve():
    with benchmark_script("val_curve") as module:
        yield module


def _curves(names: list[str]) -> dict[str, dict[int | str, tuple[float, float]]]:
    # low early values in the lower left, where matplotlib's "best" legend spot used to land
    # (session 37's seed-8 picture hid DiscoNet's epochs 10-11 under it)
    return {
        name: {e: (85.0 + k + (e - 10) * 0.5, 62.0 + k + e - 10) for e in range(10, 19)}
        for k, name in enumerate(names)
    }


def test_legend_stays_off_both_plots(val_curve) -> None:
    names = [f"{n}@runs/long18-s8@train.epochs=18@train.milestones=(14,)" for n in ("a", "b", "c")]
    curves = _curves(names)
    curves[names[0]]["avg 16,17,18"] = (88.0, 70.0)
    fig = val_curve.curve_figure(curves, "title")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert len(legends) == 1
    box = legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(renderer)), "the legend covers a plot"
    texts = [t.get_text() for t in legends[0].get_texts()]
    assert texts == [names[0], "avg 16,17,18", *names[1:]]  # an average follows its network


def test_plot_curves_writes_the_png_atomically(val_curve, tmp_path: Path) -> None:
    path = tmp_path / "curve.png"
    val_curve.plot_curves(_curves(["disconet@runs/x"]), path, "title")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.png"]


def test_epoch_ticks_are_whole_numbers(val_curve) -> None:
    # three epochs used to be ticked 10.00, 10.25, ..., 12.00 (session 38's seed-8 picture)
    curves = {n: {e: (90.0 + k, 80.0 + k) for e in (10, 11, 12)} for k, n in enumerate("ab")}
    fig = val_curve.curve_figure(curves, "title")
    fig.canvas.draw()
    for ax in fig.axes:
        ticks = [t for t in ax.get_xticks() if 10 <= t <= 12]
        assert ticks and all(float(t).is_integer() for t in ticks), ticks


def test_a_curve_has_a_panel_and_a_cell_value_for_each_threshold(val_curve) -> None:
    """`--set eval.iou_thresholds=(0.5,)` ended in an IndexError: the curves assumed two APs."""
    one = {"a": {1: (50.0,), 2: (55.0,)}}
    fig = val_curve.curve_figure(one, "title", (0.5,))
    assert [ax.get_ylabel() for ax in fig.axes] == ["val AP@0.5 (%)"]
    assert "| 2 | 55.0 |" in val_curve.curve_markdown(one, "title")
    three = {"a": {1: (70.0, 50.0, 20.0)}}
    assert "| 1 | 70.0 / 50.0 / 20.0 |" in val_curve.curve_markdown(three, "title")
    labels = [ax.get_ylabel() for ax in val_curve.curve_figure(three, "t", (0.3, 0.5, 0.7)).axes]
    assert labels == ["val AP@0.3 (%)", "val AP@0.5 (%)", "val AP@0.7 (%)"]
