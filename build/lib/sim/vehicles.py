"""The 21 car models, SUMO's vehicle convention -> annotated boxes, and vehicle meshes.

The model table lives here and only here (docs/sim.md, "Traffic"); its sizes approximate the
CARLA blueprints' boxes.
SUMO reports a vehicle's FRONT-bumper centre and a heading in degrees clockwise from north;
the dataset wants the box centre and a yaw counter-clockwise from +x.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np


@dataclass(frozen=True)
class CarModel:
    """One car model: its name (also its SUMO vType id) and box size in metres."""

    name: str
    length_m: float
    width_m: float
    height_m: float


#: The 21 car models of the paper's appendix, (length, width, height) in metres.
CAR_MODELS: tuple[CarModel, ...] = (
    CarModel("bmw.grandtourer", 4.61, 2.24, 1.66),
    CarModel("bmw.isetta", 2.21, 1.48, 1.38),
    CarModel("chevrolet.impala", 5.36, 2.03, 1.41),
    CarModel("nissan.patrol", 4.60, 1.93, 1.85),
    CarModel("tesla.cybertruck", 6.27, 2.39, 2.10),
    CarModel("tesla.model3", 4.79, 2.16, 1.49),
    CarModel("mini.cooperst", 3.81, 1.97, 1.64),
    CarModel("volkswagen.t2", 4.47, 2.07, 2.04),
    CarModel("toyota.prius", 4.51, 2.01, 1.52),
    CarModel("citroen.c3", 3.99, 1.85, 1.62),
    CarModel("dodge_charger.police", 4.97, 2.04, 1.56),
    CarModel("audi.tt", 4.18, 1.99, 1.39),
    CarModel("mustang.mustang", 4.72, 1.89, 1.30),
    CarModel("nissan.micra", 3.63, 1.85, 1.52),
    CarModel("audi.a2", 3.71, 1.79, 1.55),
    CarModel("jeep.wrangler_rubicon", 3.87, 1.91, 1.88),
    CarModel("carlamotors.carlacola", 5.20, 2.61, 2.47),
    CarModel("audi.etron", 4.86, 2.03, 1.65),
    CarModel("mercedes-benz.coupe", 5.03, 2.15, 1.64),
    CarModel("lincoln.mkz2017", 4.90, 2.13, 1.49),
    CarModel("seat.leon", 4.19, 1.82, 1.48),
)

#: Model name -> CarModel.
CAR_MODEL_BY_NAME: dict[str, CarModel] = {m.name: m for m in CAR_MODELS}


def car_model(name: str) -> CarModel:
    """The CarModel called `name`; ValueError naming the allowed models otherwise."""
    try:
        return CAR_MODEL_BY_NAME[name]
    except KeyError:
        raise ValueError(
            f"unknown car model {name!r}; allowed: {', '.join(CAR_MODEL_BY_NAME)}"
        ) from None


def vtypes_xml(min_gap_m: float = 2.5, max_speed_mps: float = 20.0) -> str:
    """`<vType>` elements (one per model, id = model name) for a SUMO route/additional file."""
    lines = []
    for m in CAR_MODELS:
        lines.append(
            f'    <vType id={quoteattr(m.name)} vClass="passenger" length="{m.length_m:.2f}" '
            f'width="{m.width_m:.2f}" height="{m.height_m:.2f}" minGap="{min_gap_m:.2f}" '
            f'maxSpeed="{max_speed_mps:.2f}" guiShape="passenger"/>'
        )
    return "\n".join(lines)


def sumo_to_box(
    front_xy_m: np.ndarray, angle_deg: np.ndarray, length_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Box centres and yaws from SUMO's front-bumper positions and navigation angles.

    front_xy_m: (N, 2) front-bumper centres (global); angle_deg: (N,) degrees clockwise from
    north; length_m: (N,). Returns ((N, 2) box centres, (N,) yaw in radians, CCW from +x,
    wrapped to (-pi, pi]).
    """
    front = np.asarray(front_xy_m, float).reshape(-1, 2)
    angle_rad = np.radians(np.asarray(angle_deg, float).reshape(-1))
    heading = np.stack([np.sin(angle_rad), np.cos(angle_rad)], axis=1)
    centre = front - 0.5 * np.asarray(length_m, float).reshape(-1, 1) * heading
    yaw = np.pi / 2.0 - angle_rad
    yaw = np.arctan2(np.sin(yaw), np.cos(yaw))
    yaw = np.where(yaw <= -np.pi, yaw + 2.0 * np.pi, yaw)
    return centre, yaw


