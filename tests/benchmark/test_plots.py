"""The pictures: files written, real PNGs, sensible content (pixels of the right colours)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.image import imread
from matplotlib.text import Text

from benchmark import plots
from benchmark.evaluate import precision_recall_curve
from benchmark.label_layout import boxes_overlap, place_labels
from benchmark.plots import (
    DODGE_DECADES,
    OWN_CELL_COLOUR,
    PARTNER_CELL_COLOUR,
    PARTNER_COLOUR,
    ap_vs_bandwidth_figure,
    plot_ap_vs_bandwidth,
    plot_edge_weights,
    plot_kd_gain,
    plot_precision_recall,
    render_bev_detections,
)
from benchmark.report import MethodResult

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

RESULTS = [
    MethodResult("upper-bound", "Upper-bound", True, False, False, 0.63, 0.60, 1_500_000),
    MethodResult("when2com", "When2com", False, True, False, 0.457, 0.417, 262_144),
    MethodResult("v2vnet", "V2VNet", False, True, False, 0.568, 0.507, 786_432),
    MethodResult("disconet", "DiscoNet", False, True, False, 0.603, 0.539, 262_144),
    MethodResult("disconet-16", "DiscoNet(16)", False, True, False, 0.585, 0.53, 16_384),
    MethodResult("lower-bound+late", "Lower-bound + late", False, False, True, 0.576, 0.542, 960),
    MethodResult("lower-bound", "Lower-bound", False, False, False, 0.458, 0.423, 0),
]


def _is_png(path) -> bool:
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def _count_colour(image: np.ndarray, rgb: tuple[float, float, float], tol: float = 0.12) -> int:
    return int((np.abs(image[..., :3] - np.array(rgb)) < tol).all(axis=-1).sum())


@pytest.fixture
def saved_figures(monkeypatch) -> list:
    """Every figure `benchmark.plots` saves during the test, in order (to read its artists)."""
    figures = []
    save = plots._save

    def keep(fig, out_path):
        figures.append(fig)
        return save(fig, out_path)

    monkeypatch.setattr(plots, "_save", keep)
    return figures


def _colour_at(fig, ax, x: float, y: float) -> np.ndarray:
    """RGB the drawn figure has at the data point (x, y) of `ax`."""
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0
    col, row = ax.transData.transform((x, y))
    return image[image.shape[0] - 1 - int(row), int(col)]


def test_ap_vs_bandwidth(tmp_path):
    out = plot_ap_vs_bandwidth(RESULTS, tmp_path / "plots" / "ap_vs_bandwidth.png")
    assert _is_png(out)
    image = imread(out)
    assert image.shape[1] > image.shape[0]  # two panels side by side
    # With one NaN the plot is still drawn.
    nan_row = MethodResult("x", "X", False, True, False, float("nan"), 0.1, 100)
    assert _is_png(plot_ap_vs_bandwidth([*RESULTS, nan_row], tmp_path / "nan.png"))
    assert _is_png(plot_ap_vs_bandwidth(RESULTS[-1:], tmp_path / "only_lower.png"))


def _overlapping(boxes: np.ndarray) -> list[tuple[int, int]]:
    """The pairs (i < j) of `boxes` that overlap."""
    i, j = np.nonzero(np.triu(boxes_overlap(boxes, boxes), k=1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def test_a_clear_label_stays_and_a_covering_one_takes_the_nearest_clear_place():
    """Boxes in pixels (x0, y0, x1, y1), y up; each label starts 5 px right of its dot."""
    bounds = (0.0, 0.0, 400.0, 300.0)
    marks = np.array([[96, 90, 104, 110], [196, 90, 204, 110]], dtype=float)  # two dots
    labels = np.array([[105, 100, 145, 110], [205, 100, 245, 110]], dtype=float)
    np.testing.assert_array_equal(place_labels(labels, marks, bounds, mirror_gap=5.0), labels)

    # a tall error bar 5 px right of the first dot: that label slides just past it (2 px)
    bar = np.array([[108, 20, 112, 180]], dtype=float)
    marks3 = np.concatenate([marks, bar])
    labels3 = np.concatenate([labels, [[120, 190, 150, 200]]])  # the bar's own label, clear
    placed = place_labels(labels3, marks3, bounds, mirror_gap=5.0)
    np.testing.assert_array_equal(placed[0], [114, 100, 154, 110])
    np.testing.assert_array_equal(placed[1:], labels3[1:])

    # ... unless that leaves the axes: then mirrored to the dot's left, 5 px clear of it
    narrow = (0.0, 0.0, 150.0, 300.0)
    placed = place_labels(labels3[[0, 2]], marks3[[0, 2]], narrow, mirror_gap=5.0)
    np.testing.assert_array_equal(placed[0], [55, 100, 95, 110])

    # the same boxes, the same places; a mark a label
    np.testing.assert_array_equal(
        place_labels(labels3, marks3, bounds, 5.0), place_labels(labels3, marks3, bounds, 5.0)
    )
    with pytest.raises(ValueError, match="3 labels for 2 marks"):
        place_labels(labels3, marks, bounds, 5.0)


def test_a_pile_of_labels_on_a_pile_of_dots_ends_clear_of_all():
    """Six rows on almost one spot (the crowd at ~131 kB): every label ends inside the axes,
    clear of every dot and bar and of every other label."""
    bounds = (0.0, 0.0, 600.0, 400.0)
    x = 300 + np.array([-6.0, 0.0, 6.0, 0.0, 3.0, -3.0])
    y = 200 + np.array([0.0, 2.0, -1.0, -20.0, 5.0, 8.0])
    marks = np.stack([x - 4, y - 15, x + 4, y + 15], axis=1)
    labels = np.stack([x + 5, y + 3, x + 65, y + 13], axis=1)
    placed = place_labels(labels, marks, bounds, mirror_gap=5.0)
    others = ~np.eye(len(placed), dtype=bool)
    assert not boxes_overlap(placed, marks).any()
    assert not (boxes_overlap(placed, placed) & others).any()
    assert (placed[:, 0] >= 0).all() and (placed[:, 2] <= 600).all()
    np.testing.assert_allclose(placed[:, 2] - placed[:, 0], 60.0)  # sizes kept
    np.testing.assert_allclose(placed[:, 3] - placed[:, 1], 10.0)


def test_ap_vs_bandwidth_labels_do_not_overlap():
    """Who2com and When2com send the same bytes and often score alike: their labels overlapped."""
    rows = [
        MethodResult(name, name, False, True, False, 0.785 + 0.001 * k, 0.60, 135_296)
        for k, name in enumerate(("When2com", "Who2com", "When2com*", "Who2com*"))
    ]
    rows.append(MethodResult("lower-bound", "Lower-bound", False, False, False, 0.75, 0.59, 0))
    fig = ap_vs_bandwidth_figure(rows)
    fig.canvas.draw()  # puts every annotation where it is drawn
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        labels = [t for t in ax.texts if t.get_text() in {r.label for r in rows[:4]}]
        assert sorted(t.get_text() for t in labels) == sorted(r.label for r in rows[:4])
        # the text alone: an Annotation's extent also holds its leader line
        boxes = np.array([Text.get_window_extent(t, renderer).extents for t in labels])
        assert not _overlapping(boxes), [t.get_text() for t in labels]


def test_ap_vs_bandwidth_labels_cover_no_dot_and_no_error_bar():
    """Seeds 7-14's means and spreads (session 60): DiscoNet, V2VNet (1 round) and When2com*
    crowd round 131 kB, next to V2VNet's long bar. Drawn, no label covers a dot, an error bar
    or another label, and every label is inside its axes; a moved one keeps a line to its dot."""

    def row(method, label, ap50, ap70, nbytes, sd50, sd70):
        return MethodResult(method, label, False, True, False, ap50, ap70, nbytes), (sd50, sd70)

    rows_spread = [
        row("upper-bound", "Upper-bound", 0.961, 0.872, 191_648, 0.003, 0.008),
        row("lower-bound+late", "Lower-bound + late", 0.939, 0.842, 216, 0.006, 0.020),
        row("v2vnet", "V2VNet", 0.922, 0.786, 393_216, 0.007, 0.024),
        row("disconet", "DiscoNet", 0.921, 0.785, 131_072, 0.006, 0.015),
        row("when2com*", "When2com*", 0.893, 0.771, 135_296, 0.021, 0.021),
        row("v2vnet-1-round", "V2VNet (1 round)", 0.921, 0.783, 131_072, 0.010, 0.018),
        row("lower-bound", "Lower-bound", 0.831, 0.709, 0, 0.008, 0.012),
    ]
    rows = [r for r, _ in rows_spread]
    fig = ap_vs_bandwidth_figure(rows, [e for _, e in rows_spread])
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    names = {r.label for r in rows if r.bytes_per_frame > 0}
    radius = np.sqrt(46) / 2 * fig.dpi / 72
    for ax in fig.axes:
        obstacles = []
        for c in ax.collections:
            if isinstance(c, LineCollection):  # the error bars
                for seg in c.get_segments():
                    (x, y0), (_, y1) = ax.transData.transform(seg)
                    obstacles.append([x - 1, min(y0, y1), x + 1, max(y0, y1)])
            else:  # a dot
                x, y = ax.transData.transform(c.get_offsets()[0])
                obstacles.append([x - radius, y - radius, x + radius, y + radius])
        texts = [t for t in ax.texts if t.get_text() in names]
        assert sorted(t.get_text() for t in texts) == sorted(names)
        boxes = np.array([Text.get_window_extent(t, renderer).extents for t in texts])
        assert len(obstacles) == 2 * len(names)
        assert not boxes_overlap(boxes, np.array(obstacles)).any()
        assert not (boxes_overlap(boxes, boxes) & ~np.eye(len(boxes), dtype=bool)).any()
        x0, y0, x1, y1 = ax.bbox.extents
        assert (boxes[:, 0] >= x0).all() and (boxes[:, 2] <= x1).all()
        assert (boxes[:, 1] >= y0).all() and (boxes[:, 3] <= y1).all()
        moved = [t for t in texts if t.arrow_patch is not None]
        assert moved, "the crowd at 131 kB moves some label"
        assert "Upper-bound" not in {t.get_text() for t in moved}  # a clear one stays


def test_kd_gain_bars(tmp_path):
    def row(key, ap50, ap70):
        label = key.replace("-nokd", " w/o KD").replace("-kd", " w/ KD")
        return MethodResult("sum", label, False, True, False, ap50, ap70, 4096, {"row": key})

    rows = [
        row("sum-nokd", 0.557, 0.509),
        row("disconet-nokd", 0.572, 0.523),
        row("sum-kd", 0.544, float("nan")),  # a NaN bar is left out, the rest drawn
        row("disconet-kd", 0.603, 0.539),
    ]
    out = plot_kd_gain(rows, tmp_path / "kd_gain.png")
    assert _is_png(out)
    image = imread(out)
    assert image.shape[1] > image.shape[0]
    assert _count_colour(image, (0x31 / 255, 0x82 / 255, 0xBD / 255), tol=0.03) > 500  # w/ KD bars
    with pytest.raises(ValueError, match="trained both without and with KD"):
        plot_kd_gain(RESULTS, tmp_path / "none.png")


def test_bev_detections_draw_green_truth_and_red_predictions(tmp_path):
    occupancy = np.zeros((13, 256, 256), dtype=np.float32)
    rng = np.random.default_rng(0)
    occupancy[rng.integers(0, 13, 3000), rng.integers(0, 256, 3000), rng.integers(0, 256, 3000)] = 1
    gt = np.array([[10.0, 5.0, 2.0, 4.5, 0.3], [-15.0, -8.0, 2.0, 5.0, 1.2]])
    pred = np.array([[10.3, 5.1, 2.0, 4.4, 0.35]])
    out = render_bev_detections(
        tmp_path / "bev.png", occupancy=occupancy, gt_boxes=gt, pred_boxes=pred,
        pred_scores=np.array([0.91]), title="agent 1",
    )  # fmt: skip
    assert _is_png(out)
    image = imread(out)
    green = _count_colour(image, (0x1A / 255, 0x9E / 255, 0x3A / 255))
    red = _count_colour(image, (0xD6 / 255, 0x27 / 255, 0x28 / 255))
    assert green > 50 and red > 20
    # Points instead of a grid, no predictions.
    pts = rng.uniform(-30, 30, (500, 5))
    assert _is_png(
        render_bev_detections(
            tmp_path / "pts.png", points=pts, gt_boxes=gt, pred_boxes=np.zeros((0, 5))
        )
    )
    with pytest.raises(ValueError, match="pred_scores"):
        render_bev_detections(
            tmp_path / "x.png", gt_boxes=gt, pred_boxes=pred, pred_scores=np.ones(3)
        )


def test_bev_detections_show_what_the_partners_add(tmp_path):
    """The holistic grid's cells the own scan leaves empty are light blue, the partners blue
    triangles, the cars only partners see dashed; without them the picture has no blue."""
    own = np.zeros((64, 64), dtype=np.uint8)
    own[:, :20] = 1
    everyone = own.copy()
    everyone[:, 40:] = 1  # only the partners' points reach the right third
    gt = np.array([[-20.0, 0.0, 2.0, 4.5, 0.0], [20.0, 0.0, 2.0, 4.5, 0.0]])
    kwargs = dict(gt_boxes=gt, pred_boxes=np.zeros((0, 5)), occupancy=own)
    plain = imread(render_bev_detections(tmp_path / "plain.png", **kwargs))
    shown = imread(
        render_bev_detections(
            tmp_path / "partners.png", partner_occupancy=everyone,
            partner_positions={"2": (25.0, 10.0)}, gt_others_only=np.array([False, True]),
            **kwargs,
        )
    )  # fmt: skip
    light_blue = (0x8F / 255, 0xC1 / 255, 0xE3 / 255)
    blue = (0x1F / 255, 0x5F / 255, 0xA8 / 255)
    assert _count_colour(plain, light_blue, 0.05) == 0 and _count_colour(plain, blue, 0.05) == 0
    assert _count_colour(shown, light_blue, 0.05) > 5000  # a third of the axes
    assert _count_colour(shown, blue, 0.05) > 10  # the partner's triangle and its name
    grey = (0.45, 0.45, 0.45)
    own_cells = _count_colour(plain, grey, 0.03)  # the own scan stays as it was (+ legend)
    assert own_cells > 5000 and abs(_count_colour(shown, grey, 0.03) - own_cells) < 0.01 * own_cells
    # the hidden car's box (right, below the legend) is dashed: fewer green pixels than solid
    green = (0x1A / 255, 0x9E / 255, 0x3A / 255)
    height, width = shown.shape[:2]
    band = (slice(int(0.35 * height), int(0.65 * height)), slice(width // 2, width))
    assert 0 < _count_colour(shown[band], green) < 0.8 * _count_colour(plain[band], green)
    with pytest.raises(ValueError, match="gt_others_only has 1 values for 2 boxes"):
        render_bev_detections(tmp_path / "x.png", gt_others_only=np.array([True]), **kwargs)
    with pytest.raises(ValueError, match=r"partner_occupancy's grid \(32, 32\)"):
        render_bev_detections(tmp_path / "x.png", partner_occupancy=np.ones((32, 32)), **kwargs)


def test_bev_cells_are_coloured_where_their_points_are(tmp_path, saved_figures):
    """Each cell gets its owner's colour at its own place: the (C, H, W) grids collapsed over
    the heights, [row = y, col = x]; empty cells stay white; without an own grid every cell of
    the holistic one is the partners'."""
    own = np.zeros((3, 32, 32), dtype=np.uint8)
    own[2, :16, :10] = 1  # y < 0, x < -12 m, in the top height slice only
    everyone = own.copy()
    everyone[0, 16:, 20:] = 1  # y > 0, x > 8 m: only the partners' points, the lowest slice
    kwargs = dict(gt_boxes=np.zeros((0, 5)), pred_boxes=np.zeros((0, 5)))
    render_bev_detections(
        tmp_path / "both.png", occupancy=own, partner_occupancy=everyone, **kwargs
    )
    render_bev_detections(tmp_path / "partners.png", partner_occupancy=everyone, **kwargs)
    render_bev_detections(tmp_path / "own.png", occupancy=own, **kwargs)
    both, partners_only, own_only = ((fig, fig.axes[0]) for fig in saved_figures)
    grey, light_blue, white = to_rgb(OWN_CELL_COLOUR), to_rgb(PARTNER_CELL_COLOUR), (1, 1, 1)
    for (fig, ax), expected in (
        (both, {(-22, -16): grey, (22, 16): light_blue, (22, -16): white, (-22, 16): white}),
        (partners_only, {(-22, -16): light_blue, (22, 16): light_blue, (22, -16): white}),
        (own_only, {(-22, -16): grey, (22, 16): white, (-22, 16): white}),
    ):
        for (x, y), rgb in expected.items():
            np.testing.assert_allclose(_colour_at(fig, ax, x, y), rgb, atol=0.02, err_msg=(x, y))


