import pytest

from sim.config import LidarConfig, SceneConfig, SimConfig, TownConfig, TrafficConfig


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: SimConfig(town_name="town05"), r"unknown town 'town05'; allowed: grid"),
        (lambda: TrafficConfig(vehicles=0), r"traffic vehicles must be an integer >= 1, got 0"),
        (lambda: TrafficConfig(vehicles=-5), r"got -5"),
        (lambda: TownConfig(blocks_x=1), r"town blocks_x must be an integer >= 2, got 1"),
        (lambda: TownConfig(lanes_per_direction=0), r"lanes_per_direction .* got 0"),
        (lambda: LidarConfig(channels=0), r"lidar channels must be an integer >= 1, got 0"),
        (lambda: LidarConfig(range_m=0.0), r"lidar range_m must be a finite number > 0, got 0.0"),
        (lambda: LidarConfig(range_m=-3), r"got -3"),
        (lambda: LidarConfig(upper_fov_deg=-40.0), r"upper_fov_deg must be >= lower_fov_deg"),
        (lambda: LidarConfig(points_per_second=0), r"points_per_second .* got 0"),
        (lambda: SceneConfig(frames=0), r"scene frames must be an integer >= 1, got 0"),
        (
            lambda: SceneConfig(agents_max=6),
            r"agents_max must be in \[agents_min \(2\), 5\], got 6",
        ),
        (lambda: SceneConfig(keyframe_interval_s=0.07), r"multiple of step_s"),
        (lambda: TrafficConfig(model_probabilities=(1.0,)), r"must have 21 entries, got 1"),
        (
            lambda: TrafficConfig(route_source="duarouter"),
            r"route_source must be one of randomtrips, random-walk, got 'duarouter'",
        ),
        (lambda: TrafficConfig(fringe_factor=0.5), r"fringe_factor must be .* >= 1, got 0.5"),
        (lambda: TrafficConfig(trip_speed_fraction=0), r"trip_speed_fraction .* got 0"),
        (lambda: TrafficConfig(vehicles=True), r"vehicles must be an integer >= 1, got True"),
        (
            lambda: LidarConfig(range_m=float("inf")),
            r"range_m must be a finite number > 0, got inf",
        ),
        (
            lambda: TownConfig(building_height_range_m=(20.0, 10.0)),
            r"building_height_range_m must satisfy 0.5 <= low <= high, got \(20.0, 10.0\)",
        ),
        (
            lambda: TownConfig(building_lot_range_m=(12.0, 20.0, 30.0)),
            r"building_lot_range_m must be a pair \(low, high\) of numbers",
        ),
        (lambda: TownConfig(building_fill_probability=1.5), r"in \[0, 1\], got 1.5"),
        (lambda: TrafficConfig(model_probabilities=(0.0,) * 21), r"with a positive sum"),
        (lambda: SimConfig.from_dict({"lidar": {"beams": 64}}), r"unknown LidarConfig key 'beams'"),
        (lambda: SimConfig(seed=-1), r"seed must be an integer >= 0, got -1"),
        (
            lambda: LidarConfig(dropoff_general_rate=1.5),
            r"lidar dropoff_general_rate must be in \[0, 1\], got 1.5",
        ),
        (lambda: LidarConfig(horizontal_fov_deg=0), r"horizontal_fov_deg must be in \(0, 360\]"),
        (lambda: LidarConfig(noise_stddev_m=-0.5), r"noise_stddev_m must be a finite number >= 0"),
        # JSON's true is no number (a --config passed it as 1; session 63)
        (lambda: TrafficConfig(warmup_s=True), r"warmup_s must be a finite number >= 0, got True"),
        (lambda: LidarConfig(range_m=True), r"range_m must be a finite number > 0, got True"),
        (
            lambda: LidarConfig(upper_fov_deg=True),
            r"upper_fov_deg must be in \[-90, 90\], got True",
        ),
        (lambda: LidarConfig(dropoff_general_rate=False), r"must be in \[0, 1\], got False"),
        (lambda: TownConfig(building_lot_range_m=(True, 20.0)), r"must be a pair \(low, high\)"),
        (
            lambda: SimConfig.from_dict({"town": {"block_length_m": True}}),
            r"block_length_m .* got True",
        ),
        # a string is no flag: "false" is truthy and built the buildings (session 64)
        (
            lambda: SimConfig.from_dict({"town": {"buildings": "false"}}),
            r"town buildings must be true or false, got 'false'",
        ),
        (lambda: TownConfig(street_poles="no"), r"town street_poles must be true or false"),
        (
            lambda: SimConfig.from_dict({"traffic": {"model_probabilities": 5}}),
            r"model_probabilities must be a list of 21 numbers or null, got 5",
        ),
        (
            lambda: SimConfig.from_dict({"traffic": {"model_probabilities": "abc"}}),
            r"model_probabilities must be a list of 21 numbers or null, got 'abc'",
        ),
        (
            lambda: TownConfig(building_fill_probability=True),
            r"building_fill_probability must be a number in \[0, 1\], got True",
        ),
    ],
)
def test_bad_values_give_one_line_errors(build, message):
    with pytest.raises(ValueError, match=message) as info:
        build()
    assert "\n" not in str(info.value)


def test_defaults_follow_v2x_sim():
    lidar = LidarConfig()
    assert lidar.channels * lidar.points_per_sweep_per_channel == 12_512
    assert lidar.points_per_sweep_per_channel == 391
    scene = SceneConfig()
    assert scene.steps_per_keyframe == 4 and scene.frames == 100


def test_json_round_trip():
    config = SimConfig(seed=3, lidar=LidarConfig(range_m=50.0))
    again = SimConfig.from_dict(__import__("json").loads(config.to_json()))
    assert again == config
    with pytest.raises(ValueError, match="unknown config key 'weather'"):
        SimConfig.from_dict({"weather": 1})
