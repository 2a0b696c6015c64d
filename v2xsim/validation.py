"""Checks a dataset against docs/schema.md: tokens, chains, files, point format, boxes, splits.

`validate_dataset` returns every problem found as a one-line message (empty list = valid); it
reads tables directly, not through `V2XSim`, so that a broken dataset is described, not crashed on.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from v2xsim.constants import (
    COMPLETE_MARKER,
    DEFAULT_VERSION,
    MAX_AGENT_INDEX,
    POINT_BYTES,
    POINT_DIMS,
    SPLIT_NAMES,
    SPLITS_FILE,
    TABLE_NAMES,
    WORK_DIR,
    agent_index_of_channel,
    is_version_name,
)
from v2xsim.errors import UserError
from v2xsim.files import read_json

#: (table, field, referenced table, may be empty) for single-token fields
REFERENCES: tuple[tuple[str, str, str, bool], ...] = (
    ("scene", "log_token", "log", False),
    ("scene", "first_sample_token", "sample", False),
    ("scene", "last_sample_token", "sample", False),
    ("sample", "scene_token", "scene", False),
    ("sample", "prev", "sample", True),
    ("sample", "next", "sample", True),
    ("sample_data", "sample_token", "sample", False),
    ("sample_data", "ego_pose_token", "ego_pose", False),
    ("sample_data", "calibrated_sensor_token", "calibrated_sensor", False),
    ("sample_data", "prev", "sample_data", True),
    ("sample_data", "next", "sample_data", True),
    ("calibrated_sensor", "sensor_token", "sensor", False),
    ("instance", "category_token", "category", False),
    ("instance", "first_annotation_token", "sample_annotation", False),
    ("instance", "last_annotation_token", "sample_annotation", False),
    ("sample_annotation", "sample_token", "sample", False),
    ("sample_annotation", "instance_token", "instance", False),
    ("sample_annotation", "visibility_token", "visibility", False),
    ("sample_annotation", "prev", "sample_annotation", True),
    ("sample_annotation", "next", "sample_annotation", True),
)
#: default upper bound of the ring value when the generation config does not give the channels
DEFAULT_MAX_CHANNELS = 128


def _finite(values: Any, n: int) -> bool:
    try:
        return len(values) == n and all(math.isfinite(float(v)) for v in values)
    except (TypeError, ValueError):
        return False


def _find_int(config: Any, wanted: str) -> int | None:
    """The first int under key `wanted` anywhere in the generation config, if any."""
    if isinstance(config, dict):
        for key, value in config.items():
            if key == wanted and isinstance(value, int) and not isinstance(value, bool):
                return value
            found = _find_int(value, wanted)
            if found is not None:
                return found
    return None


class ProblemList(list):
    """The problem lines `validate_dataset` gives: at most `limit_per_kind` lines of a kind,
    then one "... and N more" line; `total` counts every problem found, those lines cut too."""

    total: int = 0


class _Problems:
    def __init__(self, limit_per_kind: int = 20) -> None:
        self.lines: list[str] = []
        self._kinds: Counter[str] = Counter()
        self.limit = limit_per_kind

    def add(self, kind: str, message: str) -> None:
        self._kinds[kind] += 1
        if self._kinds[kind] <= self.limit:
            self.lines.append(message)

    def finish(self) -> ProblemList:
        lines = ProblemList(self.lines)
        for kind, n in self._kinds.items():
            if n > self.limit:
                lines.append(f"... and {n - self.limit} more {kind} problems")
        lines.total = sum(self._kinds.values())
        return lines


def validate_dataset(dataroot: Path, version: str, check_points: bool = True) -> ProblemList:
    """Every problem of the dataset at `dataroot`/`version` as a one-line message (of many of
    one kind, the first few and a count: `ProblemList.total` counts them all)."""
    if not is_version_name(version):  # as V2XSim and generate: `../ds` is no version name
        raise UserError(
            f"version {version!r} is not a version name like {DEFAULT_VERSION!r}: one folder "
            "name inside the dataset folder, not a path, '.' or '..'"
        )
    dataroot = Path(dataroot)
    root = dataroot / version
    if not dataroot.is_dir():
        what = "not a folder" if dataroot.exists() else "directory does not exist"
        raise UserError(f"no dataset at {dataroot} ({what})")
    if not root.is_dir():
        if (dataroot / WORK_DIR).exists():
            p = _Problems()
            p.add(
                "marker",
                f"incomplete dataset: generation did not finish (no {root}); rerun with --resume",
            )
            return p.finish()
        raise UserError(f"no dataset version {version} at {dataroot} (missing {root})")
    p = _Problems()
    if not (root / COMPLETE_MARKER).exists():
        p.add("marker", f"incomplete dataset: missing completion marker {root / COMPLETE_MARKER}")
        generation: dict[str, Any] = {}
    else:
        try:
            generation = read_json(root / COMPLETE_MARKER)
        except UserError as exc:
            p.add("json", str(exc))
            generation = {}
    tables: dict[str, list[dict]] = {}
    for name in TABLE_NAMES:
        try:
            table = read_json(root / f"{name}.json")
        except UserError as exc:
            p.add("json", str(exc))
            continue
        if not isinstance(table, list) or not all(
            isinstance(r, dict) and "token" in r for r in table
        ):
            p.add(
                "json", f"corrupt table {root / f'{name}.json'}: not a list of records with tokens"
            )
            continue
        tables[name] = table
    if len(tables) < len(TABLE_NAMES):
        return p.finish()
    if not _check_structure(tables, p):  # the checks below index, hash and iterate these fields
        return p.finish()

    index: dict[str, dict[str, dict]] = {}
    for name, table in tables.items():
        index[name] = {r["token"]: r for r in table}
        dup = len(table) - len(index[name])
        if dup:
            p.add("token", f"{name}: {dup} duplicate tokens")
    channel_of = _sample_data_channels(tables)
    _check_references(tables, index, p)
    _check_chains(tables, index, channel_of, p)
    _check_values(tables, p)
    _check_times(tables, index, p)
    _check_geometry(tables, p)
    _check_counts(generation, tables, channel_of, p)
    config = generation.get("generation", {})
    channels = _find_int(config, "channels") or DEFAULT_MAX_CHANNELS
    agents_range = (
        _find_int(config, "agents_min") or 1,
        _find_int(config, "agents_max") or MAX_AGENT_INDEX,
    )
    _check_samples(tables, channel_of, agents_range, p)
    _check_files(dataroot, tables, channel_of, channels, check_points, p)
    _check_splits(root, tables, p)
    return p.finish()


#: {table: {field: kind}} of the fields the checks index by, hash or iterate: "str", "str-list"
#: (a list of strings) or "str-dict" (strings to strings); every table's token is a string too
STRUCTURE: dict[str, dict[str, str]] = {name: {"token": "str"} for name in TABLE_NAMES}
for _table, _field, _target, _may_be_empty in REFERENCES:
    STRUCTURE[_table][_field] = "str"
STRUCTURE["scene"]["name"] = "str"
STRUCTURE["sensor"]["channel"] = "str"
STRUCTURE["sample_data"]["filename"] = "str"
STRUCTURE["sample"].update(data="str-dict", anns="str-list")
STRUCTURE["sample_annotation"]["attribute_tokens"] = "str-list"
STRUCTURE["map"]["log_tokens"] = "str-list"
_KIND_WORDS = {
    "str": "a string",
    "str-list": "a list of strings",
    "str-dict": "an object of strings to strings",
}


def _is_kind(value: Any, kind: str) -> bool:
    if kind == "str":
        return isinstance(value, str)
    if kind == "str-list":
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    return isinstance(value, dict) and all(isinstance(v, str) for v in value.values())


def _check_structure(tables: dict, p: _Problems) -> bool:
    """Whether every field of `STRUCTURE` is there and of its kind; a problem for each that is not
    (a `null` list or a list for a token made the checks after this one crash, session 63)."""
    fine = True
    for table, fields in STRUCTURE.items():
        for i, rec in enumerate(tables[table]):
            token = rec["token"]
            name = f"{table} {token}" if isinstance(token, str) else f"{table} record {i}"
            for field, kind in fields.items():
                if field not in rec:
                    problem = f"no {field} field"
                elif not _is_kind(rec[field], kind):
                    shown = repr(rec[field])
                    shown = shown if len(shown) <= 40 else shown[:37] + "..."
                    problem = f"{field} {shown} is not {_KIND_WORDS[kind]}"
                else:
                    continue
                p.add("type", f"{name}: {problem}")
                fine = False
    return fine


def _check_references(tables: dict, index: dict, p: _Problems) -> None:
    for table, field, target, may_be_empty in REFERENCES:
        for rec in tables[table]:
            value = rec.get(field)
            if value == "" and may_be_empty:
                continue
            if value not in index[target]:
                p.add("token", f"{table} {rec['token']}: {field} {value!r} is not a {target} token")
    for rec in tables["sample_annotation"]:
        for tok in rec.get("attribute_tokens", []):
            if tok not in index["attribute"]:
                p.add("token", f"sample_annotation {rec['token']}: attribute {tok!r} not found")
    logs_with_map = set()
    for rec in tables["map"]:
        for tok in rec.get("log_tokens", []):
            logs_with_map.add(tok)
            if tok not in index["log"]:
                p.add("token", f"map {rec['token']}: log token {tok!r} not found")
    for rec in tables["log"]:
        if rec["token"] not in logs_with_map:
            p.add("token", f"log {rec['token']}: no map lists it")
    for rec in tables["sample"]:
        for channel, tok in rec.get("data", {}).items():
            if tok not in index["sample_data"]:
                p.add("token", f"sample {rec['token']}: data[{channel}] {tok!r} not found")
        for tok in rec.get("anns", []):
            if tok not in index["sample_annotation"]:
                p.add("token", f"sample {rec['token']}: annotation {tok!r} not found")


def _walk(start: str, index: dict[str, dict], limit: int) -> list[str]:
    out, token = [], start
    while token and token in index and len(out) <= limit:
        out.append(token)
        token = index[token].get("next", "")
    return out


def _check_chains(tables: dict, index: dict, channel_of: dict, p: _Problems) -> None:
    for name in ("sample", "sample_data", "sample_annotation"):
        idx = index[name]
        for rec in tables[name]:
            nxt = rec.get("next", "")
            if nxt and nxt in idx and idx[nxt].get("prev") != rec["token"]:
                p.add("chain", f"{name} {rec['token']}: next's prev does not point back")
    samples = index["sample"]
    for scene in tables["scene"]:
        chain = _walk(scene.get("first_sample_token", ""), samples, len(samples))
        if len(chain) != scene.get("nbr_samples"):
            p.add(
                "chain",
                f"scene {scene['name']}: nbr_samples {scene.get('nbr_samples')} but the chain has {len(chain)}",
            )
        if chain and chain[-1] != scene.get("last_sample_token"):
            p.add("chain", f"scene {scene['name']}: last_sample_token is not the chain's end")
        if any(samples[t].get("scene_token") != scene["token"] for t in chain):
            p.add("chain", f"scene {scene['name']}: its chain runs into another scene")
        if chain and samples[chain[0]].get("prev", "") != "":
            p.add("chain", f"scene {scene['name']}: first_sample_token has a prev")
        times = [samples[t].get("timestamp") for t in chain]
        if all(isinstance(t, int) for t in times) and any(
            b <= a for a, b in zip(times, times[1:], strict=False)
        ):
            p.add("time", f"scene {scene['name']}: sample timestamps do not rise along its chain")
    per_instance = Counter(r.get("instance_token") for r in tables["sample_annotation"])
    anns = index["sample_annotation"]
    for inst in tables["instance"]:
        if per_instance[inst["token"]] != inst.get("nbr_annotations"):
            p.add(
                "chain",
                f"instance {inst['token']}: nbr_annotations {inst.get('nbr_annotations')} but {per_instance[inst['token']]} annotations",
            )
        first = inst.get("first_annotation_token", "")
        chain = _walk(first, anns, len(anns))
        if chain and chain[-1] != inst.get("last_annotation_token"):
            p.add(
                "chain", f"instance {inst['token']}: last_annotation_token is not the chain's end"
            )
        if first in anns and anns[first].get("prev", "") != "":
            p.add("chain", f"instance {inst['token']}: first_annotation_token has a prev")
        if len(chain) != inst.get("nbr_annotations"):
            p.add(
                "chain",
                f"instance {inst['token']}: nbr_annotations {inst.get('nbr_annotations')} but "
                f"the chain from first_annotation_token has {len(chain)}",
            )
        if any(anns[t].get("instance_token") != inst["token"] for t in chain):
            p.add("chain", f"instance {inst['token']}: its chain runs into another instance")
    sample_data = index["sample_data"]
    for sd in tables["sample_data"]:
        nxt = sd.get("next", "")
        if nxt in sample_data and channel_of.get(nxt) != channel_of.get(sd["token"]):
            p.add(
                "chain",
                f"sample_data {sd['token']}: next is on channel {channel_of.get(nxt)}, not "
                f"{channel_of.get(sd['token'])}",
            )
        prev = sd.get("prev", "")
        if sd.get("sample_token") in samples and prev == "":
            sample_prev = samples[sd["sample_token"]].get("prev", "")
            if sample_prev != "":
                p.add("chain", f"sample_data {sd['token']}: no prev, but its sample has one")


def _sample_data_channels(tables: dict) -> dict[str, str | None]:
    """sample_data token -> its sensor's channel."""
    sensor_channel = {r["token"]: r.get("channel") for r in tables["sensor"]}
    cs_channel = {
        r["token"]: sensor_channel.get(r.get("sensor_token")) for r in tables["calibrated_sensor"]
    }
    return {
        sd["token"]: cs_channel.get(sd.get("calibrated_sensor_token"))
        for sd in tables["sample_data"]
    }


