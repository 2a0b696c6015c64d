"""What a bench row is said to send per frame (`benchmark.scoring.row_bytes_per_frame`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from benchmark.configs import get_config
from benchmark.plan import JobFactory, plan_rows
from benchmark.scoring import row_bytes_per_frame
from models.bandwidth import BOX_BYTES, POINT_BYTES, message_bytes_per_frame


def test_each_row_sends_its_points_its_message_or_its_boxes() -> None:
    """Early fusion: the mean point count, rounded; "+ late": the boxes on top (upper-bound +
    late sends both); intermediate: its message; the lower-bound alone: nothing."""
    rows = {r.key: r for r in plan_rows("all", JobFactory(get_config("smoke"), "d"))}
    sent = {key: row_bytes_per_frame(row, 1000.6, 3.6) for key, row in rows.items()}
    assert sent["upper-bound"] == 1001 * POINT_BYTES
    assert sent["upper-bound+late"] == 1001 * POINT_BYTES + 4 * BOX_BYTES
    assert sent["lower-bound+late"] == 4 * BOX_BYTES
    assert sent["lower-bound"] == 0
    mc = rows["v2vnet"].job.model_config
    assert sent["v2vnet"] == message_bytes_per_frame("v2vnet", config=mc) > 0
    assert sent["disconet-r16"] * 16 == sent["disconet"]


def test_the_showcase_is_the_first_early_frame_with_the_most_cars() -> None:
    """The pictures show the early test frame whose first agent has the most cars only partners
    see, then the most ground truth; a tie goes to the earlier frame, and only the first `limit`
    frames are looked at."""
    from benchmark.scoring import _showcase_frame

    cars = [1, 3, 0, 3, 2, 9]
    agents = [2, 3, 2, 2, 4, 2]

    class Frames:
        def __len__(self) -> int:
            return len(cars)

        def frame_labels(self, i: int) -> SimpleNamespace:
            return SimpleNamespace(
                boxes_of=lambda agent: [None] * cars[i] if agent == 0 else [],
                num_agents=agents[i],
            )

    assert _showcase_frame(Frames(), limit=5) == 1  # frames 1 and 3 tie: the earlier
    assert _showcase_frame(Frames()) == 5
    # one mask per (frame, agent) entry; frame 4's first agent has two hidden cars, frame 3's
    # second agent (not the one pictured) three
    masks = [
        np.zeros(cars[i] if k == 0 else 4, dtype=bool) for i in range(6) for k in range(agents[i])
    ]
    entry = {
        (i, k): n for n, (i, k) in enumerate((i, k) for i in range(6) for k in range(agents[i]))
    }
    masks[entry[4, 0]][:2] = True
    masks[entry[3, 1]][:3] = True
    masks[entry[1, 0]][:1] = True
    assert _showcase_frame(Frames(), masks) == 4
    assert _showcase_frame(Frames(), masks, limit=4) == 1


def _translation(x: float, y: float) -> np.ndarray:
    t = np.eye(4, dtype=np.float32)
    t[:2, 3] = x, y
    return t


class _OneCachedFrame:
    """A test set of one cached frame of agents 2, 4 and 5 (slots 0-2): agent 4 is at (10, -5)
    and agent 5 at (-20, 8) in agent 2's frame; every slot's own and holistic grids differ."""

    def __init__(self, grid) -> None:
        from benchmark.bev import pack_indices

        rows, cols = grid.shape[1:]

        def cell(row: int, col: int) -> int:  # a flat index in the lowest height slice
            return row * cols + col

        own = [[cell(3, 4)], [cell(5, 6)], [cell(7, 8)]]
        teacher = [[cell(3, 4), cell(rows - 3, cols - 4)], [cell(9, 9)], [cell(11, 11)]]
        self.occupancy_packed = np.stack([pack_indices(i, grid) for i in own])
        self.teacher_packed = np.stack([pack_indices(i, grid) for i in teacher])
        positions = [(0.0, 0.0), (10.0, -5.0), (-20.0, 8.0)]
        self.transforms = np.stack(
            [
                np.stack([_translation(xj - xi, yj - yi) for xj, yj in positions])
                for xi, yi in positions
            ]
        )  # T(j -> i): translations only
        self.gt = np.array([[12.0, -3.0, 2.0, 4.5, 0.0]], dtype=np.float32)
        self.asked: list[tuple[int, bool | None]] = []

    def cached_frame(self, index: int, teacher: bool | None = None) -> SimpleNamespace:
        self.asked.append((index, teacher))
        return SimpleNamespace(
            agent_indices=np.array([2, 4, 5]),
            lidar_i_SE3_lidar_j=self.transforms,
            occupancy_packed=self.occupancy_packed,
            teacher_packed=self.teacher_packed if teacher else None,
            boxes_of=lambda slot: self.gt if slot == 0 else self.gt[:0],
        )


def test_a_rows_pictures_show_its_own_cells_its_partners_and_its_detections(
    tmp_path, monkeypatch
) -> None:
    """`_render_row` pictures the first agent: its own grid as occupancy; the holistic grid for
    rows that fuse points or features; the partners (not the agent itself) where they are in
    its frame for those and "+ late" rows; the detections it is given; and for a graph, not
    late-fused, the edge weights with every agent's position in that frame."""
    from dataclasses import replace

    from benchmark import plots
    from benchmark.bev import unpack_dense
    from benchmark.evaluate import FrameDetections
    from benchmark.inference import FramePredictions
    from benchmark.scoring import _render_row

    config = get_config("smoke")
    calls: list[tuple[str, str, dict]] = []
    monkeypatch.setattr(
        plots, "render_bev_detections", lambda out, **kw: calls.append(("bev", out.name, kw))
    )
    monkeypatch.setattr(
        plots, "plot_edge_weights", lambda out, w, **kw: calls.append(("edge", out.name, kw))
    )
    rows = {r.key: r for r in plan_rows("all", JobFactory(config, "d"))}
    rows["disconet+late"] = replace(rows["disconet"], key="disconet+late", late=True)
    test_set = _OneCachedFrame(config.grid)
    own = unpack_dense(test_set.occupancy_packed[:1], config.grid)[0]
    everyone = unpack_dense(test_set.teacher_packed[:1], config.grid)[0]
    fused = FrameDetections(np.array([[1.0, 2.0, 2.0, 4.5, 0.1]]), np.array([0.8]))
    hidden = np.array([True])
    for key in ("disconet", "upper-bound", "lower-bound+late", "lower-bound", "disconet+late"):
        calls.clear()
        weights = np.full((3, 3, 4, 4), 1 / 3) if key.startswith("disconet") else None
        p = FramePredictions(7, [np.zeros((0, 5))] * 3, [np.zeros(0)] * 3, weights)
        _render_row(tmp_path, rows[key], p, test_set, config, fused, hidden)
        assert test_set.asked[-1] == (7, True)
        (kind, name, bev), *edge = calls
        assert (kind, name) == ("bev", f"bev_{key}.png")
        np.testing.assert_array_equal(bev["occupancy"], own)
        if key in ("disconet", "upper-bound", "disconet+late"):
            np.testing.assert_array_equal(bev["partner_occupancy"], everyone)
        else:
            assert bev["partner_occupancy"] is None, key
        if key == "lower-bound":
            assert bev["partner_positions"] is None
        else:
            marked = {name: tuple(map(float, xy)) for name, xy in bev["partner_positions"].items()}
            assert marked == {"4": (10.0, -5.0), "5": (-20.0, 8.0)}, key
        assert bev["pred_boxes"] is fused.boxes and bev["pred_scores"] is fused.scores
        assert bev["gt_others_only"] is hidden
        np.testing.assert_array_equal(bev["gt_boxes"], test_set.gt)
        # the grid's own crop, not a half-width: an off-centre crop was drawn over [-32, 32]^2
        crop = (*config.grid.x_range_m, *config.grid.y_range_m)
        assert bev["extent_m"] == crop == config.grid.extent_m
        if key == "disconet":
            ((kind, name, kw),) = edge
            assert kw["extent_m"] == crop
            assert (kind, name) == ("edge", "edge_weights_disconet.png")
            assert kw["agent_labels"] == ["2", "4", "5"] and kw["ego_label"] == "2"
            np.testing.assert_allclose(kw["agent_positions"], [[0, 0], [10, -5], [-20, 8]])
        else:
            assert edge == [], key


