import numpy as np
import pytest
import trimesh

from sim.config import LidarConfig
from sim.geometry import rotation_z
from sim.lidar import LidarCaster, Obstacles, lidar_pattern
from sim.records import STATIC_HIT_ID


def _wall_world(x_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A large wall whose near face is the plane x = x_m (and nothing else)."""
    wall = trimesh.creation.box((1.0, 400.0, 400.0))
    wall.apply_translation((x_m + 0.5, 0.0, 0.0))
    return wall.vertices, wall.faces


def _five_beams(**kw) -> LidarConfig:
    # elevations +10, 0, -10, -20, -30; 4 azimuth steps (0, 90, 180, 270 deg)
    return LidarConfig(channels=5, points_per_second=400, rotation_hz=20.0, **kw)


def test_pattern_channels_elevations_and_rings():
    pattern = lidar_pattern(LidarConfig())
    assert pattern.directions.shape == (32 * 391, 3)
    np.testing.assert_allclose(np.degrees(pattern.elevation_rad[[0, -1]]), [10.0, -30.0])
    np.testing.assert_allclose(np.diff(np.degrees(pattern.elevation_rad)), -40.0 / 31)
    np.testing.assert_array_equal(np.bincount(pattern.ring), np.full(32, 391))
    el = np.degrees(np.arcsin(pattern.directions[:, 2]))
    np.testing.assert_allclose(el, np.degrees(pattern.elevation_rad)[pattern.ring], atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(pattern.directions, axis=1), 1.0, atol=1e-6)


def test_a_partial_sweep_looks_ahead_as_carlas():
    """horizontal_fov_deg 120 used to sweep 0 .. 120 deg, forward round to the left (session 55)."""
    pattern = lidar_pattern(LidarConfig(channels=1, points_per_second=2400, horizontal_fov_deg=120))
    az = np.degrees(pattern.azimuth_rad)
    assert pattern.steps == 120 and az[0] == pytest.approx(-60.0) and az[-1] == pytest.approx(59.0)
    full = lidar_pattern(LidarConfig(channels=1, points_per_second=2400))
    assert np.degrees(full.azimuth_rad)[0] == 0.0  # a whole turn starts forward, as before


def test_ray_hits_wall_at_known_distance():
    caster = LidarCaster(_five_beams(), *_wall_world(20.0))
    sweep = caster.cast(np.array([0.0, 0.0, 0.0]), np.eye(3))
    # the forward beams hit the wall; forward horizontal beam (ring 1) at exactly (20, 0, 0)
    forward = (sweep.points[:, 0] > 0) & (np.abs(sweep.points[:, 1]) < 1e-3)
    level = forward & (sweep.points[:, 4] == 1)
    assert level.sum() == 1
    np.testing.assert_allclose(sweep.points[level, :3], [[20.0, 0.0, 0.0]], atol=0.01)
    assert sweep.points[level, 3] == pytest.approx(np.exp(-0.004 * 20.0), rel=1e-5)
    # ring 3 (-20 deg): distance 20 / cos(20 deg)
    down = forward & (sweep.points[:, 4] == 3)
    np.testing.assert_allclose(sweep.points[down, 2], [-20.0 * np.tan(np.radians(20))], atol=0.01)
    assert (sweep.hit_ids == STATIC_HIT_ID).all()


def test_sensor_rotation_and_vehicle_hit():
    # a vehicle 15 m ahead along global +y; sensor yawed to face +y, at z = 0.5
    caster = LidarCaster(_five_beams(), *_wall_world(500.0))
    box = Obstacles.from_boxes(
        np.array([[0.0, 15.0]]), np.array([np.pi / 2]), np.array([[2.0, 4.0, 1.5]]), np.array([7])
    )
    sweep = caster.cast(np.array([0.0, 0.0, 0.5]), rotation_z(np.pi / 2), box)
    level = (
        (sweep.points[:, 4] == 1) & (np.abs(sweep.points[:, 1]) < 1e-3) & (sweep.points[:, 0] > 0)
    )
    np.testing.assert_allclose(sweep.points[level, :3], [[13.0, 0.0, 0.0]], atol=0.01)
    assert sweep.hit_ids[level].tolist() == [7]


def test_range_cap():
    for range_m in (70.0, 70.1):  # 70.1 is not a float32: misses must still be misses
        far = LidarCaster(_five_beams(range_m=range_m), *_wall_world(80.0))
        assert len(far.cast(np.zeros(3), np.eye(3)).points) == 0
    near = LidarCaster(_five_beams(range_m=100.0), *_wall_world(80.0))
    points = near.cast(np.zeros(3), np.eye(3)).points
    assert len(points) > 0
    assert (np.linalg.norm(points[:, :3], axis=1) <= 100.0 + 1e-3).all()


def test_noise_and_dropoff_are_seeded():
    config = _five_beams(noise_stddev_m=0.05, dropoff_general_rate=0.3)
    big = LidarConfig(noise_stddev_m=0.05, dropoff_general_rate=0.3)
    caster = LidarCaster(big, *_wall_world(20.0))
    a = caster.cast(np.zeros(3), np.eye(3), rng=np.random.default_rng(1)).points
    b = caster.cast(np.zeros(3), np.eye(3), rng=np.random.default_rng(1)).points
    c = caster.cast(np.zeros(3), np.eye(3), rng=np.random.default_rng(2)).points
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)
    clean = LidarCaster(LidarConfig(), *_wall_world(20.0)).cast(np.zeros(3), np.eye(3)).points
    assert 0.6 * len(clean) < len(a) < 0.8 * len(clean)  # about 30 % dropped
    with pytest.raises(ValueError, match="needs an rng"):
        LidarCaster(config, *_wall_world(20.0)).cast(np.zeros(3), np.eye(3))


def test_caster_works_in_a_forked_child():
    """Workers started with fork (after the parent used embree) still cast correctly."""
    import multiprocessing

    LidarCaster(LidarConfig(), *_wall_world(20.0)).cast(np.zeros(3), np.eye(3))  # parent's device
    with multiprocessing.get_context("fork").Pool(1) as pool:
        counts = pool.map(_count_points_in_child, [20.0])
    assert counts == [
        len(LidarCaster(LidarConfig(), *_wall_world(20.0)).cast(np.zeros(3), np.eye(3)).points)
    ]


def _count_points_in_child(x_m: float) -> int:
    return len(LidarCaster(LidarConfig(), *_wall_world(x_m)).cast(np.zeros(3), np.eye(3)).points)


@pytest.mark.parametrize("noisy", [False, True])
def test_cast_batch_equals_one_cast_per_sensor_without_its_own_vehicle(noisy):
    """The batched pass (one key frame's agents) gives each sensor exactly its lone sweep."""
    rng = np.random.default_rng(5)
    centres = rng.uniform(-30, 30, (40, 2))
    yaws = rng.uniform(-np.pi, np.pi, 40)
    sizes = np.column_stack(
        [rng.uniform(1.5, 2.4, 40), rng.uniform(2.5, 6.0, 40), rng.uniform(1.3, 2.4, 40)]
    )
    everyone = Obstacles.from_boxes(centres, yaws, sizes, np.arange(40) + 100)
    own = np.array([3, 17, 29])
    origins = np.column_stack([centres[own], sizes[own, 2] + 0.1])
    rotations = np.stack([rotation_z(y) for y in yaws[own]])
    config = (
        LidarConfig(noise_stddev_m=0.02, dropoff_general_rate=0.1, dropoff_zero_intensity=0.2)
        if noisy
        else LidarConfig()
    )
    caster = LidarCaster(config, *_wall_world(25.0))
    batch = caster.cast_batch(origins, rotations, everyone, own, np.random.default_rng(9))
    lone_rng = np.random.default_rng(9)
    hit_vehicles = 0
    for k, i in enumerate(own):
        others = everyone.subset(np.arange(40) != i)
        lone = caster.cast(origins[k], rotations[k], others, lone_rng)
        np.testing.assert_array_equal(batch[k].points, lone.points)
        np.testing.assert_array_equal(batch[k].hit_ids, lone.hit_ids)
        assert 100 + i not in set(batch[k].hit_ids.tolist())  # never its own vehicle
        hit_vehicles += int((lone.hit_ids != STATIC_HIT_ID).sum())
    assert hit_vehicles > 1000  # the vehicles were really in view
