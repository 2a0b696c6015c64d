"""Agent choice over a whole scene: agents stay near the junction and near each other."""

import json

import numpy as np
import pytest

from sim.config import SceneConfig, SimConfig, TownConfig, TrafficConfig
from sim.scenario import Scenario

#: 60 key frames (11.8 s): long enough that vehicles chosen at the first key frame alone
#: drive 67-122 m from the junction (measured with the old rule), short enough to be fast
LONG = SimConfig(
    town=TownConfig(blocks_x=3, blocks_y=3),
    traffic=TrafficConfig(vehicles=60, warmup_s=2.0, warmup_jitter_s=2.0),
    scene=SceneConfig(frames=60, agents_min=2, agents_max=4),
    seed=7,
)


def _agent_tracks(scenario: Scenario) -> np.ndarray:
    """(T, A, 2) agent box centres over the scene."""
    ids = scenario.info.agent_vehicle_ids
    return np.stack(
        [
            state.center_xy_m[[state.vehicle_ids.index(v) for v in ids]]
            for state in scenario.traffic_states()
        ]
    )


@pytest.mark.parametrize("scene_index", [0, 1, 2])
def test_agents_stay_near_the_junction_and_each_other(scene_index):
    scenario = Scenario(LONG, scene_index)
    info = scenario.info
    assert json.loads(info.provenance["seed.json"])["agent_rule"] == "radius"
    assert 2 <= len(info.agent_vehicle_ids) <= 4
    track = _agent_tracks(scenario)
    assert track.shape == (60, len(info.agent_vehicle_ids), 2)
    to_junction = np.linalg.norm(track - info.junction_xy_m, axis=-1)
    assert to_junction.max() <= LONG.scene.agent_radius_m
    pairwise = np.linalg.norm(track[:, :, None] - track[:, None], axis=-1)
    assert pairwise.max() <= 2 * LONG.scene.agent_radius_m


def test_agents_are_the_vehicles_closest_to_the_junction():
    """Every vehicle left out that stays within the radius is either farther from the junction
    on average than every chosen non-moving agent, or starts on an approach an agent covers."""
    from sim.scenario import MOVER_MIN_TRAVEL_M

    scenario = Scenario(LONG, 0)
    info = scenario.info
    states = scenario.traffic_states()
    present = sorted(set.intersection(*(set(s.vehicle_ids) for s in states)))
    track = np.stack([s.center_xy_m[[s.vehicle_ids.index(v) for v in present]] for s in states])
    dist = np.linalg.norm(track - info.junction_xy_m, axis=-1)
    travel = np.linalg.norm(np.diff(track, axis=0), axis=-1).sum(0)
    mean, ok = dist.mean(0), dist.max(0) <= LONG.scene.agent_radius_m
    agents = [present.index(v) for v in info.agent_vehicle_ids]
    assert ok[agents].all()
    mover = max(range(len(present)), key=lambda i: (ok[i] * travel[i], -mean[i]))
    if travel[mover] >= MOVER_MIN_TRAVEL_M:
        assert mover in agents
    edge = [states[0].edge_ids[states[0].vehicle_ids.index(v)] for v in present]
    covered = {edge[i] for i in agents}
    worst = max(mean[i] for i in agents if i != mover)
    for i in np.flatnonzero(ok):
        if i not in agents and mean[i] < worst:
            assert edge[i] in covered


def test_agent_choice_is_deterministic():
    a, b = Scenario(LONG, 1), Scenario(LONG, 1)
    assert a.info.agent_vehicle_ids == b.info.agent_vehicle_ids
    np.testing.assert_array_equal(_agent_tracks(a), _agent_tracks(b))


def test_too_few_vehicles_staying_is_a_clear_error():
    cfg = SimConfig(
        town=TownConfig(blocks_x=3, blocks_y=3),
        traffic=TrafficConfig(vehicles=1, warmup_s=1.0, warmup_jitter_s=0.0),
        scene=SceneConfig(frames=2),
        seed=7,
    )
    with pytest.raises(RuntimeError, match="^scene 0: only 1 vehicles stay in the network"):
        _ = Scenario(cfg, 0).info