def test_score_rows_pictures_every_row_on_the_showcase_frames_first_agent(
    tmp_path, monkeypatch
) -> None:
    """Each row, "+ late" ones too, is pictured with the showcase frame's first agent's entry
    (frames before it count all their agents): the detections as that row scored them (fused
    for "+ late") and that entry's mask of the cars only partners see."""
    from benchmark import detections_file, inference, plots, scoring
    from benchmark.evaluate import FrameDetections
    from benchmark.inference import FramePredictions, Scores

    agents = [2, 3, 2]
    cars = [1, 2, 1]

    class Frames:
        def __len__(self) -> int:
            return len(agents)

        def frame_labels(self, i: int) -> SimpleNamespace:
            return SimpleNamespace(
                boxes_of=lambda slot: [None] * cars[i] if slot == 0 else [],
                num_agents=agents[i],
                num_points=np.full(agents[i], 100),
            )

    preds = [
        FramePredictions(i, [np.full((1, 5), 10.0 * i + k) for k in range(n)], [np.ones(1)] * n)
        for i, n in enumerate(agents)
    ]
    entries = sum(agents)
    others_only = [np.zeros(2, dtype=bool) for _ in range(entries)]
    others_only[2][0] = True  # frame 1's first agent: the showcase, entry 2

    def score(preds, dataset, thresholds, late, nms_iou, others_only=None):
        detections = [
            FrameDetections(np.full((1, 5), 100.0 * late + n), np.ones(1)) for n in range(entries)
        ]
        return Scores({0.5: 0.5, 0.7: 0.4}, 1.0, entries, {}, detections, [None] * entries)

    rendered = {}

    def render(results_dir, row, p, test_set, config, detections, hidden=None):
        rendered[row.key] = (p.dataset_index, float(detections.boxes[0, 0]), hidden)

    monkeypatch.setattr(scoring, "load_row_network", lambda *a, **k: None)
    monkeypatch.setattr(scoring, "predict_row", lambda *a, **k: preds)
    monkeypatch.setattr(scoring, "_render_row", render)
    monkeypatch.setattr(inference, "score", score)
    monkeypatch.setattr(inference, "entry_keys", lambda *a: [("t", 1)] * entries)
    monkeypatch.setattr(detections_file, "write_detections", lambda *a, **k: None)
    monkeypatch.setattr(plots, "plot_ap_vs_bandwidth", lambda *a, **k: None)
    config = get_config("smoke")
    rows = {r.key: r for r in plan_rows("all", JobFactory(config, "d"))}
    picked = [rows["lower-bound+late"], rows["lower-bound"]]
    scoring.score_rows(
        picked, config, Frames(), tmp_path, tmp_path / "all", progress=False,
        others_only=others_only,
    )  # fmt: skip
    assert {key: (frame, x) for key, (frame, x, _) in rendered.items()} == {
        "lower-bound+late": (1, 102.0),  # the fused detections of entry 2
        "lower-bound": (1, 2.0),
    }
    assert all(hidden is others_only[2] for _, _, hidden in rendered.values())


