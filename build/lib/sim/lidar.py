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
reach a vehicle are moved into its unit-box frame and cast against the template; the nearest
vehicle hit wins. The world is cast after the vehicles, each ray only up to its vehicle hit
(embree stops early), and wins where it is nearer. The sensor's own vehicle is never hit.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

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
    fov = np.radians(config.horizontal_fov_deg)
    azimuth = fov * np.arange(steps) / steps
    if config.horizontal_fov_deg < 360.0:
        azimuth -= fov / 2  # a partial sweep looks ahead, as CARLA's: -fov/2 .. +fov/2 about +x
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


@dataclass(frozen=True)
class _RayBuffers:
    """Arrays of one batch size's S x R rays, reused by every cast of that size: filling them
    in place is cheaper than allocating (and page-faulting) ~2 MB of fresh arrays a frame."""

    pattern: np.ndarray  #: (S * R, 5) the sweep's direction, 0, ring, once per sensor
    directions: np.ndarray  #: (S * R, 3) float32 world directions
    origins: np.ndarray  #: (S * R, 3) float32 ray origins
    tfar: np.ndarray  #: (S * R,) float32 the range, embree's initial tfar
    ids: np.ndarray  #: (S * R,) int32 what each ray hit

    @classmethod
    def allocate(cls, pattern5: np.ndarray, num: int) -> _RayBuffers:
        rays = num * len(pattern5)
        return cls(
            pattern=np.tile(pattern5, (num, 1)),
            directions=np.empty((rays, 3), np.float32),
            origins=np.empty((rays, 3), np.float32),
            tfar=np.empty(rays, np.float32),
            ids=np.empty(rays, np.int32),
        )


#: signs (x along the length, y across) of a box's 4 BEV corners
_CORNER_SIGNS = np.array([[1.0, 1.0, -1.0, -1.0], [1.0, -1.0, 1.0, -1.0]])


