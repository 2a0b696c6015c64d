"""Writes a dataset on disk: one scene job at a time (`write_scene`), then `finalize_dataset`.

A scene job writes its agents' point files under `samples/` and its provenance files, then its
table fragment `.v2xsim-work/scenes/<scene>.json` atomically: the fragment's presence is what
marks the scene complete. `finalize_dataset` merges every fragment into the 13 tables inside a
staging folder and renames it to `<version>/` in one step, with the completion marker inside.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sim.scratch import scratch_under
from v2xsim.constants import (
    COMPLETE_MARKER,
    MAPS_DIR,
    PROVENANCE_DIR,
    SAMPLES_DIR,
    SPLITS_FILE,
    TABLE_NAMES,
    WORK_DIR,
)
from v2xsim.errors import UserError
from v2xsim.files import read_json, write_bytes_atomic, write_json_atomic, write_points
from v2xsim.maps import write_class_png, write_map_png
from v2xsim.sources import SceneJobSource
from v2xsim.tables import SceneTables, assign_splits, merge_tables, point_file_path

_TEMP_NAME = re.compile(r"^\..*\.tmp-\d+$")


@dataclass(frozen=True)
class SceneSummary:
    """What one scene job wrote."""

    scene_index: int
    name: str
    frames: int
    scans: int
    points: int
    annotations: int


def scenes_dir(dataroot: Path) -> Path:
    return dataroot / WORK_DIR / "scenes"


def fragment_path(dataroot: Path, scene_index: int) -> Path:
    return scenes_dir(dataroot) / f"{scene_index:06d}.json"


def scratch_dir(dataroot: Path) -> Path:
    """Where running scene jobs keep SUMO's files (`sim.scratch`): inside the output, so that
    what a killed job leaves there is found and removed (`remove_temp_files`)."""
    return dataroot / WORK_DIR / "scratch"


def write_scene(
    dataroot: Path,
    source: SceneJobSource,
    scene_index: int,
    annotation_range_m: float,
    on_frame: Callable[[], None] | None = None,
) -> SceneSummary:
    """Simulate scene `scene_index` of `source` and write its points, provenance and fragment.

    A scene the simulation cannot make (sim's RuntimeError, e.g. too little traffic for the
    agents asked for) is a one-line `UserError` naming the scene.
    """
    try:
        with scratch_under(scratch_dir(dataroot)):
            return _write_scene(dataroot, source, scene_index, annotation_range_m, on_frame)
    except RuntimeError as exc:
        message = str(exc)
        if not message.startswith(f"scene {scene_index}"):
            message = f"scene {scene_index}: {message}"
        raise UserError(message) from exc


def _write_scene(
    dataroot: Path,
    source: SceneJobSource,
    scene_index: int,
    annotation_range_m: float,
    on_frame: Callable[[], None] | None = None,
) -> SceneSummary:
    info, frames = source.scene(scene_index)
    builder = SceneTables(info, source.town, annotation_range_m)
    n_frames = n_scans = n_points = 0
    for frame in frames:
        for agent in frame.agents:
            rel = point_file_path(info.name, frame.frame_index, agent.agent_index)
            write_points(dataroot / rel, agent.points_lidar)
            n_scans += 1
            n_points += len(agent.points_lidar)
        builder.add_frame(frame)
        n_frames += 1
        if on_frame is not None:
            on_frame()
    tables = builder.finish()
    prov = dataroot / PROVENANCE_DIR / info.name
    for name, text in sorted(info.provenance.items()):
        write_bytes_atomic(prov / name, text.encode("utf-8"))
    scene_meta = {
        "scene_index": info.scene_index,
        "name": info.name,
        "junction_id": str(info.junction_id),
        "junction_xy_m": [float(v) for v in info.junction_xy_m],
        "agent_vehicle_ids": list(info.agent_vehicle_ids),
        "start_time_us": int(info.start_time_us),
        "town": source.town,
        "seed": source.seed,
        "source": source.describe(),
    }
    write_bytes_atomic(prov / "scene.json", json.dumps(scene_meta, indent=1).encode("utf-8"))
    summary = SceneSummary(
        scene_index=scene_index,
        name=info.name,
        frames=n_frames,
        scans=n_scans,
        points=n_points,
        annotations=len(tables["sample_annotation"]),
    )
    write_json_atomic(
        fragment_path(dataroot, scene_index), {"summary": asdict(summary), "tables": tables}
    )
    return summary


def completed_scenes(dataroot: Path) -> set[int]:
    """Scene indices whose fragment exists (complete scene jobs)."""
    d = scenes_dir(dataroot)
    if not d.is_dir():
        return set()
    return {int(p.stem) for p in d.glob("*.json") if p.stem.isdigit()}


def remove_temp_files(dataroot: Path) -> int:
    """Delete temporary files left by a killed writer (`.<name>.tmp-<pid>`) and the SUMO
    scratch folders of killed scene jobs; returns the count of files and folders removed.
    Only call it while no scene job of `dataroot` runs."""
    removed = 0
    scratch = scratch_dir(dataroot)
    if scratch.is_dir():
        for folder in sorted(scratch.iterdir()):
            # a killed job's randomTrips.py may still be finishing in its folder: never fail
            shutil.rmtree(folder, ignore_errors=True) if folder.is_dir() else folder.unlink()
            removed += 1
    for top in (SAMPLES_DIR, PROVENANCE_DIR, MAPS_DIR, WORK_DIR):
        for dirpath, _, filenames in os.walk(dataroot / top):
            for name in filenames:
                if _TEMP_NAME.match(name):
                    os.remove(os.path.join(dirpath, name))
                    removed += 1
    return removed


def finalize_dataset(
    dataroot: Path,
    version: str,
    source: SceneJobSource,
    scene_indices: Sequence[int],
    generation: dict[str, Any],
    only_split: str | None = None,
) -> dict[str, Any]:
    """Merge the fragments of `scene_indices` into the final tables and publish `<version>/`
    atomically; `only_split` puts every scene in that split (`assign_splits`).

    Returns the completion marker's content (counts + `generation`).
    """
    fragments: list[dict[str, Any]] = []
    summaries: list[dict[str, Any]] = []
    for i in scene_indices:
        doc = read_json(fragment_path(dataroot, i))
        fragments.append(doc["tables"])
        summaries.append(doc["summary"])
    names = [s["name"] for s in summaries]
    splits = assign_splits(names, source.seed, only_split)
    raster = source.town_raster()
    tables = merge_tables(fragments, source.town, splits, raster)
    write_map_png(dataroot / tables["map"][0]["filename"], raster)
    write_class_png(dataroot / tables["map"][0]["classes_filename"], raster)
    remove_temp_files(dataroot)

    marker = {
        "complete": True,
        "version": version,
        "scenes": len(names),
        "frames": sum(s["frames"] for s in summaries),
        "scans": sum(s["scans"] for s in summaries),
        "points": sum(s["points"] for s in summaries),
        "annotations": sum(s["annotations"] for s in summaries),
        "splits": {k: len(v) for k, v in splits.items()},
        "generation": generation,
    }
    staging = dataroot / WORK_DIR / f"{version}.staging"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    for name in TABLE_NAMES:
        write_json_atomic(staging / f"{name}.json", tables[name])
    write_json_atomic(staging / SPLITS_FILE, splits)
    write_bytes_atomic(staging / COMPLETE_MARKER, json.dumps(marker, indent=1).encode("utf-8"))
    os.replace(staging, dataroot / version)
    shutil.rmtree(dataroot / WORK_DIR)
    return marker


def dataset_entries(version: str) -> Sequence[str]:
    """Top-level names a v2xsim dataset folder may hold (what --overwrite may delete)."""
    return (version, SAMPLES_DIR, MAPS_DIR, PROVENANCE_DIR, WORK_DIR)
