"""Configuration of the simulated world: town, traffic, LiDAR and scene timing.

Every dataclass is frozen and validates itself on construction, raising `ValueError` with a
one-line message that names the bad value and what is allowed. Defaults follow V2X-Sim (32-beam
LiDAR, 70 m, 20 Hz; 100 key frames of 0.2 s per scene; 2-5 agents); docs/sim.md, "Options",
lists them all.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

#: Town names `SimConfig.town_name` accepts.
TOWN_NAMES: tuple[str, ...] = ("grid",)
#: Route sources `TrafficConfig.route_source` accepts.
ROUTE_SOURCES: tuple[str, ...] = ("randomtrips", "random-walk")


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def is_number(value: object) -> bool:
    """An int or a float, not a bool: JSON's `true` is no duration or length (a `--config` with
    `"warmup_s": true` warmed the traffic up for 1 s without complaint), nor `--set`'s `True`
    an IoU (`benchmark.configs`)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _positive_int(name: str, value: object, minimum: int = 1) -> None:
    _require(
        isinstance(value, int) and not isinstance(value, bool) and value >= minimum,
        f"{name} must be an integer >= {minimum}, got {value!r}",
    )


def _positive_float(name: str, value: object) -> None:
    _require(
        is_number(value) and math.isfinite(value) and value > 0,
        f"{name} must be a finite number > 0, got {value!r}",
    )


def _non_negative_float(name: str, value: object) -> None:
    _require(
        is_number(value) and math.isfinite(value) and value >= 0,
        f"{name} must be a finite number >= 0, got {value!r}",
    )


def _flag(name: str, value: object) -> None:
    """A JSON true/false: the string "false" is truthy, and built the buildings it was meant
    to leave out (session 64)."""
    _require(isinstance(value, bool), f"{name} must be true or false, got {value!r}")


def _range_pair(name: str, value: tuple[float, float], low_bound: float = 0.0) -> None:
    ok = (
        isinstance(value, (tuple, list))
        and len(value) == 2
        and all(is_number(v) and math.isfinite(v) for v in value)
    )
    _require(ok, f"{name} must be a pair (low, high) of numbers, got {value!r}")
    _require(
        low_bound <= value[0] <= value[1],
        f"{name} must satisfy {low_bound} <= low <= high, got {tuple(value)!r}",
    )


@dataclass(frozen=True)
class TownConfig:
    """The `grid` town: a netgenerate grid with traffic-light junctions, blocks of buildings.

    `blocks_x`/`blocks_y` are the numbers of JUNCTIONS along x and y (netgenerate's
    `--grid.x-number`/`--grid.y-number`); the 5 x 5 default has 25 junctions and 4 x 4 inner
    blocks, plus a ring of outer blocks so the boundary junctions are built up too.
    """

    blocks_x: int = 5
    blocks_y: int = 5
    block_length_m: float = 100.0  #: distance between neighbouring junctions
    lanes_per_direction: int = 2
    lane_width_m: float = 3.2
    speed_limit_mps: float = 13.89  #: 50 km/h
    sidewalk_width_m: float = 3.0
    curb_height_m: float = 0.15
    setback_m: float = 1.5  #: gap between a sidewalk and the building fronts behind it
    outer_margin_m: float = 40.0  #: depth of the built-up ring outside the outer roads
    buildings: bool = True  #: False gives an open town (curbs and sidewalks only)
    building_height_range_m: tuple[float, float] = (5.0, 30.0)
    building_lot_range_m: tuple[float, float] = (12.0, 30.0)  #: frontage of a lot
    building_gap_range_m: tuple[float, float] = (0.5, 6.0)  #: space between neighbours
    building_depth_m: float = 28.0  #: how far behind the setback buildings reach
    building_fill_probability: float = 0.85  #: chance a non-corner lot is built on
    street_poles: bool = False  #: optional lamp poles along the kerbs
    pole_spacing_m: float = 25.0
    pole_height_m: float = 6.0
    map_metres_per_pixel: float = 0.5

    def __post_init__(self) -> None:
        _positive_int("town blocks_x", self.blocks_x, 2)
        _positive_int("town blocks_y", self.blocks_y, 2)
        _positive_float("town block_length_m", self.block_length_m)
        _positive_int("town lanes_per_direction", self.lanes_per_direction, 1)
        _positive_float("town lane_width_m", self.lane_width_m)
        _positive_float("town speed_limit_mps", self.speed_limit_mps)
        _non_negative_float("town sidewalk_width_m", self.sidewalk_width_m)
        _non_negative_float("town curb_height_m", self.curb_height_m)
        _non_negative_float("town setback_m", self.setback_m)
        _non_negative_float("town outer_margin_m", self.outer_margin_m)
        _range_pair("town building_height_range_m", self.building_height_range_m, 0.5)
        _range_pair("town building_lot_range_m", self.building_lot_range_m, 1.0)
        _range_pair("town building_gap_range_m", self.building_gap_range_m, 0.0)
        _positive_float("town building_depth_m", self.building_depth_m)
        _flag("town buildings", self.buildings)
        _flag("town street_poles", self.street_poles)
        _require(
            is_number(self.building_fill_probability)
            and 0.0 <= self.building_fill_probability <= 1.0,
            f"town building_fill_probability must be a number in [0, 1], got {self.building_fill_probability!r}",
        )
        _positive_float("town pole_spacing_m", self.pole_spacing_m)
        _positive_float("town pole_height_m", self.pole_height_m)
        _positive_float("town map_metres_per_pixel", self.map_metres_per_pixel)
        road_width_m = 2 * self.lanes_per_direction * self.lane_width_m
        _require(
            self.block_length_m > road_width_m + 2 * self.sidewalk_width_m + 10.0,
            f"town block_length_m must exceed road + sidewalk width + 10 m "
            f"({road_width_m + 2 * self.sidewalk_width_m + 10.0:.1f}), got {self.block_length_m!r}",
        )