def test_bev_legend_counts_names_and_stands_beside_the_axes(tmp_path, saved_figures):
    """The legend counts the solid and the dashed ground truth apart, names the partners once
    (one partner or more), the two cell colours only where partners' cells are drawn, and stands
    right of the axes; the partners' triangles are at their (x, y); no legend for the ego alone."""
    gt = np.array([[-20.0, 0.0, 2.0, 4.5, 0.0], [20.0, 0.0, 2.0, 4.5, 0.0], [0, 20, 2, 4.5, 0]])
    kwargs = dict(
        gt_boxes=gt, pred_boxes=gt[:1] + 0.2, occupancy=np.ones((8, 8)),
        partner_positions={"2": (25.0, 10.0), "3": (-5.0, 20.0)},
        gt_others_only=np.array([False, True, True]),
    )  # fmt: skip
    render_bev_detections(tmp_path / "a.png", partner_occupancy=np.ones((8, 8)), **kwargs)
    one_partner = {**kwargs, "partner_positions": {"2": (25.0, 10.0)}}
    render_bev_detections(tmp_path / "b.png", **one_partner)  # "+ late": no partners' cells
    render_bev_detections(tmp_path / "c.png", gt_boxes=gt[:0], pred_boxes=gt[:0])
    cells, late, empty = saved_figures
    ax = cells.axes[0]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts == [
        "ground truth (1)",
        "ground truth only partners see (2)",
        "prediction (1)",
        "this agent",
        "partners",
        "partners' points",
        "own points",
    ]
    assert [t.get_text() for t in late.axes[0].get_legend().get_texts()] == texts[:5]
    assert empty.axes[0].get_legend() is None
    marks = [
        (line.get_xdata()[0], line.get_ydata()[0])
        for line in ax.get_lines()
        if to_rgb(line.get_color()) == to_rgb(PARTNER_COLOUR)
    ]
    assert marks == [(25.0, 10.0), (-5.0, 20.0)]
    cells.canvas.draw()
    renderer = cells.canvas.get_renderer()
    assert ax.get_legend().get_window_extent(renderer).x0 > ax.get_window_extent(renderer).x1