def test_a_rows_result_holds_its_scores_its_networks_training_and_its_others_only_ap() -> None:
    """`_method_result`: Table 1's columns from the row and its scores; in `extra` the row, its
    network's training time (a "+ late" row and who2com are scored with another row's network),
    the seed, and the AP on the cars only partners see where they were counted."""
    import math

    from benchmark.inference import Scores
    from benchmark.scoring import _method_result

    rows = {r.key: r for r in plan_rows("all", JobFactory(get_config("smoke"), "d"))}
    hidden = {"ap_others_only": {0.5: 0.25, 0.7: 0.125}, "others_only_cars": 17}
    s = Scores({0.5: 0.75, 0.7: 0.5}, 2.5, 12, hidden)
    seconds = {"upper-bound": 50.0, "when2com": 40.0, "lower-bound": 30.0}
    for key, flags, trained in (
        ("upper-bound", (True, False, False), 50.0),
        ("lower-bound+late", (False, False, True), 30.0),
        ("who2com", (False, True, False), 40.0),
        ("lower-bound", (False, False, False), 30.0),
        ("disconet", (False, True, False), None),
    ):
        row = rows[key]
        r = _method_result(row, s, 1000.6, 7, seconds)
        assert (r.method, r.label, r.early, r.intermediate, r.late) == (
            row.method, row.label, *flags
        ), key  # fmt: skip
        assert (r.ap_50, r.ap_70) == (0.75, 0.5)
        assert r.bytes_per_frame == row_bytes_per_frame(row, 1000.6, 2.5)
        assert r.extra == {
            "row": key,
            "network": row.job.describe(),
            "seed": 7,
            "entries": 12,
            "mean_boxes_per_agent": 2.5,
            "train_seconds": trained,
            "ap": {"0.5": 0.75, "0.7": 0.5},
            "ap_others_only": {"0.5": 0.25, "0.7": 0.125},
            "others_only_cars": 17,
        }, key
    plain = _method_result(rows["disconet"], Scores({0.5: 0.75}, 0.0, 12), 1000.6, 7, None)
    assert plain.ap_50 == 0.75 and math.isnan(plain.ap_70)
    assert plain.extra["train_seconds"] is None
    assert "ap_others_only" not in plain.extra and "others_only_cars" not in plain.extra