@dataclass(frozen=True)
class TrafficConfig:
    """SUMO traffic: how many vehicles, their model mixture, and the warm-up before a scene."""

    vehicles: int = 300
    warmup_s: float = 10.0
    #: each scene warms up for warmup_s plus a seeded draw from [0, warmup_jitter_s], so scenes
    #: start at different moments of the traffic-light cycles
    warmup_jitter_s: float = 10.0
    #: probability of each of the 21 models in `sim.vehicles.CAR_MODELS` order; None = uniform
    model_probabilities: tuple[float, ...] | None = None
    #: vehicles' routes are random walks at least this many seconds long at the speed limit,
    #: so that nobody leaves the network during warm-up + scene
    route_margin: float = 1.5
    #: where routes come from: "randomtrips" (SUMO's randomTrips.py + duarouter shortest
    #: paths, the default) or "random-walk" (the seeded walks above, all departing at t = 0)
    route_source: str = "randomtrips"
    #: randomTrips --min-distance: straight-line distance between a trip's first and last edge
    #: (capped at half the diagonal of the junction grid, so small towns still get trips)
    trip_min_distance_m: float = 250.0
    #: randomTrips --fringe-factor: weight of fringe edges (where traffic enters/leaves the
    #: network) as trip ends; the grid town has no fringe edges (sumolib's is_fringe finds
    #: none: boundary junctions have incoming roads), so there it changes nothing (tested)
    fringe_factor: float = 1.0
    #: the mean speed, as a fraction of the speed limit, used to estimate when the t = 0
    #: vehicles finish their trips; a replacement vehicle departs at each such time
    trip_speed_fraction: float = 0.3

    def __post_init__(self) -> None:
        _positive_int("traffic vehicles", self.vehicles, 1)
        _require(
            self.route_source in ROUTE_SOURCES,
            f"traffic route_source must be one of {', '.join(ROUTE_SOURCES)}, "
            f"got {self.route_source!r}",
        )
        _non_negative_float("traffic trip_min_distance_m", self.trip_min_distance_m)
        _require(
            is_number(self.fringe_factor)
            and math.isfinite(self.fringe_factor)
            and self.fringe_factor >= 1,
            f"traffic fringe_factor must be a finite number >= 1, got {self.fringe_factor!r}",
        )
        _positive_float("traffic trip_speed_fraction", self.trip_speed_fraction)
        _non_negative_float("traffic warmup_s", self.warmup_s)
        _non_negative_float("traffic warmup_jitter_s", self.warmup_jitter_s)
        _positive_float("traffic route_margin", self.route_margin)
        if self.model_probabilities is not None:
            from sim.vehicles import CAR_MODELS

            probs = self.model_probabilities
            _require(
                isinstance(probs, list | tuple),  # 5 said "object of type 'int' has no len()"
                f"traffic model_probabilities must be a list of {len(CAR_MODELS)} numbers or "
                f"null, got {probs!r}",
            )
            _require(
                len(probs) == len(CAR_MODELS),
                f"traffic model_probabilities must have {len(CAR_MODELS)} entries, got {len(probs)}",
            )
            _require(
                all(is_number(p) and math.isfinite(p) and p >= 0 for p in probs) and sum(probs) > 0,
                f"traffic model_probabilities must be >= 0 with a positive sum, got {tuple(probs)!r}",
            )