#: (table, field, what it must be) of the typed nuScenes fields the devkit does arithmetic on
TYPED_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("sample", "timestamp", "int"),
    ("sample_data", "timestamp", "int"),
    ("ego_pose", "timestamp", "int"),
    ("sample_data", "is_key_frame", "bool"),
    ("sample_data", "num_points", "count"),
    ("sample_annotation", "num_lidar_pts", "count"),
    ("sample_annotation", "num_radar_pts", "count"),
    ("scene", "nbr_samples", "count"),
    ("instance", "nbr_annotations", "count"),
)


def _check_values(tables: dict, p: _Problems) -> None:
    """Types of the fields the devkit computes with (a timestamp in seconds, a count as a string
    or a truthy "false" load without complaint and break velocities and filters later)."""
    for table, field, kind in TYPED_FIELDS:
        for rec in tables[table]:
            value = rec.get(field)
            if kind == "bool":
                ok = isinstance(value, bool)
            else:
                ok = isinstance(value, int) and not isinstance(value, bool)
                ok = ok and (kind == "int" or value >= 0)
            if not ok:
                want = {"bool": "true or false", "int": "an integer", "count": "an integer >= 0"}
                p.add("type", f"{table} {rec['token']}: {field} {value!r} is not {want[kind]}")
    for ann in tables["sample_annotation"]:
        size = ann.get("size")
        if _finite(size, 3) and size[0] > size[1]:
            p.add(
                "box",
                f"sample_annotation {ann['token']}: size {size} has width > length "
                "(nuScenes sizes are (w, l, h))",
            )


