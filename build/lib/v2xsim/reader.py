"""`V2XSim`: the devkit-style reader of a v2xsim dataset, with the multi-agent helpers.

Tables are loaded once and their reverse indexes built once; every lookup after that is a dict
read. Frames: "sensor" = agent k's LiDAR frame (x forward, y left, z up), "ego" = its vehicle
frame, "global" = SUMO network metres. T(j -> i) = inv(cs_i) . inv(pose_i) . pose_j . cs_j.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.geometry import (
    bev_box_corners,
    inverse_se3,
    rotation_from_quaternion,
    se3_from_quaternion_translation,
    transform_points,
)
from v2xsim.constants import (
    COMPLETE_MARKER,
    DEFAULT_DATAROOT,
    DEFAULT_VERSION,
    SPLIT_NAMES,
    SPLITS_FILE,
    TABLE_NAMES,
    WORK_DIR,
    agent_channel,
    agent_index_of_channel,
    is_version_name,
)
from v2xsim.errors import UserError
from v2xsim.files import read_json, read_points

FRAMES = ("sensor", "ego", "global")


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


#: float32 points on a box face are up to 1e-5 m outside it (`AgentBox.contains`)
POINT_ON_FACE_MARGIN_M = 1e-3


@dataclass(frozen=True, eq=False)
class AgentBox:
    """A ground-truth vehicle box in one agent's LiDAR frame."""

    token: str  #: sample_annotation token
    instance_token: str
    model: str  #: car model, e.g. "tesla.model3"
    category: str  #: nuScenes category, e.g. "vehicle.car"
    center_m: np.ndarray  #: (3,) float64 box centre in the agent's LiDAR frame
    size_wlh_m: np.ndarray  #: (3,) float64 width, length, height
    yaw_rad: float  #: heading about +z of the LiDAR frame, counter-clockwise from +x
    num_lidar_pts: int  #: points of ALL agents of the sample that hit this vehicle

    def bev_corners(self) -> np.ndarray:
        """(4, 2) BEV corners (counter-clockwise) in the agent's LiDAR frame."""
        x, y, _ = self.center_m
        w, length, _ = self.size_wlh_m
        return bev_box_corners(np.array([[x, y, w, length, self.yaw_rad]]))[0]

    def contains(self, points: np.ndarray, margin_m: float = POINT_ON_FACE_MARGIN_M) -> np.ndarray:
        """(N,) bool: which of (N, >=3) points (same LiDAR frame) lie inside the box (+ margin).

        A vehicle's points lie on its box's faces (its mesh fills the box), and float32 rounds
        about half of them just outside; the default margin keeps them. With ``margin_m=0``
        (as the devkit's ``points_in_box``) 29 % of a car's points are missed.
        """
        xyz = np.asarray(points, dtype=np.float64)[:, :3] - self.center_m
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        along = xyz[:, 0] * c + xyz[:, 1] * s
        across = -xyz[:, 0] * s + xyz[:, 1] * c
        w, length, h = self.size_wlh_m / 2.0 + margin_m
        return (np.abs(along) <= length) & (np.abs(across) <= w) & (np.abs(xyz[:, 2]) <= h)