@dataclass(frozen=True)
class LidarConfig:
    """A CARLA `sensor.lidar.ray_cast` with V2X-Sim's settings (one 360 deg sweep a frame).

    Every key frame holds one whole sweep of ``points_per_second / rotation_hz`` points; CARLA
    casts ``rotation_hz * step`` of a turn each tick, the same at the default 20 Hz and 0.05 s
    steps (at 10 Hz CARLA's tick holds half a turn of the same density, a frame here a whole one).
    """

    channels: int = 32
    range_m: float = 70.0
    points_per_second: int = 250_000
    rotation_hz: float = 20.0
    upper_fov_deg: float = 10.0
    lower_fov_deg: float = -30.0
    horizontal_fov_deg: float = 360.0
    atmosphere_attenuation_rate: float = 0.004  #: intensity = exp(-rate * distance_m)
    noise_stddev_m: float = 0.0  #: Gaussian noise along each ray; 0 = off
    dropoff_general_rate: float = 0.0  #: fraction of rays dropped at random (CARLA); 0 = off
    dropoff_intensity_limit: float = 0.8  #: points above this intensity are never dropped
    dropoff_zero_intensity: float = 0.0  #: drop chance of a zero-intensity point; 0 = off
    mount_clearance_m: float = 0.05  #: sensor height above the vehicle's roof

    def __post_init__(self) -> None:
        _positive_int("lidar channels", self.channels, 1)
        _positive_float("lidar range_m", self.range_m)
        _positive_int("lidar points_per_second", self.points_per_second, 1)
        _positive_float("lidar rotation_hz", self.rotation_hz)
        for name in ("upper_fov_deg", "lower_fov_deg"):
            value = getattr(self, name)
            _require(
                is_number(value) and -90.0 <= value <= 90.0,
                f"lidar {name} must be in [-90, 90], got {value!r}",
            )
        _require(
            self.upper_fov_deg >= self.lower_fov_deg,
            f"lidar upper_fov_deg must be >= lower_fov_deg ({self.lower_fov_deg!r}), "
            f"got {self.upper_fov_deg!r}",
        )
        _require(
            is_number(self.horizontal_fov_deg) and 0 < self.horizontal_fov_deg <= 360,
            f"lidar horizontal_fov_deg must be in (0, 360], got {self.horizontal_fov_deg!r}",
        )
        _non_negative_float("lidar atmosphere_attenuation_rate", self.atmosphere_attenuation_rate)
        _non_negative_float("lidar noise_stddev_m", self.noise_stddev_m)
        for name in ("dropoff_general_rate", "dropoff_intensity_limit", "dropoff_zero_intensity"):
            value = getattr(self, name)
            _require(
                is_number(value) and 0.0 <= value <= 1.0,
                f"lidar {name} must be in [0, 1], got {value!r}",
            )
        _non_negative_float("lidar mount_clearance_m", self.mount_clearance_m)
        _require(
            self.points_per_sweep_per_channel >= 1,
            f"lidar points_per_second / rotation_hz / channels must give >= 1 point per channel, "
            f"got {self.points_per_second} / {self.rotation_hz} / {self.channels}",
        )

    @property
    def points_per_sweep_per_channel(self) -> int:
        """Azimuth steps of one sweep: round(points_per_second / rotation_hz / channels) (391)."""
        return int(math.floor(self.points_per_second / self.rotation_hz / self.channels + 0.5))


