"""Scoring a bench run's rows: each network's predictions on the scored frames, its AP (over
all cars and over the cars only partners see), its bytes per frame, its detections file and
its pictures (BEV detections, DiscoNet's edge weights, AP against bandwidth)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from benchmark.configs import BenchConfig, EvalConfig
from benchmark.plan import Row

if TYPE_CHECKING:
    from benchmark.inference import Scores
    from benchmark.report import MethodResult


def load_row_network(row: Row, config: BenchConfig, out: Path, epoch: int | None = None):
    """The network `row.method` with the trained weights of `row.job` (eval mode, CPU), or its
    weights after `epoch` (a `--keep-epochs` snapshot); ValueError when the checkpoint is
    missing or was trained with another config."""
    from benchmark.train import load_trained

    return load_trained(out, config, row.job, method=row.method, epoch=epoch)


def predict_row(
    model, row: Row, dataset, config: BenchConfig, eval_config: EvalConfig | None = None, **options
) -> list:
    """`inference.predict` of a row's network as a bench run scores it: the row's input grid,
    the config's post-processing (`eval_config`, default `config.eval`) and batch size.
    `options` go to `predict` (progress, ...); the device is `hardware.scoring_device()`'s
    unless given."""
    from benchmark.hardware import scoring_device
    from benchmark.inference import predict

    ec = eval_config or config.eval
    options.setdefault("device", scoring_device())
    return predict(
        model,
        dataset,
        row.job.input_grid,
        ec.score_threshold,
        ec.nms_iou,
        batch_frames=config.train.batch_frames,
        merge_iou=ec.merge_iou,
        max_candidates=ec.max_candidates,
        **options,
    )


def _showcase_frame(test_set, others_only: list[np.ndarray] | None = None, limit: int = 50) -> int:
    """Index of the early test frame whose first agent has the most cars only its partners see
    (`others_only`, one mask per entry in `benchmark.inference.entries` order), then the most
    ground truth: the pictures should show what collaboration is for."""
    best, best_key, entry = 0, (-1, -1), 0
    for i in range(min(limit, len(test_set))):
        labels = test_set.frame_labels(i)
        hidden = int(np.count_nonzero(others_only[entry])) if others_only is not None else 0
        key = (hidden, len(labels.boxes_of(0)))
        if key > best_key:
            best, best_key = i, key
        entry += labels.num_agents
    return best


def row_bytes_per_frame(row: Row, mean_points: float, boxes_sent_per_agent: float) -> int:
    """Bytes one agent sends per frame for a row. Early fusion sends its points; "+ late" adds
    its boxes on top (upper-bound + late sends both: the points for the holistic grid, then
    the boxes for the global NMS); intermediate methods send their message."""
    from models.bandwidth import message_bytes_per_frame
    from models.registry import METHODS

    mc = row.job.model_config
    if METHODS[row.method].collaboration == "early":
        nbytes = message_bytes_per_frame(row.method, config=mc, num_points=int(round(mean_points)))
    elif not row.late:
        nbytes = message_bytes_per_frame(row.method, config=mc)
    else:
        nbytes = 0
    if row.late:
        nbytes += message_bytes_per_frame(
            row.method, config=mc, late=True, num_boxes=int(round(boxes_sent_per_agent))
        )
    return int(nbytes)


def _render_row(
    results_dir: Path,
    row: Row,
    p,
    test_set,
    config: BenchConfig,
    detections,
    others_only: np.ndarray | None = None,
) -> None:
    """A row's pictures of the showcase frame `p`: its first agent's BEV with the ground truth
    and the row's `detections` there (a `FrameDetections`: after late fusion for a "+ late"
    row), and (for a graph) the edge weights W_(j->i) into that agent.

    The BEV also shows what the partners add: for a row that fuses points or features, the cells
    only their points occupy; for that and a "+ late" row, where the partners are.
    `others_only` (bool over that agent's ground truth) dashes the cars only partners see."""
    from benchmark.bev import unpack_dense
    from benchmark.plots import plot_edge_weights, render_bev_detections
    from models.registry import METHODS

    fuses_inputs = METHODS[row.method].collaboration != "none"
    frame = test_set.cached_frame(p.dataset_index, teacher=True)
    own = unpack_dense(frame.occupancy_packed[:1], config.grid)[0]
    everyone = unpack_dense(frame.teacher_packed[:1], config.grid)[0]
    ego = int(frame.agent_indices[0])
    xy = frame.lidar_i_SE3_lidar_j[0, :, :2, 3]  # every agent's position in the ego's frame
    partners = {str(int(k)): xy[j] for j, k in enumerate(frame.agent_indices) if j > 0}
    render_bev_detections(
        results_dir / f"bev_{row.key}.png",
        gt_boxes=frame.boxes_of(0),
        pred_boxes=detections.boxes,
        pred_scores=detections.scores,
        occupancy=own,
        partner_occupancy=everyone if fuses_inputs else None,
        partner_positions=partners if fuses_inputs or row.late else None,
        gt_others_only=others_only,
        extent_m=config.grid.extent_m,
        title=f"{row.label}: test frame {p.dataset_index}, agent {ego}",
    )
    if p.edge_weights is not None and not row.late:
        plot_edge_weights(
            results_dir / f"edge_weights_{row.key}.png",
            p.edge_weights[0],
            agent_labels=[str(int(k)) for k in frame.agent_indices],
            ego_label=str(ego),
            agent_positions=xy,
            extent_m=config.grid.extent_m,
            title=f"{row.label}: W_(j->i) of agent {ego}, test frame {p.dataset_index}",
        )


def _method_result(
    row: Row,
    s: Scores,
    mean_points: float,
    seed: int,
    train_seconds: dict[str, float] | None,
) -> MethodResult:
    """A row's `MethodResult` from its scores `s` (`benchmark.inference.Scores`): Table 1's
    columns, and in `extra` what the row was (network, seed, training time) and its AP on the
    cars only partners see where they were counted."""
    from benchmark.report import MethodResult
    from models.registry import METHODS

    spec = METHODS[row.method]
    result = MethodResult(
        method=row.method,
        label=row.label,
        early=spec.collaboration == "early",
        intermediate=spec.collaboration == "intermediate",
        late=row.late,
        ap_50=float(s.ap.get(0.5, float("nan"))),
        ap_70=float(s.ap.get(0.7, float("nan"))),
        bytes_per_frame=row_bytes_per_frame(row, mean_points, s.boxes_sent_per_agent),
        extra={
            "row": row.key,
            "network": row.job.describe(),
            "seed": seed,
            "entries": s.entries,
            "mean_boxes_per_agent": s.boxes_sent_per_agent,
            "train_seconds": (train_seconds or {}).get(row.job.run_name),
            "ap": {str(k): v for k, v in s.ap.items()},
        },
    )
    if "ap_others_only" in s.extra:
        result.extra["ap_others_only"] = {str(k): v for k, v in s.extra["ap_others_only"].items()}
        result.extra["others_only_cars"] = s.extra["others_only_cars"]
    return result


def _result_line(result: MethodResult) -> str:
    """The log line of a scored row."""
    from benchmark.report import ap_at, others_only_ap, scored_thresholds

    thresholds = scored_thresholds([result])
    hidden = ""
    if "ap_others_only" in result.extra:
        shares = " / ".join(f"{100 * others_only_ap(result, t):.1f}" for t in thresholds)
        hidden = f"others only {shares}, "
    aps = ", ".join(f"AP@{t:g} {100 * ap_at(result, t):.1f}" for t in thresholds)
    return f"  {result.label}: {aps}, {hidden}{result.bytes_per_frame} B/frame"


def score_rows(
    rows: list[Row],
    config: BenchConfig,
    test_set,
    out: Path,
    results_dir: Path,
    seed: int = 0,
    train_seconds: dict[str, float] | None = None,
    log: Callable[[str], None] | None = None,
    progress: bool = True,
    others_only: list[np.ndarray] | None = None,
) -> list:
    """A `MethodResult` per row (AP pooled over every agent of every test frame) + pictures.

    With `others_only` (per entry, the ground truth only other agents see) each row also gets
    the AP on those cars alone (`extra["ap_others_only"]`), where collaboration has to pay.
    """

    from benchmark.detections_file import detections_path, write_detections
    from benchmark.hardware import scoring_device
    from benchmark.inference import entry_keys, score
    from benchmark.plots import plot_ap_vs_bandwidth, plot_kd_gain
    from benchmark.report import kd_pairs

    log = log or (lambda s: None)
    ec = config.eval
    device = scoring_device()
    points = [test_set.frame_labels(i).num_points for i in range(len(test_set))]
    mean_points = float(np.mean(np.concatenate(points))) if points else 0.0
    preds_by_net: dict[tuple[str, str], list] = {}
    keys_by_net: dict[tuple[str, str], list[tuple[str, int]]] = {}  # rows of a network share them
    results = []
    showcase = _showcase_frame(test_set, others_only)
    results_dir.mkdir(parents=True, exist_ok=True)
    for row in rows:
        key = (row.job.run_name, row.method)
        if key not in preds_by_net:
            model = load_row_network(row, config, out)
            preds_by_net[key] = predict_row(
                model,
                row,
                test_set,
                config,
                device=device,
                keep_edge_weights=showcase + 1,  # the pictures show that frame's weights
                progress=progress,
                desc=f"scoring {row.key}",
            )
            keys_by_net[key] = entry_keys(preds_by_net[key], test_set)
        preds = preds_by_net[key]
        s = score(preds, test_set, tuple(ec.iou_thresholds), row.late, ec.nms_iou, others_only)
        write_detections(
            detections_path(results_dir, row.key),
            row=row.key,
            label=row.label,
            keys=keys_by_net[key],
            detections=s.detections,
            ground_truths=s.ground_truths,
            others_only=others_only,
            meta={"seed": seed, "network": row.job.describe(), "config": config.name},
        )
        result = _method_result(row, s, mean_points, seed, train_seconds)
        results.append(result)
        log(_result_line(result))
        if len(preds) > showcase:
            entry = sum(len(q.boxes) for q in preds[:showcase])  # the showcase's first agent
            hidden_cars = None if others_only is None else others_only[entry]
            _render_row(
                results_dir, row, preds[showcase], test_set, config, s.detections[entry],
                hidden_cars,
            )  # fmt: skip
    plot_ap_vs_bandwidth(results, results_dir / "ap_vs_bandwidth.png")
    if kd_pairs(results):  # Table 3: the strategies send the same bytes; bars tell them apart
        plot_kd_gain(results, results_dir / "kd_gain.png")
    return results