class LidarCaster:
    """Casts sweeps against a static world (built once) plus per-sweep vehicle obstacles.

    `cast_batch` casts the sweeps of several sensors (one key frame's agents) in one pass: one
    embree call for all their rays against the world, one against the vehicle template, and
    every numpy step over all sensors at once, so its fixed costs are paid once a frame.
    A caster reuses its ray buffers from cast to cast: use one caster per thread.
    """

    def __init__(self, config: LidarConfig, world_vertices: np.ndarray, world_faces: np.ndarray):
        self.config = config
        self.pattern = lidar_pattern(config)
        self._static = embree_scene(world_vertices, world_faces)
        # the body+cabin mesh of a unit box (length along x, width along y, height along z):
        # every vehicle is this template under its own scale, yaw and position (an instance)
        unit = vehicle_vertices(np.zeros((1, 2)), np.zeros(1), np.ones((1, 3)))[0]
        self._template = embree_scene(unit, vehicle_faces(1))
        n = len(self.pattern.directions)
        self._pattern5 = np.zeros((n, 5), np.float32)
        self._pattern5[:, :3] = self.pattern.directions
        self._pattern5[:, 4] = self.pattern.ring
        self._buffers: dict[int, _RayBuffers] = {}  # by batch size S, reused cast to cast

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
        origins = np.asarray(origin_m, float).reshape(1, 3)
        rotations = np.asarray(global_R_sensor, float).reshape(1, 3, 3)
        return self.cast_batch(origins, rotations, obstacles, None, rng)[0]

    def cast_batch(
        self,
        origins_m: np.ndarray,
        global_R_sensors: np.ndarray,
        obstacles: Obstacles | None = None,
        own_obstacle: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> list[Sweep]:
        """S sweeps from sensors at global `origins_m` (S, 3) with orientations (S, 3, 3).

        `own_obstacle` (S,) int: the index in `obstacles` of each sensor's own vehicle, never
        hit by that sensor (-1 or None: none). Noise and drop-off draw from `rng` sensor by
        sensor, in order, exactly as S calls of `cast` would.
        """
        cfg = self.config
        origins = np.asarray(origins_m, float).reshape(-1, 3)
        rotations = np.asarray(global_R_sensors, float).reshape(-1, 3, 3)
        num = len(origins)
        if rotations.shape[0] != num:
            raise ValueError(f"{num} origins but {rotations.shape[0]} rotations")
        noisy = (
            cfg.dropoff_general_rate > 0 or cfg.dropoff_zero_intensity > 0 or cfg.noise_stddev_m > 0
        )
        if noisy and rng is None:
            raise ValueError("lidar noise/drop-off is on: cast() needs an rng, got None")
        n = len(self.pattern.directions)
        buf = self._buffers.get(num)
        if buf is None:
            buf = self._buffers[num] = _RayBuffers.allocate(self._pattern5, num)
        # (S * R, 3) world directions and origins, ray r of sensor k at k * R + r
        np.matmul(
            self.pattern.directions,
            rotations.astype(np.float32).transpose(0, 2, 1),
            out=buf.directions.reshape(num, n, 3),
        )
        dirs_global = buf.directions
        ray_origins = buf.origins.reshape(num, n, 3)
        for axis in range(3):  # column fills: broadcasting (S, 1, 3) into it is ~4x slower
            ray_origins[:, :, axis] = origins[:, axis, None]
        far = np.float32(cfg.range_m)
        # misses keep their initial tfar = range_m; embree reports only hits nearer than that
        buf.tfar.fill(far)
        vehicle_rays = vehicle_ids = np.zeros(0, np.int64)
        if obstacles is not None and len(obstacles.hit_ids):
            own = (
                np.full(num, -1, np.int64)
                if own_obstacle is None
                else np.asarray(own_obstacle, np.int64).reshape(num)
            )
            # vehicles first: a ray that meets one then searches the world only up to it, which
            # ends embree's traversal early (the static cast is most of a sweep's cost)
            vehicle_rays, vehicle_ids, vehicle_t = self._cast_vehicles(
                origins, rotations, dirs_global, buf.tfar, obstacles, own
            )
        dist = self._static.run(buf.origins, dirs_global, dists=buf.tfar, query="DISTANCE")
        if len(vehicle_rays):  # the world nearer than the vehicle hides it
            seen = np.flatnonzero(dist.take(vehicle_rays) >= vehicle_t)
            vehicle_rays, vehicle_ids = vehicle_rays.take(seen), vehicle_ids.take(seen)
        is_hit = dist < far
        ids = buf.ids  # (sweeps get copies: `take` below or in `_sweep`)
        ids.fill(STATIC_HIT_ID)
        ids[vehicle_rays] = vehicle_ids
        if not noisy:  # all sensors' points at once, then one view per sensor
            idx = np.flatnonzero(is_hit)
            hit_ids = ids.take(idx)
            bounds = [0, *np.searchsorted(idx, np.arange(1, num) * n).tolist(), len(idx)]
            points = self._points(idx, dist.take(idx), pattern=buf.pattern)
            return [Sweep(points[lo:hi], hit_ids[lo:hi]) for lo, hi in pairwise(bounds)]
        return [
            self._sweep(
                dist[k * n : (k + 1) * n],
                ids[k * n : (k + 1) * n],
                is_hit[k * n : (k + 1) * n],
                rng,
            )
            for k in range(num)
        ]

    def _sweep(
        self, dist: np.ndarray, ids: np.ndarray, is_hit: np.ndarray, rng: np.random.Generator | None
    ) -> Sweep:
        """One sensor's points from its rays' hit distances and ids (+ drop-off and noise)."""
        cfg = self.config
        if cfg.dropoff_general_rate > 0:  # CARLA drops these rays before casting
            is_hit = is_hit & (rng.random(len(dist)) >= cfg.dropoff_general_rate)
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
        return Sweep(self._points(idx, d, intensity), ids.take(idx))

    def _points(
        self,
        rays: np.ndarray,
        d: np.ndarray,
        intensity: np.ndarray | None = None,
        pattern: np.ndarray | None = None,
    ) -> np.ndarray:
        """(N, 5) float32 x, y, z, intensity, ring of hits at distances `d` along `rays` (rows
        of `pattern`, by default one sweep's (R, 5) direction, 0, ring)."""
        if intensity is None:
            intensity = np.exp(np.float32(-self.config.atmosphere_attenuation_rate) * d)
        pattern = self._pattern5 if pattern is None else pattern
        # (column-wise products: numpy's broadcast over (N, 3) x (N, 1) is several times slower)
        points = pattern.take(rays, axis=0)  # (N, 5): direction, 0, ring
        points[:, 0] *= d
        points[:, 1] *= d
        points[:, 2] *= d
        points[:, 3] = intensity
        return points

    def _cast_vehicles(
        self,
        origins: np.ndarray,
        rotations: np.ndarray,
        dirs_global: np.ndarray,
        dist: np.ndarray,
        obstacles: Obstacles,
        own: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast the rays that can reach a vehicle against its instanced template mesh.

        Every (ray, vehicle) pair is moved into the vehicle's unit-box frame,
        p' = S^-1 R^T (p - c) with S = diag(length, width, height); the map is affine, so the
        ray parameter t (metres along the unit world direction) is unchanged. One embree call
        casts all pairs of all sensors against the template, each pair limited to its ray's
        current distance `dist` (S * R,). Lowers `dist` in place where a vehicle is nearer and
        returns those rays, the `hit_ids` of the vehicle each hits and its distance.
        """
        m = len(obstacles.hit_ids)
        # the sensor in each box frame (x along the length, y across), metres: (S, M)
        rel_x = origins[:, 0:1] - obstacles.center_xy_m[None, :, 0]
        rel_y = origins[:, 1:2] - obstacles.center_xy_m[None, :, 1]
        c, s = np.cos(obstacles.yaw_rad), np.sin(obstacles.yaw_rad)
        along = c * rel_x + s * rel_y
        across = c * rel_y - s * rel_x
        size = obstacles.size_wlh_m
        gx = np.maximum(np.abs(along) - 0.5 * size[:, 1], 0.0)
        gy = np.maximum(np.abs(across) - 0.5 * size[:, 0], 0.0)
        gap = np.hypot(gx, gy)  # no point of the box is horizontally nearer than this
        mine = np.flatnonzero(own >= 0)
        gap[mine, own[mine]] = np.inf  # a sensor never sees its own vehicle
        near = np.flatnonzero(gap < self.config.range_m)  # (sensor, vehicle) pairs in reach
        none = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0, np.float32))
        if not len(near):
            return none
        sensor, vehicle = np.divmod(near, m)
        c, s, size = c.take(vehicle), s.take(vehicle), size.take(vehicle, axis=0)
        along, across, gap = (
            along.ravel().take(near),
            across.ravel().take(near),
            gap.ravel().take(near),
        )
        sensor_z = origins[:, 2].take(sensor)
        rays, owner = self._candidate_pairs(
            sensor_z, rotations, sensor, c, s, along, across, size, gap
        )
        if not len(rays):
            return none
        rays += sensor.take(owner) * len(self.pattern.directions)
        t_in = dist.take(rays)
        inv_l, inv_w, inv_h = 1.0 / size[:, 1], 1.0 / size[:, 0], 1.0 / size[:, 2]
        # per (sensor, vehicle): the sensor in the vehicle's unit-box frame (V, 3) and the
        # direction map's coefficients cos/l, sin/l, -sin/w, cos/w, 1/h (V, 5)
        origin_local = np.column_stack([along * inv_l, across * inv_w, sensor_z * inv_h])
        coef = np.column_stack([c * inv_l, s * inv_l, -s * inv_w, c * inv_w, inv_h])
        k = coef.astype(np.float32).take(owner, axis=0)  # (P, 5)
        d = dirs_global.take(rays, axis=0)  # (P, 3)
        dx, dy = d[:, 0], d[:, 1]
        dirs_local = np.empty_like(d)
        dirs_local[:, 0] = k[:, 0] * dx + k[:, 1] * dy
        dirs_local[:, 1] = k[:, 2] * dx + k[:, 3] * dy
        dirs_local[:, 2] = k[:, 4] * d[:, 2]
        # misses keep their tfar (the ray's current distance): a hit is a smaller distance
        t = self._template.run(
            origin_local.astype(np.float32).take(owner, axis=0),
            dirs_local,
            dists=t_in.copy(),
            query="DISTANCE",
        )
        got = np.flatnonzero(t < t_in)
        if not len(got):
            return none
        hit_rays, hit_t = rays.take(got), t.take(got)
        np.minimum.at(dist, hit_rays, hit_t)  # a ray may reach several vehicles: nearest wins
        nearest = np.flatnonzero(hit_t <= dist.take(hit_rays))
        hit_ids = obstacles.hit_ids.take(vehicle.take(owner.take(got.take(nearest))))
        return hit_rays.take(nearest), hit_ids, hit_t.take(nearest)

    def _candidate_pairs(
        self,
        sensor_z: np.ndarray,
        rotations: np.ndarray,
        sensor: np.ndarray,
        c: np.ndarray,
        s: np.ndarray,
        along: np.ndarray,
        across: np.ndarray,
        size_wlh_m: np.ndarray,
        gap: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(ray index within its sweep, pair index) (P,) each, for every ray that can reach the
        vehicle of each of V (sensor, vehicle) pairs within range.

        Each pair comes as the sensor's height `sensor_z`, its index `sensor` into the (S, 3, 3)
        `rotations`, its position in the vehicle's box frame (`along`, `across`, m), the
        vehicle's yaw (cos `c`, sin `s`), size (V, 3) and horizontal `gap` to the sensor. Each
        box (footprint from the ground to its roof) covers a rectangle of channels x azimuth
        steps as seen from the sensor (azimuths of its corners; elevations of its bottom and
        roof at its nearest and farthest points); the pairs are the cells of these rectangles.
        """
        cfg, pattern = self.config, self.pattern
        eps = 1e-6  # rad: rays exactly on a bound stay in
        channels, steps = pattern.channels, pattern.steps
        # a tilted sensor: no culling (every ray may reach every obstacle)
        tilted = (np.abs(rotations[:, 2, 2] - 1.0) >= 1e-9).take(sensor)
        rot = rotations[:, :2, :2].take(sensor, axis=0)  # (V, 2, 2)
        half_l, half_w = 0.5 * size_wlh_m[:, 1:2], 0.5 * size_wlh_m[:, 0:1]

        # BEV corners relative to the sensor, box frame then global then sensor frame (V, 4)
        lx = _CORNER_SIGNS[0] * half_l - along[:, None]
        ly = _CORNER_SIGNS[1] * half_w - across[:, None]
        cr, sr = c[:, None], s[:, None]
        gx, gy = cr * lx - sr * ly, sr * lx + cr * ly
        cx = gx * rot[:, 0, 0:1] + gy * rot[:, 1, 0:1]
        cy = gx * rot[:, 0, 1:2] + gy * rot[:, 1, 1:2]
        far = np.sqrt((cx * cx + cy * cy).max(axis=1))

        # rows: channels whose elevation lies in the box's elevation interval
        near = np.maximum(gap, 0.05)
        lo_el = np.arctan2(-sensor_z, near)  # its bottom at the nearest point
        top = size_wlh_m[:, 2] - sensor_z  # its roof, nearest point if above the sensor, else far
        hi_el = np.arctan2(top, np.where(top > 0, near, far))
        neg_el = -pattern.elevation_rad  # increasing with channel index
        r0 = np.where(tilted, 0, np.searchsorted(neg_el, -(hi_el + eps), side="left"))
        r1 = np.where(tilted, channels, np.searchsorted(neg_el, -(lo_el - eps), side="right"))

        # columns: the azimuth interval the footprint subtends (wrapping at 360 deg)
        step_rad = np.radians(cfg.horizontal_fov_deg) / steps
        corner_az = np.arctan2(cy, cx)  # (V, 4)
        mid = corner_az[:, :1]
        delta = np.mod(corner_az - mid + np.pi, 2 * np.pi) - np.pi
        lo, hi = delta.min(axis=1), delta.max(axis=1)
        lo_az = np.mod(mid[:, 0] + lo, 2 * np.pi)
        a = np.ceil((lo_az - eps) / step_rad).astype(np.int64)
        b = np.floor((lo_az + (hi - lo) + eps) / step_rad).astype(np.int64) + 1  # exclusive
        full = (gap <= 0.0) | (b - a >= steps) | (cfg.horizontal_fov_deg < 360.0) | tilted
        a = np.where(full, 0, a)
        b = np.where(full, steps, b)
        wrap = np.flatnonzero((a < 0) | (b > steps))
        pair = np.arange(len(gap))
        if len(wrap):  # split wrapping intervals in two: [a, b) -> [a mod S, S) + [0, b mod S)
            wa, wb = a.take(wrap), b.take(wrap)
            first_lo = np.where(wa < 0, wa + steps, wa)
            second_hi = np.where(wa < 0, wb, wb - steps)
            a = np.concatenate([a, np.zeros(len(wrap), np.int64)])
            b = np.concatenate([b, second_hi])
            a[wrap], b[wrap] = first_lo, steps
            r0, r1 = np.concatenate([r0, r0.take(wrap)]), np.concatenate([r1, r1.take(wrap)])
            pair = np.concatenate([pair, wrap])
        ok = np.flatnonzero((r1 > r0) & (b > a))
        r0, r1, a, b, pair = r0.take(ok), r1.take(ok), a.take(ok), b.take(ok), pair.take(ok)
        # enumerate the cells: rectangle i is (r1 - r0) runs of (b - a) consecutive rays, the run
        # of channel r starting at ray r * steps + a
        runs = r1 - r0
        run_rect = np.repeat(np.arange(len(runs)), runs)
        run_row = np.arange(int(runs.sum())) - np.repeat(np.cumsum(runs) - runs, runs)
        run_row += r0.take(run_rect)
        width = (b - a).take(run_rect)
        ends = np.cumsum(width)
        # ray = run start + position in the run: one repeat of (start - first cell of the run)
        offset = np.repeat(run_row * steps + a.take(run_rect) - (ends - width), width)
        owner = np.repeat(pair.take(run_rect), width)
        return np.arange(int(ends[-1]) if len(ends) else 0) + offset, owner