# A vehicle mesh = a body box (full length and width, lower part) plus a cabin box (upper part,
# set back and a little narrower) reaching the full height: together they fill the box.
_BODY_TOP = 0.5  # fraction of the height
_CABIN_X = (-0.40, 0.22)  # fraction of the length, from the centre, rear to front
_CABIN_HALF_W = 0.45  # fraction of the width, each side

_UNIT_CUBE = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.0, 1.0)], float
)  # (8, 3): x, y in [-0.5, 0.5], z in [0, 1]
_CUBE_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2],  # x-
        [4, 6, 7], [4, 7, 5],  # x+
        [0, 4, 5], [0, 5, 1],  # y-
        [2, 3, 7], [2, 7, 6],  # y+
        [0, 2, 6], [0, 6, 4],  # z-
        [1, 5, 7], [1, 7, 3],  # z+
    ],
    np.int32,
)  # fmt: skip

#: Triangles of one vehicle mesh (body + cabin).
FACES_PER_VEHICLE = 2 * len(_CUBE_FACES)
VERTICES_PER_VEHICLE = 2 * len(_UNIT_CUBE)


def _template_vertices(size_wlh_m: np.ndarray) -> np.ndarray:
    """(N, 16, 3) body+cabin vertices in each box frame (x forward, origin on the ground)."""
    w, length, h = (size_wlh_m[:, i : i + 1] for i in range(3))
    body = np.empty((len(size_wlh_m), 8, 3))
    body[..., 0] = _UNIT_CUBE[:, 0] * length
    body[..., 1] = _UNIT_CUBE[:, 1] * w
    body[..., 2] = _UNIT_CUBE[:, 2] * (_BODY_TOP * h)
    cabin = np.empty_like(body)
    x_mid = 0.5 * (_CABIN_X[0] + _CABIN_X[1])
    x_len = _CABIN_X[1] - _CABIN_X[0]
    cabin[..., 0] = (x_mid + _UNIT_CUBE[:, 0] * x_len) * length
    cabin[..., 1] = _UNIT_CUBE[:, 1] * (2 * _CABIN_HALF_W) * w
    cabin[..., 2] = (_BODY_TOP + _UNIT_CUBE[:, 2] * (1.0 - _BODY_TOP)) * h
    return np.concatenate([body, cabin], axis=1)


def vehicle_faces(count: int) -> np.ndarray:
    """(count * FACES_PER_VEHICLE, 3) int32 faces for `count` vehicles' stacked vertices."""
    one = np.concatenate([_CUBE_FACES, _CUBE_FACES + len(_UNIT_CUBE)])
    offsets = (np.arange(count, dtype=np.int32) * VERTICES_PER_VEHICLE)[:, None, None]
    return (one[None] + offsets).reshape(-1, 3).astype(np.int32)


def vehicle_vertices(
    center_xy_m: np.ndarray, yaw_rad: np.ndarray, size_wlh_m: np.ndarray, ground_z_m: float = 0.0
) -> np.ndarray:
    """(N, 16, 3) float64 global vertices of N body+cabin meshes filling their boxes.

    center_xy_m: (N, 2) box centres; yaw_rad: (N,); size_wlh_m: (N, 3) (width, length, height).
    Pair with `vehicle_faces(N)` after reshaping to (N * 16, 3).
    """
    local = _template_vertices(np.asarray(size_wlh_m, float).reshape(-1, 3))
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    out = np.empty_like(local)
    out[..., 0] = local[..., 0] * c - local[..., 1] * s + center_xy_m[:, None, 0]
    out[..., 1] = local[..., 0] * s + local[..., 1] * c + center_xy_m[:, None, 1]
    out[..., 2] = local[..., 2] + ground_z_m
    return out
