"""Routes: randomTrips.py by default (seeded, reproducible), random walks as the option."""

import dataclasses
import re

import numpy as np

from sim.config import SimConfig
from sim.scenario import Scenario
from sim.town import build_town
from sim.traffic import run_random_trips, scene_inputs


def _routes(routes_xml: str) -> list[tuple[str, ...]]:
    return [tuple(r.split()) for r in re.findall(r'<route edges="([^"]*)"', routes_xml)]


def test_randomtrips_is_the_default_and_reproducible(small_config):
    assert SimConfig().traffic.route_source == "randomtrips"
    town = build_town(small_config.town, small_config.seed)
    a = scene_inputs(town, small_config, np.random.default_rng(3))
    b = scene_inputs(town, small_config, np.random.default_rng(3))
    assert a.routes_xml == b.routes_xml  # same bytes
    c = scene_inputs(town, small_config, np.random.default_rng(4))
    assert c.routes_xml != a.routes_xml

    # the scene's routes are exactly randomTrips' (same seed, drawn first from the generator)
    seed = int(np.random.default_rng(3).integers(0, 2**31 - 1))
    n = small_config.traffic.vehicles
    min_distance_m = 0.5 * 100.0 * np.hypot(2, 2)  # capped at half the 3 x 3 grid's diagonal
    args = (town.net_path, 2 * n, seed, min_distance_m, small_config.traffic.fringe_factor)
    trips = run_random_trips(*args)
    assert trips == run_random_trips(*args)
    # the grid has no fringe edges: the fringe factor changes nothing there
    assert trips == run_random_trips(*args[:-1], 3.0)
    routes = _routes(a.routes_xml)
    assert routes == trips[: len(routes)]
    assert len(routes) >= n
    departs = [float(d) for d in re.findall(r'depart="([0-9.]+)"', a.routes_xml)]
    assert departs[:n] == [0.0] * n and departs == sorted(departs)
    # shortest-path routes over real successor edges
    successors = {
        town.graph.edge_ids[i]: {town.graph.edge_ids[j] for j in nxt}
        for i, nxt in enumerate(town.graph.successors)
    }
    for route in routes:
        assert all(b in successors[a] for a, b in zip(route[:-1], route[1:], strict=True))


def test_vehicle_count_stays_near_the_target(small_config):
    """Replacements depart as the first vehicles finish their trips."""
    cfg = dataclasses.replace(
        small_config, scene=dataclasses.replace(small_config.scene, frames=60)
    )
    counts = [len(s.vehicle_ids) for s in Scenario(cfg, 0).traffic_states()]
    n = cfg.traffic.vehicles
    assert 0.85 * n <= min(counts) and max(counts) <= 1.15 * n, counts


def test_random_walk_option(small_config):
    cfg = dataclasses.replace(
        small_config,
        traffic=dataclasses.replace(small_config.traffic, route_source="random-walk"),
    )
    town = build_town(cfg.town, cfg.seed)
    inputs = scene_inputs(town, cfg, np.random.default_rng(3))
    departs = re.findall(r'depart="([0-9.]+)"', inputs.routes_xml)
    assert departs == ["0.00"] * cfg.traffic.vehicles
    assert (
        inputs.routes_xml != scene_inputs(town, small_config, np.random.default_rng(3)).routes_xml
    )
    states = Scenario(cfg, 0).traffic_states()
    assert all(len(s.vehicle_ids) == cfg.traffic.vehicles for s in states)


def test_models_follow_the_configured_mixture(small_config):
    probs = [0.0] * 21
    probs[2], probs[5] = 1.0, 3.0
    cfg = dataclasses.replace(
        small_config,
        traffic=dataclasses.replace(
            small_config.traffic, vehicles=200, model_probabilities=tuple(probs)
        ),
    )
    town = build_town(cfg.town, cfg.seed)
    from sim.vehicles import CAR_MODELS

    types = re.findall(r'<vehicle id="[^"]*" type="([^"]*)"', scene_inputs(
        town, cfg, np.random.default_rng(0)).routes_xml)  # fmt: skip
    assert set(types) == {CAR_MODELS[2].name, CAR_MODELS[5].name}
    share = types.count(CAR_MODELS[5].name) / len(types)
    assert 0.65 < share < 0.85
