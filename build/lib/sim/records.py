"""In-memory records that `sim` hands to the dataset writer, one per key frame.

These are the contract between `sim` and `v2xsim`: plain frozen dataclasses holding numpy
arrays, no file format. Frames and units are the dataset's (docs/schema.md, "Tables" and
"Geometry": global = SUMO network metres, x east / y north / z up; ego frame x forward, y left,
z up, origin on the ground under the box centre; timestamps in microseconds; sizes (width,
length, height)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: `AgentScan.hit_ids` value for a point that hit the static world (ground, road, building...).
STATIC_HIT_ID = -1


@dataclass(frozen=True)
class VehicleState:
    """One vehicle at one key frame, as an annotated 3-D box in the global frame."""

    vehicle_id: str  #: SUMO vehicle id, stable over the simulation (the nuScenes instance)
    model: str  #: car model name from `sim.vehicles.CAR_MODELS`, e.g. "tesla.model3"
    center_global_m: np.ndarray  #: (3,) float64 box centre (x, y, z); z = height/2 above ground
    size_wlh_m: np.ndarray  #: (3,) float64 (width, length, height)
    yaw_rad: float  #: about +z, counter-clockwise from +x (global)
    speed_mps: float
    velocity_global_mps: np.ndarray = field(default_factory=lambda: np.zeros(2))  #: (2,) vx, vy


@dataclass(frozen=True)
class AgentScan:
    """One agent's LiDAR sweep at one key frame."""

    agent_index: int  #: k of LIDAR_TOP_id_k: 1..5 for vehicles (0 reserved for a roadside unit)
    vehicle_id: str  #: the SUMO vehicle carrying the sensor
    global_SE3_ego: np.ndarray  #: (4, 4) float64 ego pose (origin on the ground under box centre)
    ego_SE3_lidar: np.ndarray  #: (4, 4) float64 calibrated sensor (roof mount, translation (0,0,h))
    points_lidar: np.ndarray  #: (N, 5) float32 (x, y, z, intensity, ring) in the lidar frame
    hit_ids: np.ndarray  #: (N,) int32 index into `KeyFrame.vehicles` hit, or STATIC_HIT_ID


@dataclass(frozen=True)
class KeyFrame:
    """Everything sim knows at one key frame (every 0.2 s of simulated time)."""

    frame_index: int  #: 0-based index of the key frame within its scene
    timestamp_us: int  #: simulated time in microseconds
    vehicles: tuple[VehicleState, ...]  #: every vehicle in the network at this time
    agents: tuple[AgentScan, ...]  #: the scene's agents, sorted by agent_index


@dataclass(frozen=True)
class SceneInfo:
    """A scene's metadata: 100 key frames (20 s) at one junction, and what is needed to replay it.

    The frames themselves are streamed (`sim.scenario.Scenario.frames()`), never all held.
    """

    scene_index: int
    name: str  #: e.g. "scene_0007"
    junction_id: str  #: SUMO junction the scene is centred on
    junction_xy_m: np.ndarray  #: (2,) global position of that junction
    agent_vehicle_ids: tuple[str, ...]  #: agent_index k (1-based) -> vehicle id at position k-1
    start_time_us: int  #: simulated time of the first key frame
    provenance: dict[str, str]  #: file name -> text (net.xml, routes, vtypes, config json, seed)
