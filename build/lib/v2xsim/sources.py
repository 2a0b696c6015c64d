"""Where scene jobs get their key frames: sim's scenarios, or a small synthetic world.

A `SceneSource` is a picklable description of a town plus traffic (a frozen dataclass), so the
same scene job can run in this process, in a process pool or on Ray. `SimSource` wraps
`sim.scenario` (the real SUMO + ray-cast LiDAR pipeline); `SyntheticSource` makes cheap,
deterministic frames (vehicles on a straight road, points inside their boxes with hit ids) for
tests and for benchmarking the format code alone.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from sim.geometry import inverse_se3, se3_from_yaw, transform_points
from sim.records import STATIC_HIT_ID, AgentScan, KeyFrame, SceneInfo, VehicleState


@dataclass(frozen=True)
class Raster:
    """A town raster of class values; row 0 is the northern edge (max y), north up."""

    classes: np.ndarray  #: (H, W) uint8 class index per pixel
    class_names: tuple[str, ...]  #: name of each class value
    foreground: tuple[int, ...]  #: classes of the devkit mask's foreground (road, sidewalk)
    metres_per_pixel: float
    origin_xy_m: tuple[float, float]  #: global (x, y) of the raster's south-west corner


class SceneJobSource(Protocol):
    """What a scene job needs: a town name, the scene count's frames and a replayable config."""

    @property
    def town(self) -> str: ...

    @property
    def seed(self) -> int: ...

    @property
    def frames_per_scene(self) -> int: ...

    def scene(self, scene_index: int) -> tuple[SceneInfo, Iterator[KeyFrame]]: ...

    def town_raster(self) -> Raster: ...

    def describe(self) -> dict[str, Any]: ...


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


@dataclass(frozen=True)
class SimSource:
    """Scenes from `sim.scenario.Scenario(config, scene_index)`."""

    config: Any  #: sim.config.SimConfig

    @property
    def town(self) -> str:
        return str(self.config.town_name)

    @property
    def seed(self) -> int:
        return int(self.config.seed)

    @property
    def frames_per_scene(self) -> int:
        return int(self.config.scene.frames)

    def scene(self, scene_index: int) -> tuple[SceneInfo, Iterator[KeyFrame]]:
        from sim.scenario import Scenario

        scenario = Scenario(self.config, scene_index)
        return scenario.info, scenario.frames()

    def town_raster(self) -> Raster:
        from sim.scenario import town_map

        tm = town_map(self.config)
        names = tuple(tm.class_names)
        return Raster(
            classes=np.asarray(tm.classes, dtype=np.uint8),
            class_names=names,
            foreground=tuple(i for i, n in enumerate(names) if n in ("road", "sidewalk")),
            metres_per_pixel=float(tm.metres_per_pixel),
            origin_xy_m=(float(tm.origin_xy_m[0]), float(tm.origin_xy_m[1])),
        )

    def describe(self) -> dict[str, Any]:
        return {"source": "sim", "config": self.config.to_dict()}


