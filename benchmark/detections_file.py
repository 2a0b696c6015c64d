"""A bench run's detections on disk, so that they can be re-scored, compared frame by frame or
drawn without the networks: `<results>/detections_<row>.json`, written beside `results.json`.

One entry per (test frame, agent) in the order the AP pools them (`benchmark.inference.entries`):
the sample token, the agent index k (`LIDAR_TOP_id_<k>`), the final detections (after NMS,
and for a "+ late" row after late fusion) and the ground truth the AP counted, all BEV boxes
(x, y, w, l, yaw) in metres / radians in that agent's LiDAR frame, the layout
`benchmark.evaluate.average_precision` takes. Where the run scored the cars only other agents
see, each entry also says which of its ground-truth boxes those are.

    run = read_detections("data/bench/cpu/all/detections_disconet.json")
    evaluate_detections(run.detections, run.ground_truths)   # == the row's AP in results.json
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.evaluate import FrameDetections
from v2xsim.files import dumps_json, write_bytes_atomic

FORMAT = "v2xsim-detections/1"
BOX_LAYOUT = "x, y, w, l, yaw (m, m, m, m, rad) in the agent's LiDAR frame"


def detections_path(results_dir: Path, row_key: str) -> Path:
    return Path(results_dir) / f"detections_{row_key}.json"


@dataclass(frozen=True)
class DetectionEntry:
    """One (frame, agent) entry of a run's detections."""

    sample_token: str
    agent: int  #: k of the agent's channel LIDAR_TOP_id_<k>
    boxes: np.ndarray  #: (N, 5) float64 detections
    scores: np.ndarray  #: (N,) float64
    ground_truth: np.ndarray  #: (M, 5) float64 boxes the AP counted
    others_only: np.ndarray | None  #: (M,) bool: hit only by other agents' points; None: unknown


@dataclass(frozen=True)
class RunDetections:
    """A `detections_<row>.json` read back."""

    row: str
    label: str
    meta: dict
    entries: tuple[DetectionEntry, ...]

    @property
    def detections(self) -> list[FrameDetections]:
        return [FrameDetections(e.boxes, e.scores) for e in self.entries]

    @property
    def ground_truths(self) -> list[np.ndarray]:
        return [e.ground_truth for e in self.entries]


def _boxes(rows: Sequence, where: str) -> np.ndarray:
    boxes = np.asarray(rows, dtype=np.float64).reshape(-1, 5) if len(rows) else np.zeros((0, 5))
    if not np.isfinite(boxes).all():
        raise ValueError(f"{where}: boxes must be finite")
    return boxes


def write_detections(
    path: Path,
    *,
    row: str,
    label: str,
    keys: Sequence[tuple[str, int]],
    detections: Sequence[FrameDetections],
    ground_truths: Sequence[np.ndarray],
    others_only: Sequence[np.ndarray] | None = None,
    meta: dict | None = None,
) -> Path:
    """Write one row's detections (entries aligned with `keys`: (sample token, agent k))
    atomically; floats as their shortest exact repr, so a re-score gives the same AP."""
    if not len(keys) == len(detections) == len(ground_truths):
        raise ValueError(
            f"{len(keys)} keys, {len(detections)} detection and {len(ground_truths)} "
            "ground-truth entries: they must align"
        )
    if others_only is not None and len(others_only) != len(keys):
        raise ValueError(f"{len(others_only)} others-only masks for {len(keys)} entries")
    entries = []
    for k, ((token, agent), det, gt) in enumerate(
        zip(keys, detections, ground_truths, strict=True)
    ):
        entry = {
            "sample_token": str(token),
            "agent": int(agent),
            "boxes": np.asarray(det.boxes, dtype=np.float64).reshape(-1, 5).tolist(),
            "scores": np.asarray(det.scores, dtype=np.float64).reshape(-1).tolist(),
            "ground_truth": np.asarray(gt, dtype=np.float64).reshape(-1, 5).tolist(),
        }
        if others_only is not None:
            entry["others_only"] = np.asarray(others_only[k], dtype=bool).tolist()
        entries.append(entry)
    doc = {
        "format": FORMAT,
        "row": row,
        "label": label,
        "boxes": BOX_LAYOUT,
        "meta": meta or {},
        "entries": entries,
    }
    path = Path(path)
    write_bytes_atomic(path, dumps_json(doc))
    return path


def read_detections(path: str | Path) -> RunDetections:
    """A `detections_<row>.json` as written by `write_detections`; ValueError (naming the
    file) when it is not one."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(f"{path}: not a v2xsim detections file (format {found!r}, not {FORMAT})")
    try:
        return _parse_detections(doc, path)
    except (KeyError, TypeError, AttributeError) as exc:  # a traceback before (session 63)
        what = f"no {exc} field" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"{path}: malformed v2xsim detections file ({what})") from None


def _parse_detections(doc: dict, path: Path) -> RunDetections:
    entries = []
    for k, e in enumerate(doc["entries"]):
        where = f"{path} entry {k}"
        boxes, scores = _boxes(e["boxes"], where), np.asarray(e["scores"], dtype=np.float64)
        if len(scores) != len(boxes):
            raise ValueError(f"{where}: {len(boxes)} boxes but {len(scores)} scores")
        gt = _boxes(e["ground_truth"], where)
        mask = e.get("others_only")
        if mask is not None and len(mask) != len(gt):
            raise ValueError(f"{where}: {len(gt)} ground-truth boxes but {len(mask)} mask values")
        entries.append(
            DetectionEntry(
                sample_token=str(e["sample_token"]),
                agent=int(e["agent"]),
                boxes=boxes,
                scores=scores,
                ground_truth=gt,
                others_only=None if mask is None else np.asarray(mask, dtype=bool),
            )
        )
    return RunDetections(
        row=str(doc["row"]), label=str(doc["label"]), meta=dict(doc["meta"]), entries=tuple(entries)
    )
