"""Builds the 13 nuScenes table records (docs/schema.md) from sim's key frames.

Pure record building: no files. `SceneTables` turns one scene's `KeyFrame`s into that scene's
records (its fragment); `merge_tables` joins the fragments of every scene with the static tables,
the map record and the split into the final tables. Tokens are MD5s of readable keys, so the same
inputs always give the same bytes.
"""

from __future__ import annotations

import datetime
import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sim.geometry import quaternion_from_rotation, quaternion_from_yaw
from sim.records import STATIC_HIT_ID, KeyFrame, SceneInfo
from v2xsim.constants import (
    ATTRIBUTES,
    CATEGORIES,
    MAP_METRES_PER_PIXEL,
    MAPS_DIR,
    MAX_AGENT_INDEX,
    MOVING_SPEED_MPS,
    PROVENANCE_DIR,
    REFERENCE_CHANNEL,
    SAMPLES_DIR,
    SPLIT_FRACTIONS,
    SPLIT_NAMES,
    TABLE_NAMES,
    VISIBILITY_LEVELS,
    agent_channel,
    category_of_model,
    point_file_name,
)
from v2xsim.sources import Raster

Record = dict[str, Any]
Tables = dict[str, list[Record]]

#: tables whose records belong to one scene (the rest are shared by the whole dataset)
SCENE_TABLES: tuple[str, ...] = (
    "scene",
    "log",
    "sample",
    "sample_data",
    "ego_pose",
    "calibrated_sensor",
    "instance",
    "sample_annotation",
)


def make_token(*parts: object) -> str:
    """32-hex-digit token of a readable key, e.g. make_token("sample", "scene_0001", 7)."""
    return hashlib.md5("/".join(str(p) for p in parts).encode("utf-8")).hexdigest()


def _floats(values: np.ndarray, decimals: int) -> list[float]:
    return [round(float(v), decimals) for v in np.asarray(values, dtype=np.float64).ravel()]


def point_file_path(scene_name: str, frame_index: int, agent_index: int) -> str:
    """Dataroot-relative `samples/LIDAR_TOP_id_<k>/<scene>_<frame>.pcd.bin`."""
    return f"{SAMPLES_DIR}/{agent_channel(agent_index)}/{point_file_name(scene_name, frame_index)}"


def sensor_channels() -> list[str]:
    """Every channel of the sensor table: agents 0..5 and the reference alias."""
    return [agent_channel(k) for k in range(MAX_AGENT_INDEX + 1)] + [REFERENCE_CHANNEL]


def static_tables() -> Tables:
    """The category, attribute, visibility and sensor tables (the same for every dataset)."""
    return {
        "category": [
            {"token": make_token("category", name), "name": name, "description": desc}
            for name, desc in CATEGORIES
        ],
        "attribute": [
            {"token": make_token("attribute", name), "name": name, "description": desc}
            for name, desc in ATTRIBUTES
        ],
        "visibility": [
            {"token": token, "level": level, "description": desc}
            for token, level, desc, _ in VISIBILITY_LEVELS
        ],
        "sensor": [
            {"token": make_token("sensor", ch), "channel": ch, "modality": "lidar"}
            for ch in sensor_channels()
        ],
    }


def seen_share(hits: np.ndarray, is_own: np.ndarray) -> float:
    """The share of a vehicle's observers whose sweep hits it: `hits` (A,) points of each agent
    on it, `is_own` (A,) which agent rides in it. An agent vehicle's own LiDAR never hits it, so
    it is left out of its observers (0 without any)."""
    observers = ~np.asarray(is_own, dtype=bool)
    n = int(observers.sum())
    return float((np.asarray(hits)[observers] > 0).sum() / n) if n else 0.0


def visibility_token(share_of_agents: float) -> str:
    """Visibility level token of the share (0..1) of agents whose sweep hits a vehicle."""
    token = VISIBILITY_LEVELS[0][0]
    for level_token, _, _, lower in VISIBILITY_LEVELS:
        if share_of_agents >= lower - 1e-9:
            token = level_token
    return token


