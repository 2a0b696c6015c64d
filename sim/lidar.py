"""A CARLA-style ray-cast LiDAR (`sensor.lidar.ray_cast` semantics) on embree (embreex).

One sweep = `channels` x `points_per_sweep_per_channel` rays (32 x 391 = 12,512 by default).
Channel i points at elevation upper - i * (upper - lower) / (channels - 1) (ring i, 0 = top);
azimuth step j at j * horizontal_fov / steps, counter-clockwise from the sensor's +x (forward).
A hit at distance d has intensity exp(-0.004 d); rays reach at most `range_m`. Optional
Gaussian range noise and CARLA's drop-off (a general rate, then intensity-based), both off by
default and drawn from the caller's generator.

The static world is one embree scene built once. Vehicles are instances of one template
scene, also built once: the body+cabin mesh of a unit box. Each vehicle's pose and size is an
affine map, so instead of moving meshes (and rebuilding a BVH every frame) the rays that can
reach a vehicle are moved into its unit-box frame and cast against the template, limited to
the static hit distance; the nearest hit wins. The sensor's own vehicle is never among them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.config import LidarConfig
from sim.records import STATIC_HIT_ID
from sim.vehicles import vehicle_faces, vehicle_vertices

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
    """Vehicles the LiDAR may hit this frame (global frame): M boxes, each drawn as the
    body+cabin mesh of `sim.vehicles` filling it.

    `hit_ids` (M,) int32 is what a point on vehicle m reports (its index in `KeyFrame.vehicles`).
    """

    center_xy_m: np.ndarray  #: (M, 2) box centres
    yaw_rad: np.ndarray  #: (M,)
    size_wlh_m: np.ndarray  #: (M, 3) width, length, height
    hit_ids: np.ndarray  #: (M,) int32

    @classmethod
    def from_boxes(
        cls,
        center_xy_m: np.ndarray,
        yaw_rad: np.ndarray,
        size_wlh_m: np.ndarray,
        hit_ids: np.ndarray,
    ) -> Obstacles:
        """Obstacles of M vehicle boxes: centres (M, 2), yaws (M,), sizes (M, 3) w, l, h."""
        return cls(
            center_xy_m=np.asarray(center_xy_m, float).reshape(-1, 2),
            yaw_rad=np.asarray(yaw_rad, float).reshape(-1),
            size_wlh_m=np.asarray(size_wlh_m, float).reshape(-1, 3),
            hit_ids=np.asarray(hit_ids, np.int32).reshape(-1),
        )

    @property
    def vertices(self) -> np.ndarray:
        """(M * 16, 3) float32 global mesh vertices (pair with `vehicle_faces(M)`)."""
        verts = vehicle_vertices(self.center_xy_m, self.yaw_rad, self.size_wlh_m)
        return verts.reshape(-1, 3).astype(np.float32)

    def subset(self, keep: np.ndarray) -> Obstacles:
        """The obstacles selected by a (M,) bool mask or index array."""
        idx = np.flatnonzero(keep) if np.asarray(keep).dtype == bool else np.asarray(keep)
        return Obstacles(
            self.center_xy_m[idx], self.yaw_rad[idx], self.size_wlh_m[idx], self.hit_ids[idx]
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
        # the body+cabin mesh of a unit box (length along x, width along y, height along z):
        # every vehicle is this template under its own scale, yaw and position (an instance)
        unit = vehicle_vertices(np.zeros((1, 2)), np.zeros(1), np.ones((1, 3)))[0]
        self._template = embree_scene(unit, vehicle_faces(1))
        n = len(self.pattern.directions)
        self._origins = np.empty((n, 3), np.float32)
        self._dists = np.full(n, config.range_m, np.float32)
        self._pattern5 = np.zeros((n, 5), np.float32)
        self._pattern5[:, :3] = self.pattern.directions
        self._pattern5[:, 4] = self.pattern.ring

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
        is_hit = dist < self._dists[0]  # (float32 range: a miss keeps exactly this value)
        ids: np.ndarray | None = None

        if obstacles is not None and len(obstacles.hit_ids):
            ids = self._cast_vehicles(origin_m, global_R_sensor, dirs_global, dist, obstacles)
            is_hit |= ids != STATIC_HIT_ID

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

    def _cast_vehicles(
        self,
        origin_m: np.ndarray,
        global_R_sensor: np.ndarray,
        dirs_global: np.ndarray,
        dist: np.ndarray,
        obstacles: Obstacles,
    ) -> np.ndarray:
        """Cast the rays that can reach a vehicle against its instanced template mesh.

        Every (ray, vehicle) pair is moved into the vehicle's unit-box frame,
        p' = S^-1 R^T (p - c) with S = diag(length, width, height); the map is affine, so the
        ray parameter t (metres along the unit world direction) is unchanged. One embree call
        casts all pairs against the template, each pair limited to its ray's current distance.
        Updates `dist` in place where a vehicle is nearer; returns (R,) int32 hit ids
        (STATIC_HIT_ID where no vehicle was hit).
        """
        ids = np.full(len(dist), STATIC_HIT_ID, np.int32)
        rays, vehicle, near_m = self._candidate_pairs(origin_m, global_R_sensor, obstacles)
        # a pair whose ray already stops (static world) before the vehicle's box cannot hit
        reach = np.flatnonzero(dist.take(rays) > near_m)
        rays, vehicle = rays.take(reach), vehicle.take(reach)
        if not len(rays):
            return ids
        c, s = np.cos(obstacles.yaw_rad), np.sin(obstacles.yaw_rad)
        inv_l, inv_w, inv_h = (1.0 / obstacles.size_wlh_m[:, i] for i in (1, 0, 2))
        rel = np.asarray(origin_m, float)[:2] - obstacles.center_xy_m  # (M, 2)
        origin_local = np.stack(  # (M, 3) the sensor in each unit-box frame
            [
                (c * rel[:, 0] + s * rel[:, 1]) * inv_l,
                (-s * rel[:, 0] + c * rel[:, 1]) * inv_w,
                float(origin_m[2]) * inv_h,
            ],
            axis=1,
        ).astype(np.float32)
        # per-vehicle coefficients of the direction map (M, 5): cos/l, sin/l, -sin/w, cos/w, 1/h
        coef = np.stack([c * inv_l, s * inv_l, -s * inv_w, c * inv_w, inv_h], 1).astype(np.float32)
        k = coef.take(vehicle, axis=0)  # (P, 5)
        d = dirs_global.take(rays, axis=0)  # (P, 3)
        dx, dy = d[:, 0], d[:, 1]
        dirs_local = np.empty_like(d)
        dirs_local[:, 0] = k[:, 0] * dx + k[:, 1] * dy
        dirs_local[:, 1] = k[:, 2] * dx + k[:, 3] * dy
        dirs_local[:, 2] = k[:, 4] * d[:, 2]
        hit = self._template.run(
            origin_local.take(vehicle, axis=0), dirs_local, dists=dist.take(rays), output=1
        )
        got = np.flatnonzero(hit["primID"] >= 0)
        if not len(got):
            return ids
        hit_rays, hit_t = rays.take(got), hit["tfar"].take(got)
        np.minimum.at(dist, hit_rays, hit_t)  # a ray may reach several vehicles: nearest wins
        nearest = hit_t <= dist.take(hit_rays)
        ids[hit_rays[nearest]] = obstacles.hit_ids.take(vehicle.take(got[nearest]))
        return ids

    def _candidate_pairs(
        self, origin_m: np.ndarray, global_R_sensor: np.ndarray, obstacles: Obstacles
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ray index, obstacle index, near distance) (P,) each, for every ray that can reach
        each obstacle within range; the near distance (m) is where the ray can first meet it.

        Each obstacle's box (footprint from the ground to its roof) covers a rectangle of
        channels x azimuth steps as seen from the sensor (azimuths of its corners; elevations of
        its bottom and roof at its nearest and farthest points); the pairs are the cells of
        these rectangles.
        """
        cfg, pattern = self.config, self.pattern
        eps = 1e-6  # rad: rays exactly on a bound stay in
        rot = np.asarray(global_R_sensor, float)[:2, :2]
        level = abs(float(global_R_sensor[2, 2]) - 1.0) < 1e-9  # the sensor yaws only
        # the sensor in each box frame (x along the length): distance to the box footprint
        rel = np.asarray(origin_m[:2], float) - obstacles.center_xy_m  # (M, 2)
        c, s = np.cos(obstacles.yaw_rad), np.sin(obstacles.yaw_rad)
        half_l, half_w = 0.5 * obstacles.size_wlh_m[:, 1], 0.5 * obstacles.size_wlh_m[:, 0]
        gx = np.maximum(np.abs(c * rel[:, 0] + s * rel[:, 1]) - half_l, 0.0)
        gy = np.maximum(np.abs(-s * rel[:, 0] + c * rel[:, 1]) - half_w, 0.0)
        gap = np.hypot(gx, gy)  # no point of the box is horizontally nearer than this
        reachable = np.flatnonzero(gap < cfg.range_m)
        if not len(reachable):
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32)
        gap = gap[reachable]
        height = obstacles.size_wlh_m[reachable, 2]
        sensor_z = float(origin_m[2])
        channels, steps = pattern.channels, pattern.steps

        # BEV corners in the sensor frame (M, 4, 2): azimuth interval and farthest distance
        sx = np.array([1.0, 1.0, -1.0, -1.0])
        sy = np.array([1.0, -1.0, 1.0, -1.0])
        lx = sx * half_l[reachable, None]
        ly = sy * half_w[reachable, None]
        cr, sr = c[reachable, None], s[reachable, None]
        corner = (
            np.stack(
                [
                    cr * lx - sr * ly - rel[reachable, None, 0],
                    sr * lx + cr * ly - rel[reachable, None, 1],
                ],
                axis=-1,
            )
            @ rot
        )  # (M, 4, 2) sensor frame
        far = np.hypot(corner[..., 0], corner[..., 1]).max(axis=1)

        # rows: channels whose elevation lies in the box's elevation interval
        near = np.maximum(gap, 0.05)
        lo_el = np.arctan2(-sensor_z, near)  # its bottom at the nearest point
        top = height - sensor_z  # its roof, nearest point if above the sensor, else farthest
        hi_el = np.where(top > 0, np.arctan2(top, near), np.arctan2(top, far))
        neg_el = -pattern.elevation_rad  # increasing with channel index
        r0 = np.searchsorted(neg_el, -(hi_el + eps), side="left")
        r1 = np.searchsorted(neg_el, -(lo_el - eps), side="right")
        if not level:  # a tilted sensor: no culling (every ray may reach every obstacle)
            r0, r1 = np.zeros_like(r0), np.full_like(r1, channels)

        # columns: the azimuth interval the footprint subtends (wrapping at 360 deg)
        step_rad = np.radians(cfg.horizontal_fov_deg) / steps
        corner_az = np.arctan2(corner[..., 1], corner[..., 0])  # (M, 4)
        mid = corner_az[:, 0]
        delta = np.mod(corner_az - mid[:, None] + np.pi, 2 * np.pi) - np.pi
        lo_az = np.mod(mid + delta.min(axis=1), 2 * np.pi)
        span = delta.max(axis=1) - delta.min(axis=1)
        a = np.ceil((lo_az - eps) / step_rad).astype(np.int64)
        b = np.floor((lo_az + span + eps) / step_rad).astype(np.int64) + 1  # exclusive
        inside = gap <= 0.0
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
        owner = np.concatenate([reachable, reachable[wrap_lo | wrap_hi]])[ok]
        rr0, rr1, c0, c1 = rr0[ok], rr1[ok], c0[ok], c1[ok]
        # enumerate the cells of every rectangle: rect i has (rr1 - rr0) x (c1 - c0) cells
        widths = c1 - c0
        counts = (rr1 - rr0) * widths
        rect = np.repeat(np.arange(len(counts)), counts)
        within = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        row = rr0.take(rect) + within // widths.take(rect)
        col = c0.take(rect) + within % widths.take(rect)
        owner_near = np.concatenate([gap, gap[wrap_lo | wrap_hi]])[ok].astype(np.float32)
        return row * steps + col, owner.take(rect), owner_near.take(rect)