def _check_times(tables: dict, index: dict, p: _Problems) -> None:
    """A sample_data and its ego_pose carry their sample's timestamp (every scan is a key frame
    taken at its sample's instant; `_check_chains` checks that samples' times rise)."""
    samples = index["sample"]
    poses = index["ego_pose"]
    for sd in tables["sample_data"]:
        sample = samples.get(sd.get("sample_token"))
        pose = poses.get(sd.get("ego_pose_token"))
        if sample is not None and sd.get("timestamp") != sample.get("timestamp"):
            p.add("time", f"sample_data {sd['token']}: timestamp is not its sample's")
        if pose is not None and pose.get("timestamp") != sd.get("timestamp"):
            p.add("time", f"sample_data {sd['token']}: its ego_pose has another timestamp")


def _check_counts(generation: dict, tables: dict, channel_of: dict, p: _Problems) -> None:
    """The completion marker's counts are the tables' (a marker of another run does not pass)."""
    scans = sum(
        1
        for channel in channel_of.values()
        if channel is not None and agent_index_of_channel(channel) is not None
    )
    actual = {
        "scenes": len(tables["scene"]),
        "frames": len(tables["sample"]),
        "scans": scans,
        "annotations": len(tables["sample_annotation"]),
    }
    for key, count in actual.items():
        if key in generation and generation[key] != count:
            p.add(
                "marker",
                f"{COMPLETE_MARKER}: {key} {generation[key]!r} but the tables hold {count}",
            )