class SceneTables:
    """Accumulates one scene's records frame by frame (`add_frame`), then `finish()`es them."""

    def __init__(self, info: SceneInfo, town: str, annotation_range_m: float) -> None:
        self.info = info
        self.town = town
        self.annotation_range_m = float(annotation_range_m)
        self.scene_name = info.name
        self.tables: Tables = {name: [] for name in SCENE_TABLES}
        self._cs_tokens: set[str] = set()
        self._last_sd: dict[str, Record] = {}
        self._last_sample: Record | None = None
        self._instances: dict[str, Record] = {}
        self._last_ann: dict[str, Record] = {}
        self._attr_moving = make_token("attribute", ATTRIBUTES[0][0])
        self._attr_stopped = make_token("attribute", ATTRIBUTES[1][0])

    # ---------------------------------------------------------------- helpers
    def _calibrated_sensor(self, channel: str, ego_SE3_lidar: np.ndarray) -> str:
        translation = _floats(ego_SE3_lidar[:3, 3], 6)
        rotation = _floats(quaternion_from_rotation(ego_SE3_lidar[:3, :3]), 9)
        token = make_token("calibrated_sensor", self.scene_name, channel, translation, rotation)
        if token not in self._cs_tokens:
            self._cs_tokens.add(token)
            self.tables["calibrated_sensor"].append(
                {
                    "token": token,
                    "sensor_token": make_token("sensor", channel),
                    "translation": translation,
                    "rotation": rotation,
                    "camera_intrinsic": [],
                }
            )
        return token

    def _sample_data(self, record: Record, channel: str) -> None:
        prev = self._last_sd.get(channel)
        if prev is not None:
            prev["next"] = record["token"]
            record["prev"] = prev["token"]
        self._last_sd[channel] = record
        self.tables["sample_data"].append(record)

    # ---------------------------------------------------------------- frames
    def add_frame(self, frame: KeyFrame) -> None:
        """Add one key frame: its sample, every agent's scan records and the annotations."""
        scene, f = self.scene_name, frame.frame_index
        sample_token = make_token("sample", scene, f)
        sample: Record = {
            "token": sample_token,
            "timestamp": int(frame.timestamp_us),
            "prev": "",
            "next": "",
            "scene_token": make_token("scene", scene),
            "frame_index": int(f),
            "data": {},
            "anns": [],
        }
        if self._last_sample is not None:
            self._last_sample["next"] = sample_token
            sample["prev"] = self._last_sample["token"]
        self._last_sample = sample
        self.tables["sample"].append(sample)

        agents = sorted(frame.agents, key=lambda a: a.agent_index)
        for agent in agents:
            channel = agent_channel(agent.agent_index)
            pose_token = make_token("ego_pose", scene, f, channel)
            self.tables["ego_pose"].append(
                {
                    "token": pose_token,
                    "timestamp": int(frame.timestamp_us),
                    "rotation": _floats(quaternion_from_rotation(agent.global_SE3_ego[:3, :3]), 9),
                    "translation": _floats(agent.global_SE3_ego[:3, 3], 6),
                }
            )
            sample["data"][channel] = self._lidar_sample_data(
                frame, sample_token, channel, agent, pose_token
            )
        if agents:  # the devkit's renderers need a channel named LIDAR_TOP: the lowest agent
            ref = agents[0]
            sample["data"][REFERENCE_CHANNEL] = self._lidar_sample_data(
                frame,
                sample_token,
                REFERENCE_CHANNEL,
                ref,
                make_token("ego_pose", scene, f, agent_channel(ref.agent_index)),
            )
        self._annotations(frame, sample, agents)

    def _lidar_sample_data(
        self, frame: KeyFrame, sample_token: str, channel: str, agent, pose_token: str
    ) -> str:
        """Add the sample_data of `agent`'s scan under `channel`; returns its token."""
        scene, f = self.scene_name, frame.frame_index
        token = make_token("sample_data", scene, f, channel)
        self._sample_data(
            {
                "token": token,
                "sample_token": sample_token,
                "ego_pose_token": pose_token,
                "calibrated_sensor_token": self._calibrated_sensor(channel, agent.ego_SE3_lidar),
                "timestamp": int(frame.timestamp_us),
                "fileformat": "pcd",
                "is_key_frame": True,
                "height": 0,
                "width": 0,
                "filename": point_file_path(scene, f, agent.agent_index),
                "prev": "",
                "next": "",
                "num_points": int(len(agent.points_lidar)),
            },
            channel,
        )
        return token

    def _annotations(self, frame: KeyFrame, sample: Record, agents: Sequence) -> None:
        vehicles = frame.vehicles
        if not vehicles:
            return
        n_veh = len(vehicles)
        centers = np.array([v.center_global_m for v in vehicles], dtype=np.float64).reshape(-1, 3)
        hits = np.zeros(
            (len(agents), n_veh), dtype=np.int64
        )  # (A, V) points of agent a on vehicle v
        for a, agent in enumerate(agents):
            ids = np.asarray(agent.hit_ids)
            ids = ids[(ids != STATIC_HIT_ID) & (ids >= 0) & (ids < n_veh)]
            hits[a] = np.bincount(ids, minlength=n_veh)[:n_veh]
        if agents:
            agent_xy = np.array([a.global_SE3_ego[:2, 3] for a in agents])
            dist = np.linalg.norm(centers[:, None, :2] - agent_xy[None, :, :], axis=-1)  # (V, A)
            keep = dist.min(axis=1) <= self.annotation_range_m
        else:
            keep = np.zeros(n_veh, bool)
        agent_vehicles = [a.vehicle_id for a in agents]
        scene, f = self.scene_name, frame.frame_index
        for v in np.flatnonzero(keep):
            veh = vehicles[v]
            share = seen_share(hits[:, v], np.array(agent_vehicles) == veh.vehicle_id)
            instance = self._instances.get(veh.vehicle_id)
            ann_token = make_token("sample_annotation", scene, f, veh.vehicle_id)
            if instance is None:
                instance = {
                    "token": make_token("instance", scene, veh.vehicle_id),
                    "category_token": make_token("category", category_of_model(veh.model)),
                    "nbr_annotations": 0,
                    "first_annotation_token": ann_token,
                    "last_annotation_token": ann_token,
                    "model": veh.model,
                    "vehicle_id": veh.vehicle_id,
                }
                self._instances[veh.vehicle_id] = instance
                self.tables["instance"].append(instance)
            record: Record = {
                "token": ann_token,
                "sample_token": sample["token"],
                "instance_token": instance["token"],
                "visibility_token": visibility_token(share),
                "attribute_tokens": [
                    self._attr_moving if veh.speed_mps > MOVING_SPEED_MPS else self._attr_stopped
                ],
                "translation": _floats(veh.center_global_m, 6),
                "size": _floats(veh.size_wlh_m, 6),
                "rotation": _floats(quaternion_from_yaw(float(veh.yaw_rad)), 9),
                "prev": "",
                "next": "",
                "num_lidar_pts": int(hits[:, v].sum()),
                "num_radar_pts": 0,
                "model": veh.model,
            }
            prev = self._last_ann.get(veh.vehicle_id)
            if prev is not None:
                prev["next"] = ann_token
                record["prev"] = prev["token"]
            self._last_ann[veh.vehicle_id] = record
            instance["nbr_annotations"] += 1
            instance["last_annotation_token"] = ann_token
            self.tables["sample_annotation"].append(record)
            sample["anns"].append(ann_token)

    # ---------------------------------------------------------------- finish
    def finish(self) -> Tables:
        """The scene's records; the scene's split is filled in by `merge_tables`."""
        info, scene = self.info, self.scene_name
        samples = self.tables["sample"]
        if not samples:
            raise ValueError(f"scene {scene} has no key frames")
        log_token = make_token("log", scene)
        start = datetime.datetime(1970, 1, 1) + datetime.timedelta(
            microseconds=int(info.start_time_us)
        )
        self.tables["log"] = [
            {
                "token": log_token,
                "logfile": f"{PROVENANCE_DIR}/{scene}/",
                "vehicle": ",".join(info.agent_vehicle_ids),
                "date_captured": start.date().isoformat(),
                "location": self.town,
            }
        ]
        self.tables["scene"] = [
            {
                "token": make_token("scene", scene),
                "log_token": log_token,
                "nbr_samples": len(samples),
                "first_sample_token": samples[0]["token"],
                "last_sample_token": samples[-1]["token"],
                "name": scene,
                "description": "",
                "junction_id": str(info.junction_id),
                "agent_vehicle_ids": list(info.agent_vehicle_ids),
                "split": "",
            }
        ]
        return self.tables