def test_edge_weights(tmp_path):
    h = w = 32
    logits = np.stack(
        [np.linspace(0, 3, w)[None, :].repeat(h, 0), np.zeros((h, w)), np.ones((h, w))]
    )
    weights = np.exp(logits) / np.exp(logits).sum(axis=0)
    out = plot_edge_weights(tmp_path / "edge.png", weights, agent_labels=["1", "2", "3"])
    assert _is_png(out)
    image = imread(out)
    assert image.shape[1] > 2 * image.shape[0]  # three panels in a row
    with pytest.raises(ValueError, match="agent_labels"):
        plot_edge_weights(tmp_path / "bad.png", weights, agent_labels=["1"])
    with pytest.raises(ValueError, match=r"\(A, h, w\)"):
        plot_edge_weights(tmp_path / "bad.png", weights[0])
    # with the agents' positions each panel marks the ego (black) and its sender (white)
    positions = np.array([[0.0, 0.0], [20.0, 20.0], [-20.0, 10.0]])
    marked = imread(plot_edge_weights(tmp_path / "marked.png", weights, agent_positions=positions))
    white, black = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    panels = imread(out)
    assert _count_colour(marked, white, 0.02) > _count_colour(panels, white, 0.02) + 20
    assert _count_colour(marked, black, 0.1) > _count_colour(panels, black, 0.1) + 20
    with pytest.raises(ValueError, match=r"agent_positions must have shape \(3, 2\)"):
        plot_edge_weights(tmp_path / "bad.png", weights, agent_positions=positions[:2])