def test_a_rows_log_line_gives_its_ap_its_others_only_ap_and_its_bytes() -> None:
    from benchmark.report import MethodResult
    from benchmark.scoring import _result_line

    r = MethodResult("disconet", "DiscoNet", False, True, False, 0.5, 0.25, 1024, {})
    assert _result_line(r) == "  DiscoNet: AP@0.5 50.0, AP@0.7 25.0, 1024 B/frame"
    r.extra["ap_others_only"] = {"0.5": 0.125, "0.7": 0.07}
    assert _result_line(r) == (
        "  DiscoNet: AP@0.5 50.0, AP@0.7 25.0, others only 12.5 / 7.0, 1024 B/frame"
    )
    # scored at other thresholds (`--set eval.iou_thresholds=(0.3,0.5)`): those, not 0.7
    r = MethodResult("disconet", "DiscoNet", False, True, False, 0.5, float("nan"), 1024, {})
    r.extra.update(ap={"0.3": 0.75, "0.5": 0.5}, ap_others_only={"0.3": 0.25, "0.5": 0.125})
    assert _result_line(r) == (
        "  DiscoNet: AP@0.3 75.0, AP@0.5 50.0, others only 25.0 / 12.5, 1024 B/frame"
    )


def test_the_scripts_score_on_the_device_bench_scores_on(monkeypatch) -> None:
    """`predict_row` without a device (every benchmarks/ script) scored on the CPU, in
    channels_last, where `bench` scores on the GPU: one checkpoint, two readings (an audit)."""
    import torch

    from benchmark import hardware, inference
    from benchmark.scoring import predict_row

    asked = []
    monkeypatch.setattr(inference, "predict", lambda *a, **kw: asked.append(kw["device"]) or [])
    monkeypatch.setattr(hardware, "scoring_device", lambda: torch.device("cuda"))
    row = plan_rows("all", JobFactory(get_config("smoke"), "d"))[0]
    predict_row(None, row, None, get_config("smoke"))
    predict_row(None, row, None, get_config("smoke"), device=torch.device("cpu"))
    assert asked == [torch.device("cuda"), torch.device("cpu")]