def _check_samples(
    tables: dict, channel_of: dict, agents_range: tuple[int, int], p: _Problems
) -> None:
    actual: dict[str, dict[str, str]] = {r["token"]: {} for r in tables["sample"]}
    for sd in tables["sample_data"]:
        channel = channel_of[sd["token"]]
        # no channel (a broken sensor reference, reported as such): no agent to count
        if channel is not None and sd.get("sample_token") in actual and sd.get("is_key_frame"):
            actual[sd["sample_token"]][channel] = sd["token"]
    low, high = agents_range
    agents_of_scene: dict[str, set[tuple[int, ...]]] = {}
    for rec in tables["sample"]:
        data = actual[rec["token"]]
        if "data" in rec and rec["data"] != data:
            p.add("sample", f"sample {rec['token']}: stored data does not match its sample_data")
        agents = tuple(sorted(k for ch in data if (k := agent_index_of_channel(ch)) is not None))
        if not low <= len(agents) <= high or any(not 0 <= k <= MAX_AGENT_INDEX for k in agents):
            p.add(
                "agents",
                f"sample {rec['token']}: {len(agents)} agent channels {list(agents)} (allowed "
                f"{low}..{high} agents, k in 0..{MAX_AGENT_INDEX})",
            )
        agents_of_scene.setdefault(rec.get("scene_token"), set()).add(agents)
    scenes = {r["token"]: r for r in tables["scene"]}
    for token, sets in agents_of_scene.items():
        scene = scenes.get(token)
        if scene is None:
            continue  # a dangling scene token is a problem of its own
        if len(sets) > 1:
            p.add(
                "agents", f"scene {scene['name']}: its samples hold different agents {sorted(sets)}"
            )
            continue
        (ks,) = sets
        ids = scene.get("agent_vehicle_ids")
        if isinstance(ids, list) and ks and list(ks) != list(range(1, len(ids) + 1)):
            p.add(
                "agents",
                f"scene {scene['name']}: agents {list(ks)} but {len(ids)} agent_vehicle_ids "
                "(agent k rides agent_vehicle_ids[k - 1])",
            )