def test_edge_weight_panels_mark_the_receiver_black_and_their_own_sender_white(
    tmp_path, saved_figures
):
    """Panel j: a black triangle at the receiver i (the origin), a white one at j's (x, y), none
    on i's own panel; a sender beyond the grid leaves the panel's extent as it is."""
    weights = np.full((3, 16, 16), 1 / 3)
    positions = np.array([[0.0, 0.0], [20.0, -12.0], [50.0, 10.0]])  # agent 3: off the grid
    plot_edge_weights(tmp_path / "w.png", weights, agent_positions=positions)
    (fig,) = saved_figures
    panels = fig.axes[:3]  # then the colour bar's
    for k, ax in enumerate(panels):
        marks = {
            colour: [(line.get_xdata()[0], line.get_ydata()[0])
                     for line in ax.get_lines() if to_rgb(line.get_color()) == rgb]
            for colour, rgb in (("black", (0, 0, 0)), ("white", (1, 1, 1)))
        }  # fmt: skip
        assert marks["black"] == [(0.0, 0.0)], k
        assert marks["white"] == ([] if k == 0 else [tuple(positions[k])]), k
        assert ax.get_xlim() == (-32.0, 32.0) and ax.get_ylim() == (-32.0, 32.0), k


def test_precision_recall(tmp_path):
    rng = np.random.default_rng(1)
    gt = [
        np.column_stack(
            [
                rng.uniform(-20, 20, (8, 2)),
                np.full((8, 1), 2.0),
                np.full((8, 1), 4.5),
                np.zeros((8, 1)),
            ]
        )
    ]
    boxes = np.vstack([gt[0][:6] + [0.2, 0.1, 0, 0, 0.05], gt[0][:3] + [15, 0, 0, 0, 0]])
    dets = [(boxes, rng.uniform(0.7, 1.0, len(boxes)))]
    curves = {
        "IoU 0.5": precision_recall_curve(dets, gt, 0.5),
        "IoU 0.7": precision_recall_curve(dets, gt, 0.7),
        "nothing": precision_recall_curve([(np.zeros((0, 5)), np.zeros(0))], gt, 0.5),
    }
    assert _is_png(plot_precision_recall(curves, tmp_path / "pr.png"))


