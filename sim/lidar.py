"""A CARLA-style ray-cast LiDAR (`sensor.lidar.ray_cast` semantics) on embree (embreex).

One sweep = `channels` x `points_per_sweep_per_channel` rays (32 x 391 = 12,500 by default).
Channel i points at elevation upper - i * (upper - lower) / (channels - 1) (ring i, 0 = top);
azimuth step j at j * horizontal_fov / steps, counter-clockwise from the sensor's +x (forward).
A hit at distance d has intensity exp(-0.004 d); rays reach at most `range_m`. Optional
Gaussian range noise and CARLA's drop-off (a general rate, then intensity-based), both off by
default and drawn from the caller's generator.

The static world is one embree scene built once. Vehicles move, so each sweep builds a small
second scene holding only the vehicles that can be in range (never the sensor's own vehicle),
casts only the rays whose (channel, azimuth) cell can reach one of them, and keeps the nearer
of the two hits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.config import LidarConfig
from sim.records import STATIC_HIT_ID
from sim.vehicles import FACES_PER_VEHICLE, VERTICES_PER_VEHICLE, vehicle_faces, vehicle_vertices

try:  # the fast backend; a failed import is raised only when a caster is built
    from embreex import rtcore as _rtcore
    from embreex import rtcore_scene as _rtcore_scene
    from embreex.mesh_construction import TriangleMesh as _TriangleMesh

    _EMBREE_ERROR: ImportError | None = None
except ImportError as error:  # pragma: no cover - embreex is a hard dependency
    _EMBREE_ERROR = error

_DEVICE = None


def _device():
    """One embree device per process (creating one per scene is slow)."""
    global _DEVICE
    if _EMBREE_ERROR is not None:
        raise ImportError(f"embreex is required for the LiDAR: {_EMBREE_ERROR}")
    if _DEVICE is None:
        _DEVICE = _rtcore.EmbreeDevice()
    return _DEVICE


def embree_scene(vertices: np.ndarray, faces: np.ndarray):
    """An embree scene of one triangle mesh: (V, 3) vertices, (F, 3) faces."""
    scene = _rtcore_scene.EmbreeScene(_device())
    _TriangleMesh(
        scene,
        np.ascontiguousarray(vertices, dtype=np.float32),
        np.ascontiguousarray(faces, dtype=np.int32),
    )
    return scene


@dataclass(frozen=True)
class LidarPattern:
    """The fixed rays of one sweep, in the sensor frame (x forward, y left, z up).

    Rays are ordered channel-major: ray r = channel * steps + azimuth step.
    """

    directions: np.ndarray  #: (R, 3) float32 unit vectors
    ring: np.ndarray  #: (R,) int32 channel index, 0 = the top beam
    elevation_rad: np.ndarray  #: (channels,) elevation of each channel
    azimuth_rad: np.ndarray  #: (steps,) azimuth of each step
    channels: int
    steps: int


def lidar_pattern(config: LidarConfig) -> LidarPattern:
    """The sweep's ray directions and ring ids from the LiDAR settings."""
    channels, steps = config.channels, config.points_per_sweep_per_channel
    if channels > 1:
        step = (config.upper_fov_deg - config.lower_fov_deg) / (channels - 1)
        elevation = np.radians(config.upper_fov_deg - step * np.arange(channels))
    else:
        elevation = np.radians(np.array([config.upper_fov_deg], float))
    azimuth = np.radians(config.horizontal_fov_deg) * np.arange(steps) / steps
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")  # (channels, steps)
    directions = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    ring = np.repeat(np.arange(channels, dtype=np.int32), steps)
    return LidarPattern(
        directions=directions.reshape(-1, 3).astype(np.float32),
        ring=ring,
        elevation_rad=elevation,
        azimuth_rad=azimuth,
        channels=channels,
        steps=steps,
    )


@dataclass(frozen=True)
class Obstacles:
    """Vehicles the LiDAR may hit this frame (global frame), as stacked body+cabin meshes.

    `vertices` (M * 16, 3) from `sim.vehicles.vehicle_vertices`; `hit_ids` (M,) int32 is what a
    point on vehicle m reports (its index in `KeyFrame.vehicles`); `center_xy_m` (M, 2),
    `radius_m` (M,) (half the box diagonal) and `height_m` (M,) bound each one.
    """

    vertices: np.ndarray
    hit_ids: np.ndarray
    center_xy_m: np.ndarray
    radius_m: np.ndarray
    height_m: np.ndarray

    @classmethod
    def from_boxes(
        cls,
        center_xy_m: np.ndarray,
        yaw_rad: np.ndarray,
        size_wlh_m: np.ndarray,
        hit_ids: np.ndarray,
    ) -> Obstacles:
        """Obstacles of N vehicle boxes: centres (N, 2), yaws (N,), sizes (N, 3) w, l, h."""
        size = np.asarray(size_wlh_m, float).reshape(-1, 3)
        centre = np.asarray(center_xy_m, float).reshape(-1, 2)
        verts = vehicle_vertices(centre, np.asarray(yaw_rad, float).reshape(-1), size)
        return cls(
            vertices=verts.reshape(-1, 3).astype(np.float32),
            hit_ids=np.asarray(hit_ids, np.int32).reshape(-1),
            center_xy_m=centre,
            radius_m=0.5 * np.hypot(size[:, 0], size[:, 1]),
            height_m=size[:, 2].copy(),
        )

    def subset(self, keep: np.ndarray) -> Obstacles:
        """The obstacles selected by a (M,) bool mask or index array."""
        idx = np.flatnonzero(keep) if np.asarray(keep).dtype == bool else np.asarray(keep)
        v = self.vertices.reshape(-1, VERTICES_PER_VEHICLE, 3)[idx].reshape(-1, 3)
        return Obstacles(
            v, self.hit_ids[idx], self.center_xy_m[idx], self.radius_m[idx], self.height_m[idx]
        )