def _numeric_columns(records: list[dict], field: str, width: int) -> np.ndarray | None:
    """(N, width) float64 of every record's `field`, or None where any is missing, of another
    length or not numbers (the per-record checks then name them)."""
    try:
        values = np.array([r.get(field) for r in records], dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if values.shape != (len(records), width):
        return None
    return values


def _check_geometry(tables: dict, p: _Problems) -> None:
    """Boxes finite with positive sizes and unit rotations, poses finite. The tables are tested as
    arrays first; only the records that fail there (all of them where a table does not parse as
    numbers) go through the record-by-record checks that word the problem."""
    anns = tables["sample_annotation"]
    columns = [
        _numeric_columns(anns, f, w) for f, w in (("translation", 3), ("size", 3), ("rotation", 4))
    ]
    suspects = anns
    if all(c is not None for c in columns):
        translation, size, rotation = columns
        finite = np.isfinite(translation).all(1) & np.isfinite(size).all(1)
        finite &= np.isfinite(rotation).all(1)
        with np.errstate(invalid="ignore"):
            bad = (size.min(axis=1, initial=np.inf) <= 0) | (
                np.abs(np.linalg.norm(rotation, axis=1) - 1.0) > 1e-3
            )
        suspects = [anns[i] for i in np.flatnonzero(~finite | bad)]
    for ann in suspects:
        size = ann.get("size")
        if not (
            _finite(ann.get("translation"), 3)
            and _finite(size, 3)
            and _finite(ann.get("rotation"), 4)
        ):
            p.add("box", f"sample_annotation {ann['token']}: non-finite or malformed box")
        elif min(size) <= 0 or abs(np.linalg.norm(ann["rotation"]) - 1.0) > 1e-3:
            p.add(
                "box", f"sample_annotation {ann['token']}: non-positive size or non-unit rotation"
            )
    for name in ("ego_pose", "calibrated_sensor"):
        records = tables[name]
        translation = _numeric_columns(records, "translation", 3)
        rotation = _numeric_columns(records, "rotation", 4)
        suspects = records
        if translation is not None and rotation is not None:
            bad = ~(np.isfinite(translation).all(1) & np.isfinite(rotation).all(1))
            with np.errstate(invalid="ignore"):
                bad |= ~(np.abs(np.linalg.norm(rotation, axis=1) - 1.0) <= 1e-3)
            suspects = [records[i] for i in np.flatnonzero(bad)]
        for rec in suspects:
            if not (_finite(rec.get("translation"), 3) and _finite(rec.get("rotation"), 4)):
                p.add("pose", f"{name} {rec['token']}: non-finite or malformed pose")
            elif abs(np.linalg.norm(rec["rotation"]) - 1.0) > 1e-3:
                p.add("pose", f"{name} {rec['token']}: rotation is not a unit quaternion")


def _check_files(
    dataroot: Path,
    tables: dict,
    channel_of: dict,
    channels: int,
    check_points: bool,
    p: _Problems,
) -> None:
    for rec in tables["map"]:
        path = dataroot / str(rec.get("filename", ""))
        if not path.is_file():
            p.add("file", f"map {rec['token']}: missing file {rec.get('filename')}")
        elif not _is_image(path):
            p.add("file", f"map {rec['token']}: {rec.get('filename')} is not an image")
    seen: set[tuple[str, Any]] = set()
    for sd in tables["sample_data"]:
        name = str(sd.get("filename", ""))
        channel = channel_of.get(sd["token"])
        if (
            channel is not None
            and agent_index_of_channel(channel) is not None
            and not name.startswith(f"samples/{channel}/")
        ):
            p.add(
                "file",
                f"sample_data {sd['token']}: {channel}'s file {name} is not in samples/{channel}/",
            )
        expected = sd.get("num_points")
        if not isinstance(expected, int):
            expected = None  # its type is a problem of its own (`_check_values`)
        if (name, expected) in seen:
            continue  # the LIDAR_TOP alias shares its agent's file (and count)
        seen.add((name, expected))
        path = dataroot / name
        if not path.is_file():
            p.add("file", f"sample_data {sd['token']}: missing file {name}")
            continue
        size = path.stat().st_size
        if size % POINT_BYTES or (expected is not None and size != expected * POINT_BYTES):
            want = (
                f"{expected} points x {POINT_BYTES} = {expected * POINT_BYTES}"
                if expected is not None
                else f"a multiple of {POINT_BYTES}"
            )
            p.add("file", f"{name}: {size} bytes, expected {want} (truncated?)")
            continue
        if check_points:
            _check_points(name, np.fromfile(path, dtype="<f4").reshape(-1, POINT_DIMS), channels, p)


def _is_image(path: Path) -> bool:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            image.verify()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError):
        return False
    return True