def test_ap_vs_bandwidth_draws_each_sending_row_on_a_log_axis_and_the_silent_ones_as_lines():
    """Per panel: a log bytes axis, one dot (and label) per row that sends with a defined AP,
    a dashed line at each 0-byte row's AP, and an AP range that shows every point."""
    nan_row = MethodResult("x", "X", False, True, False, float("nan"), 0.2, 100)
    fig = ap_vs_bandwidth_figure([*RESULTS, nan_row])
    sending = [r for r in RESULTS if r.bytes_per_frame > 0]
    for ax, key in zip(fig.axes, ("ap_50", "ap_70"), strict=True):
        assert ax.get_xscale() == "log"
        shown = sending + ([nan_row] if key == "ap_70" else [])
        dots = {float(c.get_offsets()[0][1]): float(c.get_offsets()[0][0]) for c in ax.collections}
        assert sorted(dots) == sorted(100 * getattr(r, key) for r in shown)
        # each dot at its bytes; When2com and DiscoNet send the same, so they stand side by
        # side, in row order, as far either side of their bytes on the log axis
        apart = 10**DODGE_DECADES
        for r in shown:
            at = dots[100 * getattr(r, key)]
            if r.method == "when2com":
                assert at == pytest.approx(r.bytes_per_frame / apart**0.5)
            elif r.method == "disconet":
                assert at == pytest.approx(r.bytes_per_frame * apart**0.5)
            else:
                assert at == r.bytes_per_frame
        labels = {t.get_text() for t in ax.texts if not t.get_text().startswith(" ")}
        assert labels == {r.label for r in shown}
        lines = [line.get_ydata()[0] for line in ax.get_lines()]
        assert lines == pytest.approx([100 * getattr(RESULTS[-1], key)])  # the lower-bound
        low, high = ax.get_ylim()
        aps = [100 * getattr(r, key) for r in [*RESULTS, nan_row] if not np.isnan(getattr(r, key))]
        assert low <= min(aps) - 5 and max(aps) + 5 <= high and high - low < 70


