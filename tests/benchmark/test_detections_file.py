"""`detections_<row>.json`: written and read back exactly, with one-line errors on other files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmark.detections_file import FORMAT, read_detections, write_detections
from benchmark.evaluate import FrameDetections, evaluate_detections


def _entries(rng: np.random.Generator, n: int = 6):
    keys, dets, gts, masks = [], [], [], []
    for k in range(n):
        m = int(rng.integers(0, 4))
        gt = np.column_stack(
            [rng.uniform(-30, 30, (m, 2)), rng.uniform(1.5, 5, (m, 2)), rng.uniform(-3, 3, m)]
        )
        found = gt[: max(0, m - 1)] + rng.normal(0, 0.3, (max(0, m - 1), 5))
        extra = np.array([[5.0, 5.0, 2.0, 4.0, 0.1]]) if k % 2 else np.zeros((0, 5))
        boxes = np.vstack([found, extra])
        keys.append((f"{k:032x}", 1 + k % 3))
        dets.append(FrameDetections(boxes, rng.uniform(0.3, 1, len(boxes))))
        gts.append(gt)
        masks.append(rng.random(m) < 0.5)
    return keys, dets, gts, masks


def test_written_detections_read_back_exactly_and_score_the_same(tmp_path: Path) -> None:
    keys, dets, gts, masks = _entries(np.random.default_rng(0))
    path = write_detections(
        tmp_path / "detections_x.json",
        row="x",
        label="X",
        keys=keys,
        detections=dets,
        ground_truths=gts,
        others_only=masks,
        meta={"seed": 3},
    )
    run = read_detections(path)
    assert (run.row, run.label, run.meta) == ("x", "X", {"seed": 3})
    assert [(e.sample_token, e.agent) for e in run.entries] == keys
    for e, d, g, m in zip(run.entries, dets, gts, masks, strict=True):
        np.testing.assert_array_equal(e.boxes, d.boxes)  # bit for bit
        np.testing.assert_array_equal(e.scores, d.scores)
        np.testing.assert_array_equal(e.ground_truth, g.reshape(-1, 5))
        np.testing.assert_array_equal(e.others_only, m)
    assert evaluate_detections(run.detections, run.ground_truths) == evaluate_detections(dets, gts)
    assert not list(tmp_path.glob(".*tmp*"))  # written through a temp file, renamed


def test_entries_must_align(tmp_path: Path) -> None:
    keys, dets, gts, masks = _entries(np.random.default_rng(1))
    with pytest.raises(ValueError, match="must align"):
        write_detections(
            tmp_path / "d.json",
            row="x",
            label="X",
            keys=keys[1:],
            detections=dets,
            ground_truths=gts,
        )
    with pytest.raises(ValueError, match="others-only masks"):
        write_detections(
            tmp_path / "d.json",
            row="x",
            label="X",
            keys=keys,
            detections=dets,
            ground_truths=gts,
            others_only=masks[1:],
        )


def test_other_files_are_one_line_errors(tmp_path: Path) -> None:
    results = tmp_path / "results.json"
    results.write_text(json.dumps({"results": []}))
    with pytest.raises(ValueError, match="not a v2xsim detections file"):
        read_detections(results)
    with pytest.raises(ValueError, match="no such file"):
        read_detections(tmp_path / "none.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        read_detections(broken)
    bad = tmp_path / "bad.json"
    entry = {"sample_token": "t", "agent": 1, "boxes": [[0, 0, 2, 4, 0]], "scores": [0.5, 0.4]}
    doc = {"format": FORMAT, "row": "x", "label": "X", "meta": {}, "entries": [entry]}
    bad.write_text(json.dumps({**doc, "entries": [{**entry, "ground_truth": []}]}))
    with pytest.raises(ValueError, match="entry 0: 1 boxes but 2 scores"):
        read_detections(bad)


def test_a_broken_entry_is_a_one_line_error_naming_it(tmp_path: Path) -> None:
    """Fewer scores than boxes, a mask that does not fit the ground truth, a box that is not
    finite: each is refused with the file and entry named, not scored wrongly."""
    entry = {
        "sample_token": "t",
        "agent": 1,
        "boxes": [[0, 0, 2, 4, 0], [5, 5, 2, 4, 0]],
        "scores": [0.9, 0.8],
        "ground_truth": [[0, 0, 2, 4, 0]],
        "others_only": [True],
    }
    doc = {"format": FORMAT, "row": "x", "label": "X", "meta": {}, "entries": [entry]}
    path = tmp_path / "detections_x.json"
    path.write_text(json.dumps(doc))
    (ok,) = read_detections(path).entries
    assert ok.others_only.tolist() == [True] and ok.boxes.shape == (2, 5)
    for change, message in (
        ({"scores": [0.9]}, "entry 0: 2 boxes but 1 scores"),
        ({"others_only": [True, False]}, "entry 0: 1 ground-truth boxes but 2 mask values"),
        ({"boxes": [[0, 0, 2, 4, 0], [5, None, 2, 4, 0]]}, "entry 0: boxes must be finite"),
        ({"ground_truth": [[0, 0, float("inf"), 4, 0]]}, "entry 0: boxes must be finite"),
    ):
        path.write_text(json.dumps({**doc, "entries": [{**entry, **change}]}))
        with pytest.raises(ValueError, match=message):
            read_detections(path)


def test_a_file_with_missing_parts_is_a_one_line_error(tmp_path: Path) -> None:
    """The right format but no entries, an entry without scores, entries that are not objects:
    KeyError and TypeError tracebacks before (session 63)."""
    entry = {"sample_token": "t", "agent": 1, "boxes": [], "scores": [], "ground_truth": []}
    doc = {"format": FORMAT, "row": "x", "label": "X", "meta": {}, "entries": [entry]}
    path = tmp_path / "detections_x.json"
    for bad, words in (
        ({k: v for k, v in doc.items() if k != "entries"}, "no 'entries' field"),
        ({**doc, "entries": [{k: v for k, v in entry.items() if k != "scores"}]}, "'scores'"),
        ({**doc, "entries": [1]}, "malformed v2xsim detections file"),
        ({**doc, "entries": None}, "malformed v2xsim detections file"),
        ({**doc, "meta": None}, "malformed v2xsim detections file"),
    ):
        path.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=words):
            read_detections(path)