def _check_points(name: str, pts: np.ndarray, channels: int, p: _Problems) -> None:
    if not np.isfinite(pts).all():
        p.add("points", f"{name}: non-finite values")
        return
    ring = pts[:, 4]
    if len(ring) and (
        ring.min() < 0 or ring.max() >= channels or not np.all(ring == np.round(ring))
    ):
        p.add("points", f"{name}: ring values outside 0..{channels - 1} or not integers")
    inten = pts[:, 3]
    if len(inten) and (inten.min() < 0 or inten.max() > 1):
        p.add("points", f"{name}: intensity outside [0, 1]")


def _check_splits(root: Path, tables: dict, p: _Problems) -> None:
    try:
        splits = read_json(root / SPLITS_FILE)
    except UserError as exc:
        p.add("split", str(exc))
        return
    if not isinstance(splits, dict):
        p.add("split", f"{root / SPLITS_FILE}: not an object of split -> scene names")
        return
    unknown = sorted(set(splits) - set(SPLIT_NAMES))
    if unknown:
        p.add("split", f"{SPLITS_FILE}: unknown splits {unknown} (allowed {list(SPLIT_NAMES)})")
    count = Counter(name for names in splits.values() for name in _names(names))
    scenes = {s.get("name") for s in tables["scene"]}
    for name in sorted(scenes, key=str):
        if count[name] != 1:
            p.add("split", f"scene {name}: in {count[name]} splits (must be in exactly one)")
    for name in sorted(set(count) - scenes, key=str):
        p.add("split", f"{SPLITS_FILE}: scene {name!r} is not in the scene table")


def _names(value: Any) -> Iterable[str]:
    return value if isinstance(value, list) else []
