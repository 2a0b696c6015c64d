"""Routes: randomTrips.py by default (seeded, reproducible), random walks as the option."""

import dataclasses
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest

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


def _walks(small_config, **traffic):
    """small_config on random walks (no randomTrips run: cheap inputs), traffic fields changed."""
    return dataclasses.replace(
        small_config,
        traffic=dataclasses.replace(small_config.traffic, route_source="random-walk", **traffic),
    )


def test_warmup_is_the_configured_steps_plus_a_seeded_jitter(small_config):
    cfg = _walks(small_config, warmup_s=2.0, warmup_jitter_s=0.0)
    town = build_town(cfg.town, cfg.seed)
    assert scene_inputs(town, cfg, np.random.default_rng(0)).warmup_steps == 40  # 2 s / 0.05 s
    cfg = _walks(small_config, warmup_s=2.0, warmup_jitter_s=1.0)
    steps = {scene_inputs(town, cfg, np.random.default_rng(s)).warmup_steps for s in range(8)}
    assert len(steps) > 2 and steps <= set(range(40, 61))


def test_traffic_lights_get_seeded_offsets_within_their_cycle(small_config):
    from xml.etree import ElementTree

    cfg = _walks(small_config)
    town = build_town(cfg.town, cfg.seed)
    inputs = scene_inputs(town, cfg, np.random.default_rng(0))
    logics = list(ElementTree.fromstring(inputs.tls_xml).iter("tlLogic"))
    assert len(logics) == len(inputs.tls_offsets) == 9  # every junction of the 3 x 3 grid
    offsets = []
    for logic, (tls_id, offset_s) in zip(logics, inputs.tls_offsets, strict=True):
        cycle_s = sum(float(p.get("duration")) for p in logic.iter("phase"))
        assert logic.get("id") == tls_id and logic.get("programID") == "v2xsim"
        assert float(logic.get("offset")) == offset_s and 0.0 <= offset_s < cycle_s
        offsets.append(offset_s)
    assert len(set(offsets)) == len(offsets)  # no two junctions in lock step


def test_replacements_depart_as_the_first_trips_are_expected_to_end(small_config):
    cfg = dataclasses.replace(
        small_config, scene=dataclasses.replace(small_config.scene, frames=200)
    )
    town = build_town(cfg.town, cfg.seed)
    routes_xml = scene_inputs(town, cfg, np.random.default_rng(3)).routes_xml
    n = cfg.traffic.vehicles
    departs = re.findall(r'depart="([0-9.]+)" departLane="random" departPos="(\w+)"', routes_xml)
    assert departs[:n] == [("0.00", "random_free")] * n
    later = departs[n:]
    horizon_s = 2.0 + 2.0 + 199 * 0.2 + 1.0
    assert later and all(0.0 < float(t) < horizon_s and pos == "base" for t, pos in later)


def test_states_give_box_centres_moving_along_their_yaw_at_their_speed(small_config):
    """Between two key frames 0.2 s apart a vehicle on one edge moves its speed x 0.2 s (m/s,
    not km/h) along its yaw."""
    states = Scenario(small_config, 0).traffic_states()
    checked = 0
    for a, b in zip(states[:-1], states[1:], strict=True):
        for i, vid in enumerate(a.vehicle_ids):
            if vid not in b.vehicle_ids:
                continue
            j = b.vehicle_ids.index(vid)
            if a.edge_ids[i] != b.edge_ids[j] or a.edge_ids[i].startswith(":"):
                continue  # straight stretches only (not across a junction)
            step = b.center_xy_m[j] - a.center_xy_m[i]
            heading = np.array([np.cos(a.yaw_rad[i]), np.sin(a.yaw_rad[i])])
            mean_speed = 0.5 * (a.speed_mps[i] + b.speed_mps[j])
            # along the yaw (a lane change moves a vehicle sideways, not forwards)
            assert step @ heading == pytest.approx(0.2 * mean_speed, abs=0.15)
            checked += mean_speed > 2.0
    assert checked > 20