def _drawn_styles(rows: list[MethodResult]) -> dict[str, tuple[tuple[float, ...], bytes]]:
    """Each sending row's label -> (its dot's colour, its marker's path vertices), as drawn."""
    fig = ap_vs_bandwidth_figure(rows)
    fig.canvas.draw()
    ax = fig.axes[0]
    dots = [c for c in ax.collections if not isinstance(c, LineCollection)]
    styles = {}
    for dot in dots:
        (x, y), colour = dot.get_offsets()[0], tuple(dot.get_facecolor()[0])
        (label,) = [t for t in ax.texts if getattr(t, "xy", None) == (x, y)]
        styles[label.get_text()] = (colour, dot.get_paths()[0].vertices.round(3).tobytes())
    return styles


def test_a_method_looks_the_same_whatever_rows_are_beside_it():
    """Colours followed row order: with DiscoNet(16) beside them, V2VNet and DiscoNet changed
    colour between the seeds pictures of sessions 60 and 61."""
    mine = MethodResult("my-method", "Mine", False, True, False, 0.58, 0.5, 4_096)
    first = _drawn_styles(RESULTS[:4])
    second = _drawn_styles([RESULTS[4], mine, *RESULTS[2:4], RESULTS[0]])
    for label in ("Upper-bound", "V2VNet", "DiscoNet"):
        assert first[label] == second[label], label
    assert len(set(second.values())) == len(second)  # rows of one picture stay apart
    assert first["DiscoNet"][0] == pytest.approx((*to_rgb("C3"), 1.0))