def assign_splits(
    scene_names: Sequence[str], seed: int, only: str | None = None
) -> dict[str, list[str]]:
    """Scene names per split, about 80/9/11 %; a seeded permutation picks which scene goes where.

    With 3 or more scenes val and test get at least one scene; 2 scenes -> train + test; 1 -> train.
    `only` (a split name): every scene in that split, the others empty (a held-out set of new
    scenes). Each list keeps the scenes' order.
    """
    if only is not None:
        if only not in SPLIT_NAMES:
            raise ValueError(f"split {only!r}; allowed: {', '.join(SPLIT_NAMES)}")
        return {s: list(scene_names) if s == only else [] for s in SPLIT_NAMES}
    n = len(scene_names)
    if n >= 3:
        n_val = max(1, round(SPLIT_FRACTIONS["val"] * n))
        n_test = max(1, round(SPLIT_FRACTIONS["test"] * n))
    else:
        n_val, n_test = 0, 1 if n == 2 else 0
    order = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5B117])).permutation(n)
    which: dict[int, str] = {}
    for rank, i in enumerate(order):
        which[int(i)] = "test" if rank < n_test else "val" if rank < n_test + n_val else "train"
    return {s: [name for i, name in enumerate(scene_names) if which[i] == s] for s in SPLIT_NAMES}