def test_vehicles_enter_at_full_speed(small_config):
    """departSpeed "max": the first step's traffic already drives (not a town at a standstill
    for the first seconds of every scene)."""
    from sim.traffic import TrafficSim

    cfg = _walks(small_config)
    town = build_town(cfg.town, cfg.seed)
    inputs = scene_inputs(town, cfg, np.random.default_rng(0))
    with TrafficSim(inputs, town.net_path) as sim:
        sim.step(1)
        state = sim.state()
    assert sim.step_s == pytest.approx(0.05) and state.time_s == pytest.approx(0.05)
    assert len(state.vehicle_ids) > 0.8 * cfg.traffic.vehicles  # a few wait for room
    assert np.median(state.speed_mps) > 0.5 * cfg.town.speed_limit_mps


def test_sumo_files_go_to_the_named_scratch_folder_and_are_removed(small_config, tmp_path):
    """randomTrips' and libsumo's files live in the folder `scratch_under` names while they are
    needed (a killed process's are found there, not lost in the system's temp folder) and are
    gone after; without a name they go to the system's temp folder."""
    from sim.scratch import scratch_directory, scratch_root, scratch_under
    from sim.traffic import TrafficSim

    town = build_town(small_config.town, small_config.seed)
    scratch = tmp_path / "scratch"
    assert scratch_root() is None
    with scratch_under(scratch) as folder:
        assert folder == scratch and scratch_root() == scratch and scratch.is_dir()
        inputs = scene_inputs(town, small_config, np.random.default_rng(3))  # randomTrips
        assert list(scratch.iterdir()) == []
        with TrafficSim(inputs, town.net_path) as sim:
            (running,) = scratch.iterdir()
            assert running.name.startswith("v2xsim_sumo_")
            assert (running / "routes.rou.xml").read_text() == inputs.routes_xml
            sim.step(1)
        assert list(scratch.iterdir()) == []
        with scratch_under(tmp_path / "inner"):
            with scratch_directory("x_") as inner:
                assert Path(inner).parent == tmp_path / "inner"
        assert scratch_root() == scratch
    assert scratch_root() is None
    with scratch_directory("x_") as outside:
        assert Path(outside).parent == Path(tempfile.gettempdir())


def test_randomtrips_runs_in_the_scratch_folder(small_config, tmp_path, monkeypatch):
    """run_random_trips' working folder is made in the scratch root."""
    import sim.traffic as traffic
    from sim.scratch import scratch_under

    seen = []
    real_run = traffic.run_tied

    def spy(args, **kwargs):
        seen.append(Path(kwargs["cwd"]))
        return real_run(args, **kwargs)

    monkeypatch.setattr(traffic, "run_tied", spy)
    town = build_town(small_config.town, small_config.seed)
    with scratch_under(tmp_path / "s"):
        routes = run_random_trips(town.net_path, 10, 1, 50.0, 1.0)
    assert routes and len(seen) == 1
    assert seen[0].parent == tmp_path / "s" and seen[0].name.startswith("v2xsim_trips_")
    assert not seen[0].exists()


def test_a_relative_scratch_folder_works(small_config, tmp_path, monkeypatch):
    """`generate --out data/demo/v2xsim` names a relative scratch folder; randomTrips runs
    inside its own folder, so a relative path there named a folder that was not there
    (FileNotFoundError for trips.xml: `make demo` failed)."""
    from sim.scratch import scratch_root, scratch_under
    from sim.traffic import TrafficSim

    town = build_town(small_config.town, small_config.seed)
    monkeypatch.chdir(tmp_path)
    with scratch_under(Path("out") / "scratch") as folder:
        assert folder == tmp_path / "out" / "scratch" and scratch_root() == folder
        inputs = scene_inputs(town, small_config, np.random.default_rng(3))  # randomTrips
        with TrafficSim(inputs, town.net_path) as sim:
            sim.step(1)
            assert [p.parent for p in folder.iterdir()] == [folder]
    assert list(folder.iterdir()) == []