def test_rows_without_a_style_of_their_own_take_pairs_no_row_has():
    keys = ["disconet", "sum-kd", "upper-bound", "sum-nokd", *(f"r{k}" for k in range(60))]
    styles = plots.row_styles(keys)
    assert (
        styles[0] == plots.ROW_STYLES["disconet"] and styles[2] == plots.ROW_STYLES["upper-bound"]
    )
    assert styles[1] == ("C1", "o") and styles[3] == ("C2", "o")  # C0 and C3 circles are taken
    assert len(set(styles[:50])) == 50  # 50 colour-marker pairs before any comes round again
    assert plots.ROW_STYLES["disconet"] not in styles[1:2] + styles[3:]


def test_ap_vs_bandwidth_has_a_panel_for_each_scored_threshold() -> None:
    """Rows scored at (0.3, 0.5, 0.7) get three panels, rows scored at 0.5 alone one; before,
    the figure always drew AP@0.5 and AP@0.7 (an empty panel for a run without 0.7)."""

    def at(row: MethodResult, aps: dict[str, float]) -> MethodResult:
        return MethodResult(**{**row.__dict__, "extra": {"ap": aps}})

    three = [at(r, {"0.3": 0.9, "0.5": r.ap_50, "0.7": r.ap_70}) for r in RESULTS]
    fig = ap_vs_bandwidth_figure(three)
    assert [ax.get_title() for ax in fig.axes] == [
        "(a) AP@IoU 0.3", "(b) AP@IoU 0.5", "(c) AP@IoU 0.7"
    ]  # fmt: skip
    one = [at(r, {"0.5": r.ap_50}) for r in RESULTS]
    assert [ax.get_title() for ax in ap_vs_bandwidth_figure(one, [(0.01,)] * len(one)).axes] == [
        "(a) AP@IoU 0.5"
    ]
    with pytest.raises(ValueError, match="spread needs 1 values a row"):
        ap_vs_bandwidth_figure(one, [(0.01, 0.02)] * len(one))


