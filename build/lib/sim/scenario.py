"""One scene: its own SUMO run, a junction, 2-5 agents, and their LiDAR sweeps per key frame.

A scene is deterministic in (config, scene_index), whatever process runs it and in whatever
order: every random draw comes from `numpy.random.SeedSequence((config.seed, scene_index))`
(routes, SUMO's seed, traffic-light offsets, agent choice, LiDAR noise) and the town from
`config.seed`. The traffic of the whole scene is simulated first (SUMO only, cheap), so agents
are chosen on their whole tracks: vehicles in the network for every key frame that stay within
`agent_radius_m` of the junction throughout; the LiDAR then runs over the recorded states.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from sim.allocator import retain_freed_memory
from sim.config import SimConfig
from sim.geometry import rotation_z, se3_from_yaw
from sim.lidar import LidarCaster, Obstacles
from sim.records import AgentScan, KeyFrame, SceneInfo, VehicleState
from sim.town import Town, TownMap, build_town
from sim.traffic import (
    NET_FILE,
    ROUTE_FILE,
    SUMOCFG_FILE,
    TLS_FILE,
    SumoInputs,
    TrafficSim,
    TrafficState,
    scene_inputs,
)
from sim.vehicles import vtypes_xml

_CASTERS: dict[tuple, LidarCaster] = {}

#: an agent candidate that drives at least this far during the scene counts as moving; the
#: farthest-moving candidate is taken first, so most scenes have one agent in motion
MOVER_MIN_TRAVEL_M = 10.0


def _caster(town: Town, config: SimConfig) -> LidarCaster:
    """The static-world caster of a town, built once per process (which then keeps its freed
    memory for the next sweep: `sim.allocator`)."""
    key = (town.config, town.seed, config.lidar)
    if key not in _CASTERS:
        retain_freed_memory()
        if len(_CASTERS) >= 2:
            _CASTERS.clear()
        _CASTERS[key] = LidarCaster(config.lidar, town.world_vertices, town.world_faces)
    return _CASTERS[key]


def town_map(config: SimConfig, cache_dir: Path | None = None) -> TownMap:
    """Raster map of the town `config` describes (the same for every scene)."""
    return build_town(config.town, config.seed, cache_dir).town_map()


class Scenario:
    """Scene `scene_index` of the dataset `config` describes.

    `info` runs the scene's traffic (SUMO) on first use and chooses the junction and agents;
    `frames()` yields `config.scene.frames` key frames with every agent's LiDAR sweep.
    """

    def __init__(self, config: SimConfig, scene_index: int, cache_dir: Path | None = None):
        if not isinstance(scene_index, int) or isinstance(scene_index, bool) or scene_index < 0:
            raise ValueError(f"scene_index must be an integer >= 0, got {scene_index!r}")
        self.config = config
        self.scene_index = scene_index
        self.town = build_town(config.town, config.seed, cache_dir)
        traffic_seq, choice_seq, lidar_seq = np.random.SeedSequence(
            [config.seed, scene_index, 0x5CE4E]
        ).spawn(3)
        self._choice_rng = np.random.default_rng(choice_seq)
        self._lidar_seq = lidar_seq
        self.inputs: SumoInputs = scene_inputs(
            self.town, config, np.random.default_rng(traffic_seq)
        )
        self._states: list[TrafficState] | None = None
        self._info: SceneInfo | None = None

    # -- traffic and agent choice ---------------------------------------------------------
    def _simulate(self) -> list[TrafficState]:
        """Every key frame's traffic state (SUMO run: warm-up, then the scene)."""
        if self._states is None:
            scene = self.config.scene
            states = []
            with TrafficSim(self.inputs, self.town.net_path) as sim:
                sim.step(self.inputs.warmup_steps)
                for frame in range(scene.frames):
                    if frame:
                        sim.step(scene.steps_per_keyframe)
                    states.append(sim.state())
            self._states = states
        return self._states

    def traffic_states(self) -> list[TrafficState]:
        """The recorded traffic at every key frame (SUMO only, no LiDAR; run once, cached)."""
        return self._simulate()

    def _junction_order(self) -> np.ndarray:
        """Junction indices to try, starting at this scene's place in a seeded permutation."""
        count = len(self.town.junction_ids)
        perm = np.random.default_rng(np.random.SeedSequence([self.config.seed, 0x10C])).permutation(
            count
        )
        return np.roll(perm, -(self.scene_index % count))

    def _choose(self, states: list[TrafficState]) -> tuple[int, tuple[str, ...], str]:
        """(junction index, agent vehicle ids, rule used): vehicles that spend the whole scene
        near the junction (docs/sim.md, "Agents").

        Candidates are vehicles present at every key frame. Each gets its distance to the
        junction at every key frame; its score is the largest of these (how far it strays). The
        first junction of the scene's seeded order with >= agents_min candidates whose score is
        <= agent_radius_m wins (rule "radius"); if none has, the first junction with enough
        candidates takes the best ones anyway ("closest"). Order of preference: the candidate
        that drives farthest (if >= MOVER_MIN_TRAVEL_M: a vehicle crossing the junction), then
        by mean distance to the junction, one per approach road first, then the rest.
        """
        scene = self.config.scene
        first = states[0]
        present = set(first.vehicle_ids)
        for state in states[1:]:
            present &= set(state.vehicle_ids)
        ids = tuple(sorted(present))
        if len(ids) < scene.agents_min:
            raise RuntimeError(
                f"scene {self.scene_index}: only {len(ids)} vehicles stay in the network for the "
                f"whole scene, {scene.agents_min} agents needed; add traffic vehicles"
            )
        # (T, C, 2) candidate positions over the scene
        track = np.stack(
            [
                state.center_xy_m[np.searchsorted(np.array(state.vehicle_ids), ids)]
                for state in states
            ]
        )
        travel_m = np.linalg.norm(np.diff(track, axis=0), axis=-1).sum(0)  # (C,)
        start_edge = [first.edge_ids[first.vehicle_ids.index(v)] for v in ids]
        wanted = int(self._choice_rng.integers(scene.agents_min, scene.agents_max + 1))
        order = self._junction_order()
        for rule in ("radius", "closest"):
            for j in order:
                dist = np.linalg.norm(track - self.town.junction_xy_m[j], axis=-1)  # (T, C)
                score = dist.max(0)
                ok = score <= scene.agent_radius_m if rule == "radius" else np.isfinite(score)
                if ok.sum() < scene.agents_min:
                    continue
                cand = np.flatnonzero(ok)
                cand = cand[np.lexsort((score[cand], dist.mean(0)[cand]))]
                mover = int(np.argmax(travel_m[cand]))  # first on ties: the closest
                if travel_m[cand[mover]] >= MOVER_MIN_TRAVEL_M:
                    cand = np.concatenate([cand[mover : mover + 1], np.delete(cand, mover)])
                seen: set[str] = set()
                first_pick, rest = [], []
                for i in cand:
                    (rest if start_edge[i] in seen else first_pick).append(int(i))
                    seen.add(start_edge[i])
                chosen = (first_pick + rest)[: min(wanted, len(cand))]
                return int(j), tuple(sorted(ids[i] for i in chosen)), rule
        raise AssertionError("unreachable: the 'closest' rule accepts every candidate")

    @property
    def info(self) -> SceneInfo:
        """The scene's metadata and provenance (runs the traffic on first use)."""
        if self._info is None:
            states = self._simulate()
            junction, agents, rule = self._choose(states)
            seed_record = {
                "config_seed": self.config.seed,
                "scene_index": self.scene_index,
                "seed_sequence_entropy": [self.config.seed, self.scene_index, 0x5CE4E],
                "sumo_seed": self.inputs.seed,
                "tls_offsets_s": dict(self.inputs.tls_offsets),
                "warmup_steps": self.inputs.warmup_steps,
                "junction_id": self.town.junction_ids[junction],
                "agent_vehicle_ids": list(agents),
                "agent_rule": rule,
            }
            self._info = SceneInfo(
                scene_index=self.scene_index,
                name=f"scene_{self.scene_index:04d}",
                junction_id=self.town.junction_ids[junction],
                junction_xy_m=self.town.junction_xy_m[junction].copy(),
                agent_vehicle_ids=agents,
                start_time_us=int(round(states[0].time_s * 1e6)),
                provenance={
                    NET_FILE: self.inputs.net_xml,
                    ROUTE_FILE: self.inputs.routes_xml,
                    TLS_FILE: self.inputs.tls_xml,
                    SUMOCFG_FILE: self.inputs.sumocfg_xml,
                    "vtypes.xml": "<additional>\n" + vtypes_xml() + "\n</additional>\n",
                    "sim_config.json": self.config.to_json(),
                    "seed.json": json.dumps(seed_record, indent=1, sort_keys=True),
                },
            )
        return self._info

    # -- key frames ---------------------------------------------------------------------------
    def frames(self) -> Iterator[KeyFrame]:
        """`config.scene.frames` key frames, 0.2 s apart, each with every agent's sweep."""
        info = self.info
        states = self._simulate()
        caster = _caster(self.town, self.config)
        lidar_rng = np.random.default_rng(self._lidar_seq)
        clearance = self.config.lidar.mount_clearance_m
        for frame_index, state in enumerate(states):
            yield key_frame_from_state(
                frame_index, state, info.agent_vehicle_ids, caster, clearance, lidar_rng
            )