@dataclass(frozen=True)
class Sweep:
    """One sweep's points and what each hit."""

    points: np.ndarray  #: (N, 5) float32 x, y, z, intensity, ring in the sensor frame
    hit_ids: np.ndarray  #: (N,) int32 Obstacles.hit_ids value, or records.STATIC_HIT_ID


class LidarCaster:
    """Casts sweeps against a static world (built once) plus per-sweep vehicle obstacles."""

    def __init__(self, config: LidarConfig, world_vertices: np.ndarray, world_faces: np.ndarray):
        self.config = config
        self.pattern = lidar_pattern(config)
        self._static = embree_scene(world_vertices, world_faces)
        n = len(self.pattern.directions)
        self._origins = np.empty((n, 3), np.float32)
        self._dists = np.full(n, config.range_m, np.float32)
        self._pattern5 = np.zeros((n, 5), np.float32)
        self._pattern5[:, :3] = self.pattern.directions
        self._pattern5[:, 4] = self.pattern.ring
        gap_deg = (config.upper_fov_deg - config.lower_fov_deg) / max(config.channels - 1, 1)
        self._elevation_pad = 0.5 * np.radians(gap_deg) + 1e-6  # half the gap between beams

    def cast(
        self,
        origin_m: np.ndarray,
        global_R_sensor: np.ndarray,
        obstacles: Obstacles | None = None,
        rng: np.random.Generator | None = None,
    ) -> Sweep:
        """One sweep from a sensor at global `origin_m` (3,) with orientation (3, 3).

        `obstacles` must not contain the sensor's own vehicle. `rng` is needed only when noise or
        drop-off is on.
        """
        cfg = self.config
        pattern = self.pattern
        noisy = (
            cfg.dropoff_general_rate > 0 or cfg.dropoff_zero_intensity > 0 or cfg.noise_stddev_m > 0
        )
        if noisy and rng is None:
            raise ValueError("lidar noise/drop-off is on: cast() needs an rng, got None")
        dirs_global = pattern.directions @ np.asarray(global_R_sensor, np.float32).T
        self._origins[:] = np.asarray(origin_m, np.float32)
        # misses keep their initial tfar = range_m; embree reports only hits nearer than that
        dist = self._static.run(
            self._origins, dirs_global, dists=self._dists.copy(), query="DISTANCE"
        )
        is_hit = dist < cfg.range_m
        ids: np.ndarray | None = None

        if obstacles is not None and len(obstacles.hit_ids):
            rays, reachable = self._candidate_rays(origin_m, global_R_sensor, obstacles)
            if len(rays):
                local = obstacles.subset(reachable)
                scene = embree_scene(local.vertices, vehicle_faces(len(local.hit_ids)))
                dyn = scene.run(
                    self._origins[: len(rays)],
                    dirs_global.take(rays, axis=0),
                    dists=dist.take(rays),
                    output=1,
                )
                got = dyn["primID"] >= 0
                hit_rays = rays[got]
                dist[hit_rays] = dyn["tfar"][got]
                is_hit[hit_rays] = True
                ids = np.full(len(dist), STATIC_HIT_ID, np.int32)
                ids[hit_rays] = local.hit_ids[dyn["primID"][got] // FACES_PER_VEHICLE]

        if cfg.dropoff_general_rate > 0:  # CARLA drops these rays before casting
            is_hit &= rng.random(len(dist)) >= cfg.dropoff_general_rate
        idx = np.flatnonzero(is_hit)
        d = dist[idx]
        intensity = np.exp(np.float32(-cfg.atmosphere_attenuation_rate) * d)
        if cfg.dropoff_zero_intensity > 0:  # CARLA: keep p = 1 - z + z * I / limit below the limit
            z, limit = cfg.dropoff_zero_intensity, max(cfg.dropoff_intensity_limit, 1e-9)
            p_keep = np.where(intensity > limit, 1.0, 1.0 - z + z * intensity / limit)
            keep = np.flatnonzero(rng.random(len(idx)) < p_keep)
            idx, d, intensity = idx[keep], d[keep], intensity[keep]
        if cfg.noise_stddev_m > 0:  # CARLA: Gaussian noise along the ray, after the intensity
            d = d + rng.normal(0.0, cfg.noise_stddev_m, len(idx)).astype(np.float32)
        # (column-wise products: numpy's broadcast over (N, 3) x (N, 1) is several times slower)
        points = self._pattern5.take(idx, axis=0)  # (N, 5): direction, 0, ring
        points[:, 0] *= d
        points[:, 1] *= d
        points[:, 2] *= d
        points[:, 3] = intensity
        hit_ids = ids.take(idx) if ids is not None else np.full(len(idx), STATIC_HIT_ID, np.int32)
        return Sweep(points, hit_ids)

    def _candidate_rays(
        self, origin_m: np.ndarray, global_R_sensor: np.ndarray, obstacles: Obstacles
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the rays whose (channel, azimuth) cell can reach an obstacle.

        Each obstacle is bounded by a vertical cylinder (radius = half its box diagonal, from the
        ground to its roof), which covers a rectangle of channels x azimuth steps as seen from
        the sensor; the union of the rectangles is painted with a 2-D difference array.
        Returns (sorted ray indices, indices of the obstacles within range).
        """
        cfg, pattern = self.config, self.pattern
        rel = obstacles.center_xy_m - np.asarray(origin_m[:2], float)
        rot = np.asarray(global_R_sensor, float)[:2, :2]
        level = abs(float(global_R_sensor[2, 2]) - 1.0) < 1e-9  # the sensor yaws only
        local = rel @ rot  # sensor-frame xy of each centre
        dist = np.hypot(local[:, 0], local[:, 1])
        reachable = np.flatnonzero(dist - obstacles.radius_m < cfg.range_m)
        if not len(reachable):
            return np.zeros(0, np.int64), reachable
        local, dist = local[reachable], dist[reachable]
        radius, height = obstacles.radius_m[reachable], obstacles.height_m[reachable]
        sensor_z = float(origin_m[2])
        channels, steps = pattern.channels, pattern.steps

        # rows: channels whose elevation lies in the cylinder's elevation interval (+ half a gap)
        near = np.maximum(dist - radius, 0.05)
        lo_el = np.arctan2(-sensor_z, near)  # its ground circle at the nearest point
        top = height - sensor_z  # its roof, nearest point if above the sensor, else farthest
        hi_el = np.where(top > 0, np.arctan2(top, near), np.arctan2(top, dist + radius))
        pad = self._elevation_pad
        neg_el = -pattern.elevation_rad  # increasing with channel index
        r0 = np.searchsorted(neg_el, -(hi_el + pad), side="left")
        r1 = np.searchsorted(neg_el, -(lo_el - pad), side="right")
        if not level:  # a tilted sensor: no culling (every ray may reach every obstacle)
            r0, r1 = np.zeros_like(r0), np.full_like(r1, channels)

        # columns: the azimuth interval the cylinder subtends (wrapping at 360 deg)
        step_rad = np.radians(cfg.horizontal_fov_deg) / steps
        centre_az = np.mod(np.arctan2(local[:, 1], local[:, 0]), 2 * np.pi)
        inside = dist <= radius * 1.05
        half = np.arcsin(np.clip(radius / np.maximum(dist, 1e-6), 0.0, 1.0))
        a = np.floor((centre_az - half) / step_rad).astype(np.int64)
        b = np.ceil((centre_az + half) / step_rad).astype(np.int64) + 1  # exclusive
        full = inside | (b - a >= steps) | (cfg.horizontal_fov_deg < 360.0) | (not level)
        a = np.where(full, 0, a)
        b = np.where(full, steps, b)
        wrap_lo, wrap_hi = a < 0, b > steps
        # split wrapping intervals in two: [a, b) -> [a mod S, S) + [0, b mod S)
        c0 = np.concatenate(
            [np.where(wrap_lo, a + steps, a), np.zeros(int((wrap_lo | wrap_hi).sum()), np.int64)]
        )
        c1 = np.concatenate(
            [
                np.where(wrap_lo, steps, np.where(wrap_hi, steps, b)),
                np.where(wrap_lo, b, b - steps)[wrap_lo | wrap_hi],
            ]
        )
        rr0 = np.concatenate([r0, r0[wrap_lo | wrap_hi]])
        rr1 = np.concatenate([r1, r1[wrap_lo | wrap_hi]])
        ok = (rr1 > rr0) & (c1 > c0)
        rr0, rr1, c0, c1 = rr0[ok], rr1[ok], c0[ok], c1[ok]
        diff = np.zeros((channels + 1, steps + 1), np.int32)
        np.add.at(diff, (rr0, c0), 1)
        np.add.at(diff, (rr0, c1), -1)
        np.add.at(diff, (rr1, c0), -1)
        np.add.at(diff, (rr1, c1), 1)
        covered = np.cumsum(np.cumsum(diff, axis=0), axis=1)[:channels, :steps] > 0
        return np.flatnonzero(covered), reachable