def test_a_crop_off_the_agent_is_drawn_where_it_is(tmp_path, saved_figures):
    """`--set grid.x_range_m=(-16,48)`: the grid, the axes and the heat maps cover [-16, 48],
    not [-32, 32] (16 m off before, and cars beyond x = 32 m cut off)."""
    crop = (-16.0, 48.0, -16.0, 48.0)
    gt = np.array([[40.0, 30.0, 2.0, 4.5, 0.0]])  # outside [-32, 32]^2, inside the crop
    render_bev_detections(
        tmp_path / "bev.png", gt_boxes=gt, pred_boxes=np.zeros((0, 5)),
        occupancy=np.ones((16, 16)), extent_m=crop,
    )  # fmt: skip
    plot_edge_weights(tmp_path / "w.png", np.full((2, 4, 4), 0.5), extent_m=crop,
                      agent_positions=np.array([[0.0, 0.0], [40.0, 30.0]]))  # fmt: skip
    bev, weights = saved_figures
    for ax in (bev.axes[0], *weights.axes[:2]):
        assert ax.get_xlim() == (-16.0, 48.0) and ax.get_ylim() == (-16.0, 48.0)
        assert tuple(ax.get_images()[0].get_extent()) == crop
    with pytest.raises(ValueError, match=r"extent_m must be a half-width > 0 or \(x_min"):
        render_bev_detections(tmp_path / "x.png", gt_boxes=gt, pred_boxes=gt, extent_m=(1, 0, 0, 1))
    with pytest.raises(ValueError, match="extent_m must be > 0, got 0"):
        plot_edge_weights(tmp_path / "x.png", np.full((2, 4, 4), 0.5), extent_m=0)


def test_the_axis_says_when_dots_of_the_same_bytes_stand_apart() -> None:
    """DiscoNet and When2com both send 262,144 B and were drawn at different x with no word of
    why (a plugin audit's picture); a figure without such rows keeps the plain label."""
    shared = ap_vs_bandwidth_figure(RESULTS).axes[0].get_xlabel()
    assert shared.endswith(
        "\ndots of rows that send the same bytes stand a little apart around them"
    )
    alone = [r for r in RESULTS if r.method != "when2com"]
    assert ap_vs_bandwidth_figure(alone).axes[0].get_xlabel() == (
        "communication volume: bytes one agent sends per frame (log scale)"
    )
