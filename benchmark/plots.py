"""Pictures of a benchmark run: AP against bandwidth (paper Fig. 5), BEV detections with ground
truth, DiscoNet's matrix-valued edge weights as heat maps (paper Fig. 4).

Uses matplotlib's object API with the Agg canvas (no pyplot, no global backend state, no display
needed); every PNG is written atomically. BEV pictures follow the grid convention of
`models.bev_geometry`: x (forward) to the right, y (left) up, grids indexed `[row = y, col = x]`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Polygon
from matplotlib.ticker import FuncFormatter, LogLocator

from benchmark.evaluate import PrecisionRecall
from benchmark.label_layout import place_labels
from benchmark.report import (
    MethodResult,
    ap_at,
    iou_names,
    kd_pairs,
    row_key,
    scored_thresholds,
    signed,
)
from benchmark.rotated_iou import as_boxes
from sim.geometry import bev_box_corners
from v2xsim.files import atomic_output

GT_COLOUR = "#1a9e3a"  # green
PRED_COLOUR = "#d62728"  # red
OWN_CELL_COLOUR = "0.45"  # grey: cells the agent's own points occupy
PARTNER_CELL_COLOUR = "#8fc1e3"  # light blue: cells only the partners' points occupy
PARTNER_COLOUR = "#1f5fa8"  # blue: the partners' positions
DPI = 120
COLOURS = tuple(f"C{k}" for k in range(10))
MARKERS = "osD^v"
#: one colour and marker per row of the paper's Table 1, so that a method looks the same in every
#: picture whatever rows are beside it; other rows (ablations, compressions, your own methods)
#: take, in row order, the first pairs no other row of the same picture has (`row_styles`)
ROW_STYLES: dict[str, tuple[str, str]] = {
    "upper-bound": ("C0", "o"),
    "upper-bound+late": ("C0", "s"),
    "v2vnet": ("C1", "o"),
    "v2vnet-zero-state": ("C1", "s"),
    "when2com-pose-aware": ("C2", "o"),
    "when2com": ("C2", "s"),
    "disconet": ("C3", "o"),
    "who2com-pose-aware": ("C4", "o"),
    "who2com": ("C4", "s"),
    "lower-bound+late": ("C7", "o"),
}


def _save(fig: Figure, out_path: Path) -> Path:
    out = Path(out_path)
    FigureCanvasAgg(fig)
    with atomic_output(out) as f:
        fig.savefig(f, format="png", dpi=DPI, bbox_inches="tight")
    return out


def _decimal_bytes(value: float) -> str:
    """Tick label of a power of ten: '100 B', '1 kB', '10 MB' (decimal prefixes)."""
    for factor, unit in ((1e9, "GB"), (1e6, "MB"), (1e3, "kB")):
        if value >= factor:
            return f"{value / factor:g} {unit}"
    return f"{value:g} B"


#: the AP-against-bandwidth dots' marker area (points²) and error-bar cap length (points)
DOT_AREA_PT2 = 46
CAP_PT = 3
#: where a dot's label starts: right of and above the dot (points)
LABEL_OFFSET_PT = (5, 4)


def _mark_boxes(fig: Figure, ax, marks: Sequence[tuple[float, float, float]]) -> np.ndarray:
    """Display boxes of the (x, y, error) dots with their error bars and caps, as drawn."""
    radius = math.sqrt(DOT_AREA_PT2) / 2 * fig.dpi / 72.0
    half_width = max(radius, CAP_PT * fig.dpi / 72.0)
    boxes = []
    for x, y, err in marks:
        err = err if math.isfinite(err) and err > 0 else 0.0
        (px, py), (_, low), (_, high) = ax.transData.transform([(x, y), (x, y - err), (x, y + err)])
        boxes.append(
            (px - half_width, min(low, py - radius), px + half_width, max(high, py + radius))
        )
    return np.array(boxes, dtype=float).reshape(-1, 4)


def _annotate_at(fig: Figure, ax, text, box: Sequence[float]):
    """`text` again, its lower-left corner at the display point `box[:2]`, with a thin line
    back to its dot."""
    px, py = ax.transData.transform(text.xy)
    colour = text.get_color()
    text.remove()
    return ax.annotate(
        text.get_text(), text.xy, xytext=((box[0] - px) * 72.0 / fig.dpi, (box[1] - py) * 72.0 / fig.dpi),
        textcoords="offset points", fontsize=text.get_fontsize(), color=colour, ha="left", va="bottom",
        arrowprops={"arrowstyle": "-", "lw": 0.5, "color": colour, "shrinkA": 0, "shrinkB": 3},
    )  # fmt: skip


def _place_labels(
    fig: Figure, ax, labels: Sequence, marks: Sequence[tuple[float, float, float]]
) -> None:
    """Moves the annotations `labels` of `ax` (one a dot, `marks` its (x, y, error)) where none
    covers a dot, an error bar or another label (`place_labels`); each moved one gets a thin
    line back to its dot."""
    if not labels:
        return
    renderer = fig.canvas.get_renderer()
    boxes = np.array([t.get_window_extent(renderer).extents for t in labels])  # no arrows yet
    gap = LABEL_OFFSET_PT[0] * fig.dpi / 72.0
    places = place_labels(boxes, _mark_boxes(fig, ax, marks), ax.bbox.extents, mirror_gap=gap)
    for text, box, place in zip(labels, boxes, places, strict=True):
        if np.abs(place - box).max() >= 0.5:
            _annotate_at(fig, ax, text, place)


def plot_ap_vs_bandwidth(
    results: Sequence[MethodResult],
    out_path: Path,
    spread: Sequence[tuple[float, ...]] | None = None,
    note: str = "",
) -> Path:
    """AP against bytes per frame on a log x-axis, as paper Fig. 5: a panel for each IoU
    threshold the rows were scored at (`report.scored_thresholds`: AP@0.5 and AP@0.7 by default).

    Methods that send nothing (the lower-bound) are dashed horizontal lines; every other method
    is a dot with its label, each label where it covers no dot, error bar or other label
    (`benchmark.label_layout`), dots of rows that send the same bytes a little apart around
    them (`DODGE_DECADES`). Rows with a NaN AP are left out of that panel. `spread` (a value a
    panel for each row, fractions, e.g. the standard deviation over seeds) draws each
    dot's error bar and each line's band (NaN: none); `note` is added to the panels' titles,
    e.g. "mean ± sd over 8 seeds".
    """
    fig = ap_vs_bandwidth_figure(results, spread, note)
    return _save(fig, out_path)


#: rows that send the same bytes stand this far apart on the log axis (decades), around it
DODGE_DECADES = 0.08


def _dodged_bytes(rows: Sequence[MethodResult]) -> list[float]:
    """Where each row's dot stands on the bytes axis: at its bytes, or, where rows send the
    same bytes (DiscoNet and a V2VNet pinned to one round), side by side around them, in row
    order, so that no dot hides another."""
    groups: dict[int, list[int]] = {}
    for k, r in enumerate(rows):
        groups.setdefault(r.bytes_per_frame, []).append(k)
    x = [float(r.bytes_per_frame) for r in rows]
    for nbytes, members in groups.items():
        for j, k in enumerate(members):
            x[k] = nbytes * 10 ** (DODGE_DECADES * (j - (len(members) - 1) / 2))
    return x


def row_styles(keys: Sequence[str]) -> list[tuple[str, str]]:
    """(colour, marker) for each row key of one picture: `ROW_STYLES`' own for its rows, and for
    the others, in order, the pairs (each colour with circles, then with squares, ...) that no
    row of the picture has, coming round again after the 50th."""
    pairs = [(c, m) for m in MARKERS for c in COLOURS]
    taken = {ROW_STYLES[k] for k in keys if k in ROW_STYLES}
    free = [p for p in pairs if p not in taken]
    others = itertools.cycle(free)
    return [ROW_STYLES[k] if k in ROW_STYLES else next(others) for k in keys]


def ap_vs_bandwidth_figure(
    results: Sequence[MethodResult],
    spread: Sequence[tuple[float, ...]] | None = None,
    note: str = "",
) -> Figure:
    """The figure `plot_ap_vs_bandwidth` writes."""
    thresholds = scored_thresholds(results)
    if spread is not None and len(spread) != len(results):
        raise ValueError(f"spread has {len(spread)} pairs for {len(results)} rows; give one a row")
    if spread is not None and any(len(e) != len(thresholds) for e in spread):
        raise ValueError(
            f"spread needs {len(thresholds)} values a row, one for each IoU threshold "
            f"{iou_names(thresholds)}"
        )
    errors = list(spread) if spread is not None else [(math.nan,) * len(thresholds)] * len(results)
    fig = Figure(figsize=(5.5 * len(thresholds), 4.6), dpi=DPI)
    FigureCanvasAgg(fig)
    sending = [(r, e) for r, e in zip(results, errors, strict=True) if r.bytes_per_frame > 0]
    silent = [(r, e) for r, e in zip(results, errors, strict=True) if r.bytes_per_frame <= 0]
    if sending:
        lo = min(r.bytes_per_frame for r, _ in sending)
        hi = max(r.bytes_per_frame for r, _ in sending)
        x_range = (
            10 ** (math.floor(math.log10(lo)) - 0.3),
            10 ** (math.ceil(math.log10(hi)) + 0.3),
        )
    else:
        x_range = (1.0, 1e6)
    styles = row_styles([row_key(r) for r, _ in sending])
    x_at = _dodged_bytes([r for r, _ in sending])
    xlabel = "communication volume: bytes one agent sends per frame (log scale)"
    if len({r.bytes_per_frame for r, _ in sending}) < len(sending):  # said, not only drawn
        xlabel += "\ndots of rows that send the same bytes stand a little apart around them"
    panels = []
    for panel, threshold in enumerate(thresholds):
        name = f"AP@IoU {threshold:g}"
        ax = fig.add_subplot(1, len(thresholds), panel + 1)
        ax.set_xscale("log")
        ax.set_xlim(*x_range)
        for r, row_errors in silent:
            ap, err = ap_at(r, threshold), row_errors[panel]
            if math.isnan(ap):
                continue
            ax.axhline(100 * ap, ls="--", color="0.35", lw=1.2)
            if math.isfinite(err) and err > 0:
                ax.axhspan(100 * (ap - err), 100 * (ap + err), color="0.35", alpha=0.12, lw=0)
            ax.text(
                x_range[0] * 1.3, 100 * ap, f" {r.label} (0 B)", va="bottom", fontsize=8,
                color="0.25",
            )  # fmt: skip
        labels, marks = [], []
        for k, (r, row_errors) in enumerate(sending):
            ap = ap_at(r, threshold)
            if math.isnan(ap):
                continue
            colour, marker = styles[k]
            x = x_at[k]
            ax.scatter([x], [100 * ap], s=DOT_AREA_PT2, color=colour, marker=marker, zorder=3)
            err = row_errors[panel]
            if math.isfinite(err) and err > 0:
                ax.errorbar(
                    [x], [100 * ap], yerr=[100 * err], fmt="none",
                    ecolor=colour, elinewidth=1.2, capsize=CAP_PT, zorder=2,
                )  # fmt: skip
            labels.append(ax.annotate(
                r.label, (x, 100 * ap), xytext=LABEL_OFFSET_PT, textcoords="offset points",
                fontsize=8, color=colour,
            ))  # fmt: skip
            marks.append((x, 100 * ap, 100 * err))
        panels.append((ax, labels, marks))
        aps = [100 * ap_at(r, threshold) for r in results if not math.isnan(ap_at(r, threshold))]
        if aps:
            ax.set_ylim(max(0.0, min(aps) - 8), min(100.0, max(aps) + 8))
        ax.xaxis.set_major_locator(LogLocator(base=10))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _decimal_bytes(v)))
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{name} (%)")
        ax.set_title(f"({chr(ord('a') + panel)}) {name}" + (f", {note}" if note else ""))
        ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    for ax, labels, marks in panels:  # after the layout: it fixes where the dots are drawn
        _place_labels(fig, ax, labels, marks)
    return fig


def plot_kd_gain(results: Sequence[MethodResult], out_path: Path) -> Path:
    """Paper Table 3 as bars: AP@0.5 and AP@0.7 of each strategy without and with KD
    (`report.kd_pairs`), the gain printed over each pair."""
    pairs = kd_pairs(results)
    if not pairs:
        raise ValueError("no network was trained both without and with KD (rows *-nokd, *-kd)")
    names = [off.label.removesuffix(" w/o KD") for off, _ in pairs]
    x = np.arange(len(pairs))
    fig = Figure(figsize=(max(5.0, 0.95 * len(pairs)) * 2, 4.2))
    for k, (attr, title) in enumerate((("ap_50", "(a) AP@IoU 0.5"), ("ap_70", "(b) AP@IoU 0.7"))):
        ax = fig.add_subplot(1, 2, k + 1)
        off = np.array([100 * getattr(o, attr) for o, _ in pairs])
        on = np.array([100 * getattr(w, attr) for _, w in pairs])
        ax.bar(x - 0.2, off, 0.4, label="w/o KD", color="#9ecae1")
        ax.bar(x + 0.2, on, 0.4, label="w/ KD", color="#3182bd")
        finite = np.concatenate([off, on])
        finite = finite[np.isfinite(finite)]
        low = max(0.0, float(finite.min()) - 5) if finite.size else 0.0
        high = float(finite.max()) + 3 if finite.size else 100.0
        ax.set_ylim(low, high)
        for xi, a, b in zip(x, off, on, strict=True):
            if np.isfinite(a) and np.isfinite(b):
                ax.text(xi, max(a, b) + 0.4, signed(float(b - a)), ha="center", fontsize=8)
        ax.set_xticks(x, names, rotation=20, ha="right")
        ax.set_ylabel(f"{title[4:]} (%)")
        ax.set_title(title)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("Collaboration strategies without and with KD (gain over each pair)")
    fig.tight_layout()
    return _save(fig, out_path)


def plot_precision_recall(curves: Mapping[str, PrecisionRecall], out_path: Path) -> Path:
    """Precision against recall, one line per labelled curve (`evaluate.precision_recall_curve`),
    with its AP in the legend."""
    fig = Figure(figsize=(5.6, 4.6))
    ax = fig.add_subplot(1, 1, 1)
    for label, curve in curves.items():
        if curve.recall.size and not np.isnan(curve.recall).all():
            recall = np.concatenate([[0.0], curve.recall])
            precision = np.concatenate([[curve.precision[0]], curve.precision])
            ax.plot(recall, precision, lw=1.4, label=f"{label} (AP {100 * curve.ap:.1f})")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.grid(True, alpha=0.3)
    if ax.lines:
        ax.legend(loc="lower left", fontsize=8)
    return _save(fig, out_path)


def _draw_boxes(
    ax,
    boxes: np.ndarray,
    colour: str,
    scores: np.ndarray | None,
    label: str,
    linestyle: str | tuple = "-",
) -> None:
    corners = bev_box_corners(boxes)  # (N, 4, 2), counter-clockwise; corners 0, 1 are the front
    for k, quad in enumerate(corners):
        ax.add_patch(
            Polygon(
                quad,
                closed=True,
                fill=False,
                edgecolor=colour,
                lw=1.3,
                linestyle=linestyle,
                label=label if k == 0 else None,
            )
        )
        front = quad[:2].mean(axis=0)
        ax.plot([boxes[k, 0], front[0]], [boxes[k, 1], front[1]], color=colour, lw=1.0)
        if scores is not None:
            ax.text(quad[1, 0], quad[1, 1], f"{scores[k]:.2f}", color=colour, fontsize=6)


def render_bev_detections(
    out_path: Path,
    *,
    gt_boxes: np.ndarray,
    pred_boxes: np.ndarray,
    occupancy: np.ndarray | None = None,
    points: np.ndarray | None = None,
    pred_scores: np.ndarray | None = None,
    partner_occupancy: np.ndarray | None = None,
    partner_positions: Mapping[str, Sequence[float]] | None = None,
    gt_others_only: np.ndarray | None = None,
    extent_m: float | Sequence[float] = 32.0,
    title: str | None = None,
) -> Path:
    """One agent's BEV: its input (occupancy grid or points), ground truth green, predictions red.

    occupancy: (C, H, W) or (H, W) grid over the crop `extent_m` (a half-width: [-e, e]^2, or
    (x_min, x_max, y_min, y_max) for a crop off the agent, `BevGridSpec`'s ranges), indexed
    [row = y, col = x] (collapsed over C); points: (N, >=2) x, y in the same frame as the boxes;
    gt_boxes (M, 5) and pred_boxes (K, 5) as (x, y, w, l, yaw); pred_scores (K,) are written
    beside the boxes.
    A short line marks each box's heading; the ego (origin) is a black triangle.

    What collaboration adds, so that one can see it: partner_occupancy, a grid like `occupancy`
    of every agent's points (the holistic view), draws the cells only partners' points occupy in
    light blue; partner_positions {name: (x, y)} marks the partners in blue; gt_others_only (M,)
    bool dashes the ground-truth cars none of the agent's own points hit.
    """
    gt = as_boxes(gt_boxes, "gt_boxes")
    pred = as_boxes(pred_boxes, "pred_boxes")
    scores = None if pred_scores is None else np.asarray(pred_scores, dtype=float).reshape(-1)
    if scores is not None and scores.shape[0] != pred.shape[0]:
        raise ValueError(f"pred_scores has {scores.shape[0]} values for {pred.shape[0]} boxes")
    hidden = np.zeros(gt.shape[0], dtype=bool)
    if gt_others_only is not None:
        hidden = np.asarray(gt_others_only, dtype=bool).reshape(-1)
        if hidden.shape[0] != gt.shape[0]:
            raise ValueError(f"gt_others_only has {hidden.shape[0]} values for {gt.shape[0]} boxes")
    x0, x1, y0, y1 = crop = _crop(extent_m)
    fig = Figure(figsize=(8.4, 6.4))  # the legend beside the axes, not over the points
    ax = fig.add_subplot(1, 1, 1)
    own = None if occupancy is None else _bev_cells(occupancy, "occupancy")
    layers: list[tuple[np.ndarray, str, str]] = []
    if partner_occupancy is not None:
        everyone = _bev_cells(partner_occupancy, "partner_occupancy")
        if own is not None and own.shape != everyone.shape:
            raise ValueError(
                f"partner_occupancy's grid {everyone.shape} is not occupancy's {own.shape}"
            )
        partners_only = everyone if own is None else everyone & ~own
        layers.append((partners_only, PARTNER_CELL_COLOUR, "partners' points"))
    if own is not None:
        layers.append((own, OWN_CELL_COLOUR, "own points"))
    for cells, colour, _ in layers:
        rgba = np.zeros((*cells.shape, 4))
        rgba[cells] = to_rgba(colour)
        ax.imshow(
            rgba, origin="lower", extent=crop, interpolation="nearest",
        )  # fmt: skip
    if points is not None:
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] < 2:
            raise ValueError(f"points must have shape (N, >=2), got {pts.shape}")
        ax.scatter(pts[:, 0], pts[:, 1], s=0.3, c="0.35", linewidths=0)
    _draw_boxes(ax, gt[~hidden], GT_COLOUR, None, f"ground truth ({int((~hidden).sum())})")
    if hidden.any():
        label = f"ground truth only partners see ({int(hidden.sum())})"
        _draw_boxes(ax, gt[hidden], GT_COLOUR, None, label, linestyle=(0, (2.5, 2.5)))
    _draw_boxes(ax, pred, PRED_COLOUR, scores, f"prediction ({pred.shape[0]})")
    ax.plot([0], [0], marker="^", color="k", ms=6, ls="none", label="this agent")
    for k, (name, (x, y)) in enumerate((partner_positions or {}).items()):
        label = "partners" if k == 0 else None
        ax.plot([x], [y], marker="^", color=PARTNER_COLOUR, ms=6, ls="none", label=label)
        ax.annotate(
            str(name), (x, y), xytext=(3, -9), textcoords="offset points",
            color=PARTNER_COLOUR, fontsize=7, annotation_clip=True,
        )  # fmt: skip
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, forward)")
    ax.set_ylabel("y (m, left)")
    if title:
        ax.set_title(title)
    handles, _ = ax.get_legend_handles_labels()
    if partner_occupancy is not None:  # which colour is whose points only matters beside the other
        handles += [Patch(color=colour, label=label) for _, colour, label in layers]
    if len(handles) > 1:  # more than "this agent"
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    return _save(fig, out_path)


def _crop(extent_m: float | Sequence[float]) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of a BEV picture from a half-width or those four numbers:
    a crop off the agent (`--set grid.x_range_m=(-16,48)`) was drawn over [-32, 32]^2 before."""
    if np.ndim(extent_m) == 0:
        e = float(extent_m)
        if not e > 0:
            raise ValueError(f"extent_m must be > 0, got {extent_m}")
        return -e, e, -e, e
    values = tuple(float(v) for v in extent_m)
    if len(values) != 4 or not (values[0] < values[1] and values[2] < values[3]):
        raise ValueError(
            f"extent_m must be a half-width > 0 or (x_min, x_max, y_min, y_max) with each min "
            f"below its max, got {tuple(extent_m)}"
        )
    return values


def _bev_cells(grid: np.ndarray, name: str) -> np.ndarray:
    """(H, W) bool: the cells of a (C, H, W) or (H, W) occupancy grid that hold any point."""
    cells = np.asarray(grid)
    if cells.ndim == 3:
        cells = cells.max(axis=0)
    if cells.ndim != 2:
        raise ValueError(f"{name} must be (C, H, W) or (H, W), got shape {np.shape(grid)}")
    return cells > 0


def plot_edge_weights(
    out_path: Path,
    weights: np.ndarray,
    agent_labels: Sequence[str] | None = None,
    *,
    ego_label: str = "1",
    agent_positions: np.ndarray | None = None,
    extent_m: float | Sequence[float] = 32.0,
    title: str | None = None,
) -> Path:
    """Heat maps of ego agent i's edge weights W_{j->i}, one panel per agent j, as paper Fig. 4,
    over the crop `extent_m` (as `render_bev_detections`').

    weights: (A, h, w) per-cell weights in agent i's frame, indexed [row = y, col = x] (DiscoNet:
    a softmax over agents, so they sum to 1 per cell); agent_labels: A names of the agents j
    (default "1".."A"), ego_label: the name of i. One colour scale [0, 1] for all panels.
    agent_positions: (A, 2) x, y of each agent j in i's frame; each panel then marks i (black)
    and its j (white), so a weight can be read against where its sender is.
    """
    w = np.asarray(weights, dtype=float)
    if w.ndim != 3 or w.shape[0] < 1:
        raise ValueError(f"weights must have shape (A, h, w) with A >= 1, got {w.shape}")
    labels = (
        list(agent_labels) if agent_labels is not None else [str(k + 1) for k in range(w.shape[0])]
    )
    if len(labels) != w.shape[0]:
        raise ValueError(f"agent_labels has {len(labels)} names for {w.shape[0]} weight maps")
    positions = None
    if agent_positions is not None:
        positions = np.asarray(agent_positions, dtype=float)
        if positions.shape != (w.shape[0], 2):
            raise ValueError(
                f"agent_positions must have shape ({w.shape[0]}, 2), got {positions.shape}"
            )
    x0, x1, y0, y1 = crop = _crop(extent_m)
    n = w.shape[0]
    fig = Figure(figsize=(3.3 * n + 0.8, 3.6))
    axes = [fig.add_subplot(1, n, k + 1) for k in range(n)]
    image = None
    for k, (ax, weight_map, label) in enumerate(zip(axes, w, labels, strict=True)):
        image = ax.imshow(
            weight_map, origin="lower", extent=crop, cmap="viridis", vmin=0.0, vmax=1.0,
            interpolation="nearest",
        )  # fmt: skip
        if positions is not None:
            ax.plot([0], [0], marker="^", color="k", ms=8, mec="w", mew=0.8)
            if np.abs(positions[k]).max() > 1e-6:  # j is not i itself
                x, y = positions[k]
                ax.plot([x], [y], marker="^", color="w", ms=8, mec="k", mew=0.8)
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
        ax.set_title(rf"$\mathbf{{W}}_{{{label} \to {ego_label}}}$")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(image, ax=axes, fraction=0.025, pad=0.02)
    if title:
        fig.suptitle(title)
    if positions is not None:
        fig.text(
            0.5, 0.02, f"black ▲ agent {ego_label} (the receiver i), white ▲ the sender j",
            ha="center", fontsize=9,
        )  # fmt: skip
    return _save(fig, out_path)