def key_frame_from_state(
    frame_index: int,
    state: TrafficState,
    agent_ids: tuple[str, ...],
    caster: LidarCaster,
    clearance_m: float,
    rng: np.random.Generator,
) -> KeyFrame:
    """One key frame from a traffic state: every vehicle's box, every agent's sweep.

    Agent k = position k in `agent_ids` (1-based); each agent casts against the static world and
    every other vehicle (never itself) from its roof, `clearance_m` above its height.
    """
    n = len(state.vehicle_ids)
    velocity = state.speed_mps[:, None] * np.stack(
        [np.cos(state.yaw_rad), np.sin(state.yaw_rad)], 1
    )
    centre = np.column_stack([state.center_xy_m, state.size_wlh_m[:, 2] / 2.0])
    size = state.size_wlh_m.copy()
    yaw, speed = state.yaw_rad.tolist(), state.speed_mps.tolist()
    vehicles = (
        tuple(  # rows are views of this frame's own arrays (cheap; never shared across frames)
            VehicleState(
                vehicle_id=state.vehicle_ids[i],
                model=state.models[i],
                center_global_m=centre[i],
                size_wlh_m=size[i],
                yaw_rad=yaw[i],
                speed_mps=speed[i],
                velocity_global_mps=velocity[i],
            )
            for i in range(n)
        )
    )
    everyone = Obstacles.from_boxes(
        state.center_xy_m, state.yaw_rad, state.size_wlh_m, np.arange(n)
    )
    index = {vid: i for i, vid in enumerate(state.vehicle_ids)}
    missing = [vid for vid in agent_ids if vid not in index]
    if missing:
        raise RuntimeError(f"agent {missing[0]} left the network at key frame {frame_index}")
    own = np.array([index[vid] for vid in agent_ids], dtype=np.int64)
    yaws = state.yaw_rad[own].astype(float).tolist()
    mounts = (state.size_wlh_m[own, 2].astype(float) + clearance_m).tolist()
    origins = np.column_stack([state.center_xy_m[own], mounts])
    rotations = np.stack([rotation_z(y) for y in yaws])
    # all agents in one pass; each never hits its own vehicle
    sweeps = caster.cast_batch(origins, rotations, everyone, own, rng)
    scans = []
    for k, (vid, i, yaw, mount_m, sweep) in enumerate(
        zip(agent_ids, own, yaws, mounts, sweeps, strict=True), start=1
    ):
        scans.append(
            AgentScan(
                agent_index=k,
                vehicle_id=vid,
                global_SE3_ego=se3_from_yaw(yaw, np.array([*state.center_xy_m[i], 0.0])),
                ego_SE3_lidar=se3_from_yaw(0.0, np.array([0.0, 0.0, mount_m])),
                points_lidar=sweep.points,
                hit_ids=sweep.hit_ids,
            )
        )
    return KeyFrame(
        frame_index=frame_index,
        timestamp_us=int(round(state.time_s * 1e6)),
        vehicles=vehicles,
        agents=tuple(scans),
    )