@dataclass(frozen=True)
class SceneConfig:
    """Scene timing and agent choice: key frames every 0.2 s, 4 SUMO steps of 0.05 s apart."""

    frames: int = 100
    keyframe_interval_s: float = 0.2
    step_s: float = 0.05
    agents_min: int = 2
    agents_max: int = 5
    agent_radius_m: float = 45.0  #: agents are vehicles within this distance of the junction

    def __post_init__(self) -> None:
        _positive_int("scene frames", self.frames, 1)
        _positive_float("scene keyframe_interval_s", self.keyframe_interval_s)
        _positive_float("scene step_s", self.step_s)
        ratio = self.keyframe_interval_s / self.step_s
        _require(
            abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
            f"scene keyframe_interval_s must be a multiple of step_s ({self.step_s!r}), "
            f"got {self.keyframe_interval_s!r}",
        )
        _positive_int("scene agents_min", self.agents_min, 1)
        _positive_int("scene agents_max", self.agents_max, 1)
        _require(
            self.agents_min <= self.agents_max <= 5,
            f"scene agents_max must be in [agents_min ({self.agents_min}), 5], got {self.agents_max!r}",
        )
        _positive_float("scene agent_radius_m", self.agent_radius_m)

    @property
    def steps_per_keyframe(self) -> int:
        """SUMO steps between key frames (4 by default)."""
        return int(round(self.keyframe_interval_s / self.step_s))

    @property
    def duration_s(self) -> float:
        """Simulated time from the first to the last key frame."""
        return (self.frames - 1) * self.keyframe_interval_s


@dataclass(frozen=True)
class SimConfig:
    """Everything that fixes a simulated dataset; `seed` fixes network, traffic, agents, noise."""

    town: TownConfig = field(default_factory=TownConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    seed: int = 0
    town_name: str = "grid"

    def __post_init__(self) -> None:
        _require(
            self.town_name in TOWN_NAMES,
            f"unknown town {self.town_name!r}; allowed: {', '.join(TOWN_NAMES)}",
        )
        _require(
            isinstance(self.seed, int) and not isinstance(self.seed, bool) and self.seed >= 0,
            f"seed must be an integer >= 0, got {self.seed!r}",
        )
        for name, kind in (
            ("town", TownConfig),
            ("traffic", TrafficConfig),
            ("lidar", LidarConfig),
            ("scene", SceneConfig),
        ):
            _require(
                isinstance(getattr(self, name), kind),
                f"config {name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}",
            )

    def to_dict(self) -> dict:
        """Plain nested dict of every setting (JSON-serialisable)."""
        return asdict(self)

    def to_json(self) -> str:
        """Stable JSON text of every setting (sorted keys), kept with each scene for replay."""
        return json.dumps(self.to_dict(), sort_keys=True, indent=1)

    @classmethod
    def from_dict(cls, data: dict) -> SimConfig:
        """Inverse of `to_dict` (tuples restored); raises ValueError on unknown keys."""
        sections = {
            "town": TownConfig,
            "traffic": TrafficConfig,
            "lidar": LidarConfig,
            "scene": SceneConfig,
        }
        if not isinstance(data, dict):
            raise ValueError(
                f"a SimConfig is a JSON object of sections ({', '.join(sections)}), "
                f"got a {type(data).__name__}"
            )
        kwargs: dict = {}
        for key, value in data.items():
            if key in sections:
                kwargs[key] = _build_section(sections[key], value)
            elif key in ("seed", "town_name"):
                kwargs[key] = value
            else:
                raise ValueError(
                    f"unknown config key {key!r}; allowed: {', '.join([*sections, 'seed', 'town_name'])}"
                )
        return cls(**kwargs)


def _build_section(kind: type, values: dict) -> object:
    allowed = set(kind.__dataclass_fields__)
    if not isinstance(values, dict):
        raise ValueError(
            f"{kind.__name__} is a JSON object of its fields ({', '.join(sorted(allowed))}), "
            f"got {values!r}"
        )
    unknown = sorted(set(values) - allowed)
    if unknown:
        raise ValueError(
            f"unknown {kind.__name__} key {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
        )
    fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    return kind(**fixed)