class V2XSim:
    """A v2xsim dataset: `get`/`getind`/`field2token` like `NuScenes`, tables as attributes."""

    def __init__(
        self,
        version: str = DEFAULT_VERSION,
        dataroot: str | Path = DEFAULT_DATAROOT,
        verbose: bool = False,
    ) -> None:
        if not is_version_name(version):
            raise UserError(
                f"version {version!r} is not a version name like {DEFAULT_VERSION!r}; the "
                "dataset's folder is `dataroot` (V2XSim(version, dataroot), as NuScenes)"
            )
        self.version = version
        self.dataroot = Path(dataroot)
        self.verbose = verbose
        self.table_names = list(TABLE_NAMES)
        root = self.table_root
        if not self.dataroot.is_dir():  # the same words as validate_dataset
            what = "not a folder" if self.dataroot.exists() else "directory does not exist"
            raise UserError(f"no dataset at {self.dataroot} ({what})")
        if not root.is_dir():
            if (self.dataroot / WORK_DIR).exists():
                raise UserError(
                    f"dataset at {self.dataroot} is incomplete (generation did not finish); "
                    "rerun `v2xsim generate --resume`"
                )
            raise UserError(f"no dataset version {version} at {self.dataroot} (missing {root})")
        if not (root / COMPLETE_MARKER).exists():
            again = (
                "rerun `v2xsim generate --resume`"
                if (self.dataroot / WORK_DIR).exists()
                else "no interrupted generation to resume there: write it again with "
                "`v2xsim generate --overwrite`"
            )
            raise UserError(
                f"dataset at {self.dataroot} is incomplete (missing {root / COMPLETE_MARKER}); "
                + again
            )
        self.generation: dict[str, Any] = read_json(root / COMPLETE_MARKER)
        with _gc_paused():  # ~1M small dicts: the cyclic GC would rescan them again and again
            for name in TABLE_NAMES:
                setattr(self, name, self._load_table(name))
            self.splits: dict[str, list[str]] = read_json(root / SPLITS_FILE)
            self._make_reverse_index()
        self.category: list[dict]
        self.attribute: list[dict]
        self.visibility: list[dict]
        self.instance: list[dict]
        self.sensor: list[dict]
        self.calibrated_sensor: list[dict]
        self.ego_pose: list[dict]
        self.log: list[dict]
        self.scene: list[dict]
        self.sample: list[dict]
        self.sample_data: list[dict]
        self.sample_annotation: list[dict]
        self.map: list[dict]

    @property
    def table_root(self) -> Path:
        return self.dataroot / self.version

    def _load_table(self, name: str) -> list[dict]:
        path = self.table_root / f"{name}.json"
        table = read_json(path)
        if not isinstance(table, list):
            raise UserError(f"corrupt table {path}: expected a JSON list of records")
        return table

    def _make_reverse_index(self) -> None:
        self._token2ind: dict[str, dict[str, int]] = {
            name: {rec["token"]: i for i, rec in enumerate(getattr(self, name))}
            for name in TABLE_NAMES
        }
        sensor_channel = {rec["token"]: rec["channel"] for rec in self.sensor}
        cs_channel = {
            rec["token"]: sensor_channel[rec["sensor_token"]] for rec in self.calibrated_sensor
        }
        category_name = {rec["token"]: rec["name"] for rec in self.category}
        inst_category = {
            rec["token"]: category_name[rec["category_token"]] for rec in self.instance
        }
        samples = self.sample
        sample_ind = self._token2ind["sample"]
        for rec in samples:
            rec["data"] = {}
            rec["anns"] = []
        for rec in self.sample_data:
            channel = cs_channel[rec["calibrated_sensor_token"]]
            rec["channel"] = channel
            rec["sensor_modality"] = "lidar"
            if rec["is_key_frame"]:
                samples[sample_ind[rec["sample_token"]]]["data"][channel] = rec["token"]
        for rec in self.sample_annotation:
            rec["category_name"] = inst_category[rec["instance_token"]]
            samples[sample_ind[rec["sample_token"]]]["anns"].append(rec["token"])
        self._sample_agents: dict[str, list[int]] = {}
        for rec in samples:
            ks = (agent_index_of_channel(ch) for ch in rec["data"])
            self._sample_agents[rec["token"]] = sorted(k for k in ks if k is not None)
        self._scene_samples: dict[str, list[str]] = {}
        for scene in self.scene:
            tokens, token = [], scene["first_sample_token"]
            while token:
                tokens.append(token)
                token = samples[sample_ind[token]]["next"]
                if len(tokens) > len(samples):
                    raise UserError(f"scene {scene['name']}: its sample chain loops (run validate)")
            self._scene_samples[scene["token"]] = tokens
        self._scene_by_name = {rec["name"]: rec for rec in self.scene}

    # ------------------------------------------------------------ devkit-style lookups
    def get(self, table_name: str, token: str) -> dict:
        """The record of `token` in `table_name` (constant time)."""
        index = self.getind(table_name, token)  # an unknown table is a ValueError, as there
        return getattr(self, table_name)[index]

    def getind(self, table_name: str, token: str) -> int:
        """Index of `token`'s record in `table_name`."""
        if table_name not in self._token2ind:
            raise ValueError(f"unknown table {table_name!r}; tables: {', '.join(TABLE_NAMES)}")
        try:
            return self._token2ind[table_name][token]
        except KeyError:
            raise KeyError(f"no {table_name} record with token {token!r}") from None

    def has_token(self, table_name: str, token: str) -> bool:
        """Whether `table_name` holds a record with `token`."""
        return token in self._token2ind.get(table_name, {})

    def field2token(self, table_name: str, field: str, query: Any) -> list[str]:
        """Tokens of the records whose `field` equals `query` (a linear scan, as in the devkit)."""
        return [rec["token"] for rec in getattr(self, table_name) if rec.get(field) == query]

    # ------------------------------------------------------------ scenes and splits
    def split_scenes(self, split: str) -> list[dict]:
        """Scene records of `split` ("train", "val" or "test"), in dataset order."""
        if split not in SPLIT_NAMES:
            raise ValueError(f"unknown split {split!r}; splits: {', '.join(SPLIT_NAMES)}")
        return [self._scene_by_name[name] for name in self.splits.get(split, [])]

    def scene_sample_tokens(self, scene_token: str) -> list[str]:
        """The scene's sample tokens in time order."""
        try:
            return list(self._scene_samples[scene_token])
        except KeyError:
            raise KeyError(f"no scene with token {scene_token!r}") from None

    def sample_agents(self, sample_token: str) -> list[int]:
        """Sorted agent indices k present in the sample (its LIDAR_TOP_id_k channels)."""
        try:
            return list(self._sample_agents[sample_token])
        except KeyError:
            raise KeyError(f"no sample with token {sample_token!r}") from None

    # ------------------------------------------------------------ agents
    def agent_sample_data(self, sample_token: str, k: int) -> dict:
        """The sample_data record of agent k in the sample."""
        data = self.get("sample", sample_token)["data"]
        channel = agent_channel(k)
        if channel not in data:
            raise KeyError(
                f"agent {k} not in sample {sample_token}; agents: {self.sample_agents(sample_token)}"
            )
        return self.get("sample_data", data[channel])

    def ego_SE3_lidar(self, sample_token: str, k: int) -> np.ndarray:
        """(4, 4) float64 calibrated sensor of agent k (LiDAR -> ego)."""
        sd = self.agent_sample_data(sample_token, k)
        cs = self.get("calibrated_sensor", sd["calibrated_sensor_token"])
        return se3_from_quaternion_translation(cs["rotation"], cs["translation"])

    def global_SE3_ego(self, sample_token: str, k: int) -> np.ndarray:
        """(4, 4) float64 ego pose of agent k (ego -> global)."""
        sd = self.agent_sample_data(sample_token, k)
        pose = self.get("ego_pose", sd["ego_pose_token"])
        return se3_from_quaternion_translation(pose["rotation"], pose["translation"])

    def global_SE3_lidar(self, sample_token: str, k: int) -> np.ndarray:
        """(4, 4) float64 agent k's LiDAR -> global."""
        return self.global_SE3_ego(sample_token, k) @ self.ego_SE3_lidar(sample_token, k)

    def lidar_i_SE3_lidar_j(self, sample_token: str, i: int, j: int) -> np.ndarray:
        """(4, 4) float64 T(j -> i) = inv(cs_i) . inv(pose_i) . pose_j . cs_j."""
        return inverse_se3(self.global_SE3_lidar(sample_token, i)) @ self.global_SE3_lidar(
            sample_token, j
        )

    def agent_points(self, sample_token: str, k: int, frame: str = "sensor") -> np.ndarray:
        """(N, 5) float32 (x, y, z, intensity, ring) of agent k in `frame` (sensor|ego|global)."""
        if frame not in FRAMES:
            raise ValueError(f"unknown frame {frame!r}; frames: {', '.join(FRAMES)}")
        sd = self.agent_sample_data(sample_token, k)
        points = read_points(self.dataroot / sd["filename"])
        if frame == "sensor":
            return points
        transform = (
            self.ego_SE3_lidar(sample_token, k)
            if frame == "ego"
            else self.global_SE3_lidar(sample_token, k)
        )
        return transform_points(transform, points).astype(np.float32)

    def agent_vehicle_id(self, sample_token: str, k: int) -> str:
        """SUMO id of the vehicle carrying agent k in this sample's scene.

        KeyError for an agent the sample does not hold: k = 0 (the reserved roadside-unit index)
        read the last agent's vehicle through ``ids[-1]`` before session 55.
        """
        scene = self.get("scene", self.get("sample", sample_token)["scene_token"])
        ids = scene["agent_vehicle_ids"]
        agents = self.sample_agents(sample_token)
        if k not in agents or not 1 <= k <= len(ids):
            raise KeyError(f"agent {k} not in sample {sample_token}; agents: {agents}")
        return ids[k - 1]

    def agent_boxes(self, sample_token: str, k: int, include_self: bool = False) -> list[AgentBox]:
        """Every annotated vehicle of the sample as a box in agent k's LiDAR frame.

        Agent k's own vehicle is left out unless `include_self` (it cannot see itself).
        """
        own = self.agent_vehicle_id(sample_token, k)
        return self._boxes_in_lidar_frame(
            sample_token, k, lambda vehicle_id: include_self or vehicle_id != own
        )

    def own_box(self, sample_token: str, k: int) -> AgentBox | None:
        """The vehicle carrying agent k as a box in its own LiDAR frame (None if it is not
        annotated): late fusion drops partners' boxes of it (`benchmark.late_fusion`)."""
        own = self.agent_vehicle_id(sample_token, k)
        boxes = self._boxes_in_lidar_frame(sample_token, k, lambda vehicle_id: vehicle_id == own)
        return boxes[0] if boxes else None

    def _boxes_in_lidar_frame(
        self, sample_token: str, k: int, keep: Callable[[str | None], bool]
    ) -> list[AgentBox]:
        """The sample's annotations whose instance's vehicle id `keep` accepts, in agent k's
        LiDAR frame."""
        lidar_SE3_global = inverse_se3(self.global_SE3_lidar(sample_token, k))
        rot = lidar_SE3_global[:3, :3]
        boxes = []
        for ann_token in self.get("sample", sample_token)["anns"]:
            ann = self.get("sample_annotation", ann_token)
            if not keep(self.get("instance", ann["instance_token"]).get("vehicle_id")):
                continue
            r = rot @ rotation_from_quaternion(ann["rotation"])
            boxes.append(
                AgentBox(
                    token=ann["token"],
                    instance_token=ann["instance_token"],
                    model=ann.get("model", ""),
                    category=ann["category_name"],
                    center_m=rot @ np.asarray(ann["translation"], float) + lidar_SE3_global[:3, 3],
                    size_wlh_m=np.asarray(ann["size"], dtype=np.float64),
                    yaw_rad=float(np.arctan2(r[1, 0], r[0, 0])),
                    num_lidar_pts=int(ann["num_lidar_pts"]),
                )
            )
        return boxes

    def points_in_boxes(
        self, sample_token: str, k: int, include_self: bool = False
    ) -> list[np.ndarray]:
        """Agent k's own (M_b, 5) float32 points inside each of `agent_boxes(...)`, same order."""
        points = self.agent_points(sample_token, k)
        return [points[b.contains(points)] for b in self.agent_boxes(sample_token, k, include_self)]

    def __repr__(self) -> str:
        return (
            f"V2XSim(version={self.version!r}, dataroot={str(self.dataroot)!r}: "
            f"{len(self.scene)} scenes, {len(self.sample)} samples)"
        )


__all__ = ["AgentBox", "V2XSim"]