@dataclass(frozen=True)
class SyntheticSource:
    """Cheap deterministic frames: a wide east-west road, vehicles driving east, one a lane.

    Agents are the first `agents` vehicles; each agent's points lie inside the boxes of the
    vehicles within `range_m` (with their hit ids) or on the ground (static hits).
    """

    seed: int = 0
    frames: int = 5
    vehicles: int = 8
    agents_min: int = 2
    agents_max: int = 3
    points_per_vehicle: int = 30
    ground_points: int = 100
    range_m: float = 70.0
    town: str = "synthetic"

    @property
    def frames_per_scene(self) -> int:
        return self.frames

    def scene(self, scene_index: int) -> tuple[SceneInfo, Iterator[KeyFrame]]:
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, scene_index]))
        n_agents = int(rng.integers(self.agents_min, self.agents_max + 1))
        n_veh = max(self.vehicles, n_agents)
        lane_y = 3.0 + 4.0 * rng.permutation(n_veh)  # a lane each: boxes never overlap
        start_x = np.sort(rng.uniform(10.0, 120.0, size=n_veh))
        speed = rng.uniform(0.0, 12.0, size=n_veh)
        models = rng.choice(
            ["tesla.model3", "audi.tt", "carlamotors.carlacola", "dodge_charger.police"], size=n_veh
        )
        sizes = {
            "tesla.model3": (2.16, 4.79, 1.49),
            "audi.tt": (1.99, 4.18, 1.39),
            "carlamotors.carlacola": (2.61, 5.20, 2.47),
            "dodge_charger.police": (2.04, 4.97, 1.56),
        }
        ids = [f"veh{scene_index}_{i}" for i in range(n_veh)]
        agent_ids = tuple(ids[:n_agents])
        start_us = 1_000_000 * (60 + 20 * scene_index)
        info = SceneInfo(
            scene_index=scene_index,
            name=f"scene_{scene_index:04d}",
            junction_id=f"J{scene_index}",
            junction_xy_m=np.array([100.0, 6.0]),
            agent_vehicle_ids=agent_ids,
            start_time_us=start_us,
            provenance={
                "seed.txt": f"{self.seed}\n",
                "config.json": json.dumps(self.describe(), sort_keys=True),
            },
        )

        def frames() -> Iterator[KeyFrame]:
            for f in range(self.frames):
                t = 0.2 * f
                states = []
                for i in range(n_veh):
                    w, length, h = sizes[str(models[i])]
                    states.append(
                        VehicleState(
                            vehicle_id=ids[i],
                            model=str(models[i]),
                            center_global_m=np.array([start_x[i] + speed[i] * t, lane_y[i], h / 2]),
                            size_wlh_m=np.array([w, length, h]),
                            yaw_rad=0.0,
                            speed_mps=float(speed[i]),
                            velocity_global_mps=np.array([speed[i], 0.0]),
                        )
                    )
                frame_rng = np.random.default_rng(
                    np.random.SeedSequence([self.seed, scene_index, f])
                )
                scans = []
                for k in range(n_agents):
                    ego = states[k]
                    global_SE3_ego = se3_from_yaw(
                        ego.yaw_rad, np.array([*ego.center_global_m[:2], 0.0])
                    )
                    ego_SE3_lidar = se3_from_yaw(0.0, np.array([0.0, 0.0, ego.size_wlh_m[2]]))
                    global_SE3_lidar = global_SE3_ego @ ego_SE3_lidar
                    pts_g, hit = [], []
                    for v, st in enumerate(states):
                        if v == k:
                            continue
                        d = np.linalg.norm(st.center_global_m[:2] - ego.center_global_m[:2])
                        if d > self.range_m:
                            continue
                        local = frame_rng.uniform(-0.45, 0.45, size=(self.points_per_vehicle, 3))
                        local *= np.array([st.size_wlh_m[1], st.size_wlh_m[0], st.size_wlh_m[2]])
                        pts_g.append(local + st.center_global_m)
                        hit.append(np.full(self.points_per_vehicle, v, np.int32))
                    ground = frame_rng.uniform(-30, 30, size=(self.ground_points, 3))
                    ground[:, :2] += ego.center_global_m[:2]
                    ground[:, 2] = 0.0
                    pts_g.append(ground)
                    hit.append(np.full(self.ground_points, STATIC_HIT_ID, np.int32))
                    xyz_g = np.concatenate(pts_g)
                    xyz_l = transform_points(inverse_se3(global_SE3_lidar), xyz_g)
                    rng_m = np.linalg.norm(xyz_l, axis=1)
                    ring = frame_rng.integers(0, 32, size=len(xyz_l))
                    points = np.column_stack([xyz_l, np.exp(-0.004 * rng_m), ring]).astype(
                        np.float32
                    )
                    scans.append(
                        AgentScan(
                            agent_index=k + 1,
                            vehicle_id=ego.vehicle_id,
                            global_SE3_ego=global_SE3_ego,
                            ego_SE3_lidar=ego_SE3_lidar,
                            points_lidar=points,
                            hit_ids=np.concatenate(hit),
                        )
                    )
                yield KeyFrame(
                    frame_index=f,
                    timestamp_us=start_us + 200_000 * f,
                    vehicles=tuple(states),
                    agents=tuple(scans),
                )

        return info, frames()

    def town_raster(self) -> Raster:
        classes = np.zeros((200, 440), np.uint8)  # 0.5 m pixels, 220 x 100 m from (-10, -20)
        classes[40:160, :] = 1  # road y in [0, 60] m; row 0 = north edge (y = 80 m)
        return Raster(
            classes=classes,
            class_names=("ground", "road"),
            foreground=(1,),
            metres_per_pixel=0.5,
            origin_xy_m=(-10.0, -20.0),
        )

    def describe(self) -> dict[str, Any]:
        return {"source": "synthetic", "config": _jsonable(self)}