def map_record(town: str, log_tokens: Sequence[str], raster: Raster) -> Record:
    """The map table record: the devkit mask `maps/<town>.png` (0.1 m, origin (0, 0)) plus the
    class raster `maps/<town>_classes.png` at its own resolution and origin."""
    return {
        "token": make_token("map", town),
        "log_tokens": list(log_tokens),
        "category": "semantic_prior",
        "filename": f"{MAPS_DIR}/{town}.png",
        "metres_per_pixel": MAP_METRES_PER_PIXEL,
        "origin_xy_m": [0.0, 0.0],
        "classes_filename": f"{MAPS_DIR}/{town}_classes.png",
        "classes_metres_per_pixel": float(raster.metres_per_pixel),
        "classes_origin_xy_m": [float(v) for v in raster.origin_xy_m],
        "class_names": list(raster.class_names),
    }


def merge_tables(
    fragments: Sequence[Mapping[str, list[Record]]],
    town: str,
    splits: Mapping[str, list[str]],
    raster: Raster,
) -> Tables:
    """The 13 final tables from every scene's fragment (in scene order) plus the shared tables."""
    split_of = {name: split for split, names in splits.items() for name in names}
    tables: Tables = {name: [] for name in TABLE_NAMES}
    tables.update(static_tables())
    for fragment in fragments:
        for name in SCENE_TABLES:
            tables[name].extend(fragment[name])
    for scene in tables["scene"]:
        split = split_of[scene["name"]]
        scene["split"] = split
        scene["description"] = (
            f"junction {scene['junction_id']}, {len(scene['agent_vehicle_ids'])} agents, "
            f"split={split}"
        )
    tables["map"] = [map_record(town, [log["token"] for log in tables["log"]], raster)]
    return tables
