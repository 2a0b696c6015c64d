"""Names and defaults of the v2xsim dataset format (docs/schema.md), kept in one place."""

from __future__ import annotations

from pathlib import Path

DEFAULT_DATAROOT = Path("data/v2xsim")
DEFAULT_VERSION = "v1.0-trainval"


def is_version_name(version: object) -> bool:
    """A version names one folder inside the dataroot (as nuScenes' "v1.0-trainval"): a single
    non-empty path component other than "." and ".."."""
    return (
        isinstance(version, str)
        and version not in ("", ".", "..")
        and "/" not in version
        and "\\" not in version
        and "\0" not in version
    )


#: the 13 nuScenes tables, in the devkit's load order
TABLE_NAMES: tuple[str, ...] = (
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
)

#: agent index of a roadside unit (reserved; none generated yet)
RSU_AGENT_INDEX = 0
#: highest vehicle agent index (LIDAR_TOP_id_1 .. LIDAR_TOP_id_5)
MAX_AGENT_INDEX = 5
AGENT_CHANNEL_PREFIX = "LIDAR_TOP_id_"
#: alias channel of a sample's lowest-index agent, for devkit functions that hard-code it
REFERENCE_CHANNEL = "LIDAR_TOP"

#: floats a point in a .pcd.bin file: x, y, z, intensity, ring
POINT_DIMS = 5
POINT_BYTES = POINT_DIMS * 4

#: scenes are named `scene_%04d` after their index (docs/schema.md): 4 digits name indices
#: 0-9999, so first scene + scene count may not pass this
SCENE_INDEX_LIMIT = 10_000

SPLIT_NAMES: tuple[str, ...] = ("train", "val", "test")
#: fractions of scenes (paper: 8,000 / 900 / 1,100 of 10,000 frames)
SPLIT_FRACTIONS: dict[str, float] = {"train": 0.80, "val": 0.09, "test": 0.11}

SPLITS_FILE = "splits.json"
#: completion marker inside <version>/; a dataset without it is incomplete
COMPLETE_MARKER = "generation.json"
#: staging area used while generating
WORK_DIR = ".v2xsim-work"
SAMPLES_DIR = "samples"
MAPS_DIR = "maps"
PROVENANCE_DIR = "provenance"

#: nuScenes map rasters are 0.1 m a pixel with the global origin at the bottom-left pixel
MAP_METRES_PER_PIXEL = 0.1

#: (name, description) of every category the writer can emit
CATEGORIES: tuple[tuple[str, str], ...] = (
    ("vehicle.car", "Passenger car, van, pickup or SUV."),
    ("vehicle.truck", "Vehicle primarily designed to haul cargo."),
    ("vehicle.emergency.police", "Police car."),
)
DEFAULT_CATEGORY = "vehicle.car"
#: car model -> category, for the models that are not plain cars
MODEL_CATEGORY: dict[str, str] = {
    "carlamotors.carlacola": "vehicle.truck",
    "dodge_charger.police": "vehicle.emergency.police",
}

#: (name, description); a vehicle is moving above MOVING_SPEED_MPS
ATTRIBUTES: tuple[tuple[str, str], ...] = (
    ("vehicle.moving", "Vehicle is moving (speed above 0.5 m/s)."),
    ("vehicle.stopped", "Vehicle is stationary (speed at most 0.5 m/s), e.g. at a red light."),
)
MOVING_SPEED_MPS = 0.5

#: (token, level, description, lower bound of the share of agents that hit the vehicle)
VISIBILITY_LEVELS: tuple[tuple[str, str, str, float], ...] = (
    ("1", "v0-40", "hit by less than 40% of the sample's agents", 0.0),
    ("2", "v40-60", "hit by 40-60% of the sample's agents", 0.4),
    ("3", "v60-80", "hit by 60-80% of the sample's agents", 0.6),
    ("4", "v80-100", "hit by at least 80% of the sample's agents", 0.8),
)

#: default radius around any agent within which vehicles are annotated (the LiDAR range)
DEFAULT_ANNOTATION_RANGE_M = 70.0


def agent_channel(agent_index: int) -> str:
    """`LIDAR_TOP_id_<k>` of agent k (0 = roadside unit, 1..5 = vehicles)."""
    if not RSU_AGENT_INDEX <= agent_index <= MAX_AGENT_INDEX:
        raise ValueError(f"agent index {agent_index} out of range 0..{MAX_AGENT_INDEX}")
    return f"{AGENT_CHANNEL_PREFIX}{agent_index}"


def agent_index_of_channel(channel: str) -> int | None:
    """k of a `LIDAR_TOP_id_<k>` channel, or None for any other channel (e.g. the alias)."""
    if not channel.startswith(AGENT_CHANNEL_PREFIX):
        return None
    tail = channel[len(AGENT_CHANNEL_PREFIX) :]
    return int(tail) if tail.isdigit() else None


def category_of_model(model: str) -> str:
    """nuScenes category name of a car model."""
    return MODEL_CATEGORY.get(model, DEFAULT_CATEGORY)


def point_file_name(scene_name: str, frame_index: int) -> str:
    """`<scene>_<frame>.pcd.bin`, the frame zero-padded to 4 digits."""
    return f"{scene_name}_{frame_index:04d}.pcd.bin"
