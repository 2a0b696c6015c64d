"""SUMO traffic for one scene: seeded routes, the SUMO inputs, and libsumo stepping.

Routes come from SUMO's randomTrips.py (`TrafficConfig.route_source` "randomtrips", the
default): seeded trips routed by duarouter; `vehicles` of them depart at t = 0 at random free
positions and more depart later as the first ones are expected to finish, so the count stays
near `vehicles`. The alternative "random-walk" source draws seeded walks over the grid's
driving graph (straight on, left or right, never a U-turn), long enough that nobody leaves.
Traffic-light programs get random offsets (an additional file) so that junctions are not in
lock step. libsumo allows one simulation per process: `TrafficSim` is a context manager that
always closes it.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree
from xml.sax.saxutils import quoteattr

import numpy as np

from sim.config import SimConfig
from sim.processes import run_tied
from sim.scratch import scratch_directory
from sim.town import Town, sumo_home
from sim.vehicles import CAR_MODELS, sumo_to_box, vtypes_xml


@dataclass(frozen=True)
class SumoInputs:
    """The text of every SUMO input of one scene's run (kept in the dataset for replay)."""

    net_xml: str
    routes_xml: str  #: vTypes + vehicles with their routes
    sumocfg_xml: str
    seed: int  #: SUMO's --seed
    warmup_steps: int  #: SUMO steps before the scene's first key frame
    tls_xml: str  #: additional file: every traffic light's program with a seeded offset
    tls_offsets: tuple[tuple[str, float], ...]  #: (tls id, offset s) as in tls_xml


@dataclass(frozen=True)
class TrafficState:
    """Every vehicle in the network at one instant (rows sorted by vehicle id)."""

    time_s: float
    vehicle_ids: tuple[str, ...]
    models: tuple[str, ...]
    center_xy_m: np.ndarray  #: (N, 2) box centres (global)
    yaw_rad: np.ndarray  #: (N,) CCW from +x
    size_wlh_m: np.ndarray  #: (N, 3) width, length, height
    speed_mps: np.ndarray  #: (N,)
    edge_ids: tuple[str, ...]  #: the edge (or internal junction lane) each vehicle is on


def model_probabilities(config: SimConfig) -> np.ndarray:
    """(21,) normalised model mixture (uniform when not configured)."""
    probs = config.traffic.model_probabilities
    p = np.ones(len(CAR_MODELS)) if probs is None else np.asarray(probs, float)
    return p / p.sum()


def random_routes(town: Town, config: SimConfig, rng: np.random.Generator) -> str:
    """`<routes>` XML text: the 21 vTypes and `config.traffic.vehicles` seeded random walks."""
    graph = town.graph
    horizon_s = _horizon_s(config)
    min_length_m = (
        config.traffic.route_margin * town.config.speed_limit_mps * horizon_s
        + 2 * town.config.block_length_m
    )
    probs = model_probabilities(config)
    lengths = graph.lengths_m
    start_p = lengths / lengths.sum()
    n = config.traffic.vehicles
    models = rng.choice(len(CAR_MODELS), size=n, p=probs)
    starts = rng.choice(len(lengths), size=n, p=start_p)
    lines = ['<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">', vtypes_xml()]
    width = max(4, len(str(n - 1)))
    for i in range(n):
        edge = int(starts[i])
        route = [edge]
        total = 0.0
        while total < min_length_m:
            options = graph.successors[edge]
            if not options:
                break
            edge = int(options[rng.integers(len(options))])
            route.append(edge)
            total += lengths[edge]
        ids = " ".join(graph.edge_ids[e] for e in route)
        lines.append(
            f'    <vehicle id="veh{i:0{width}d}" type={quoteattr(CAR_MODELS[models[i]].name)} '
            f'depart="0.00" departLane="random" departPos="random_free" departSpeed="max">'
            f'<route edges="{ids}"/></vehicle>'
        )
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def _horizon_s(config: SimConfig) -> float:
    """Longest time from t = 0 to a scene's last key frame (+1 s)."""
    traffic = config.traffic
    return traffic.warmup_s + traffic.warmup_jitter_s + config.scene.duration_s + 1.0


def run_random_trips(
    net_path: Path, trips: int, seed: int, min_distance_m: float, fringe_factor: float
) -> list[tuple[str, ...]]:
    """`trips` randomTrips.py trips (seeded), routed by duarouter: each route's edge ids.

    Runs the eclipse-sumo package's tools/randomTrips.py with this Python as a child process
    (`run_tied`: killed with this one):
    `--seed`, one trip a second (`--period 1`, departure times are reassigned by the caller),
    start/end edges weighted by length (`-l`) and by `fringe_factor` on fringe edges,
    `--min-distance`, `--validate` and `-r` (duarouter shortest paths). Invalid trips are
    dropped, so fewer routes may come back. The same arguments give the same routes.
    """
    home = sumo_home()
    script = home / "tools" / "randomTrips.py"
    with scratch_directory("v2xsim_trips_") as tmp:
        folder = Path(tmp)
        args = [
            sys.executable, str(script),
            "--net-file", str(net_path),
            "--output-trip-file", str(folder / "trips.xml"),
            "--route-file", str(folder / "routes.rou.xml"),
            "--seed", str(seed),
            "--begin", "0", "--end", str(trips), "--period", "1",
            "--length",
            "--fringe-factor", f"{fringe_factor:g}",
            "--min-distance", f"{min_distance_m:.3f}",
            "--validate",
        ]  # fmt: skip
        result = run_tied(
            args,
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=300,
            env=dict(os.environ, SUMO_HOME=str(home)),
        )
        routes_path = folder / "routes.rou.xml"
        if result.returncode != 0 or not routes_path.exists():
            tail = (result.stderr or result.stdout).strip()[-500:]
            raise RuntimeError(f"randomTrips.py failed (exit {result.returncode}): {tail}")
        root = ElementTree.parse(routes_path).getroot()
    routes = []
    for vehicle in root.iter("vehicle"):
        route = vehicle.find("route")
        if route is not None and route.get("edges"):
            routes.append(tuple(route.get("edges", "").split()))
    return routes


def random_trip_routes(town: Town, config: SimConfig, rng: np.random.Generator) -> str:
    """`<routes>` XML text: the 21 vTypes and randomTrips routes for `config.traffic.vehicles`.

    The first `vehicles` routes depart at t = 0 at random free positions (a full town at
    once, as with the random walks). Each of them is expected to finish its trip after its
    route length (less half its first edge) / (`trip_speed_fraction` x speed limit); at each
    such time before the scene's end one more randomTrips route departs at the start of its
    first edge, so the count stays near `vehicles` (docs/sim.md gives the measured counts).
    """
    traffic = config.traffic
    n = traffic.vehicles
    grid_diagonal_m = town.config.block_length_m * math.hypot(
        town.config.blocks_x - 1, town.config.blocks_y - 1
    )
    min_distance_m = min(traffic.trip_min_distance_m, 0.5 * grid_diagonal_m)
    seed = int(rng.integers(0, 2**31 - 1))
    routes = run_random_trips(town.net_path, 2 * n, seed, min_distance_m, traffic.fringe_factor)
    if not routes:
        raise RuntimeError(f"randomTrips.py gave no valid trip on {town.net_path.name}")
    initial, spare = routes[:n], routes[n:]
    length_of = dict(zip(town.graph.edge_ids, town.graph.lengths_m.tolist(), strict=True))
    speed_mps = traffic.trip_speed_fraction * town.config.speed_limit_mps
    finish_s = np.sort(
        [
            (sum(length_of.get(e, 0.0) for e in r) - 0.5 * length_of.get(r[0], 0.0)) / speed_mps
            for r in initial
        ]
    )
    replace_s = finish_s[finish_s < _horizon_s(config)][: len(spare)]
    departs = [(0.0, r, "random_free") for r in initial]
    departs += [(float(t), r, "base") for t, r in zip(replace_s, spare, strict=False)]
    models = rng.choice(len(CAR_MODELS), size=len(departs), p=model_probabilities(config))
    lines = ['<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">', vtypes_xml()]
    width = max(4, len(str(len(departs) - 1)))
    for i, (depart_s, route, pos) in enumerate(departs):
        lines.append(
            f'    <vehicle id="veh{i:0{width}d}" type={quoteattr(CAR_MODELS[models[i]].name)} '
            f'depart="{depart_s:.2f}" departLane="random" departPos="{pos}" departSpeed="max">'
            f'<route edges="{" ".join(route)}"/></vehicle>'
        )
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


#: File names of a scene's SUMO inputs (relative to the .sumocfg).
NET_FILE, ROUTE_FILE, TLS_FILE, SUMOCFG_FILE = (
    "net.net.xml",
    "routes.rou.xml",
    "tls.add.xml",
    "scene.sumocfg",
)


def sumocfg_xml(config: SimConfig, seed: int) -> str:
    """A .sumocfg for the scene's run (relative file names; SUMO step = scene.step_s)."""
    return f"""<configuration>
    <input>
        <net-file value="{NET_FILE}"/>
        <route-files value="{ROUTE_FILE}"/>
        <additional-files value="{TLS_FILE}"/>
    </input>
    <time>
        <begin value="0"/>
        <step-length value="{config.scene.step_s}"/>
    </time>
    <processing>
        <time-to-teleport value="-1"/>
        <collision.action value="warn"/>
        <default.speeddev value="0.1"/>
    </processing>
    <random_number>
        <seed value="{seed}"/>
    </random_number>
    <report>
        <no-step-log value="true"/>
        <no-warnings value="true"/>
        <verbose value="false"/>
    </report>
</configuration>
"""


def scene_inputs(town: Town, config: SimConfig, rng: np.random.Generator) -> SumoInputs:
    """Everything SUMO needs for one scene's run, drawn from `rng`."""
    if config.traffic.route_source == "random-walk":
        routes = random_routes(town, config, rng)
    else:
        routes = random_trip_routes(town, config, rng)
    seed = int(rng.integers(0, 2**31 - 1))
    tls_xml, offsets = offset_traffic_lights(town.net_xml, rng)
    step_s = config.scene.step_s
    jitter_steps = int(math.floor(config.traffic.warmup_jitter_s / step_s + 1e-9))
    warmup = int(math.ceil(config.traffic.warmup_s / step_s - 1e-9)) + int(
        rng.integers(0, jitter_steps + 1)
    )
    cfg = sumocfg_xml(config, seed)
    return SumoInputs(town.net_xml, routes, cfg, seed, warmup, tls_xml, offsets)


def offset_traffic_lights(
    net_xml: str, rng: np.random.Generator
) -> tuple[str, tuple[tuple[str, float], ...]]:
    """An additional file re-declaring every `<tlLogic>` of the net with a random offset.

    All grid junctions share one program, so without offsets they switch in lock step. The
    copies use programID "v2xsim"; SUMO runs the program loaded last, so the plain `sumo -c`
    replay of a scene's files sees the same lights.
    """
    root = ElementTree.fromstring(net_xml)
    lines = ["<additional>"]
    offsets = []
    for logic in root.iter("tlLogic"):
        cycle_s = sum(float(p.get("duration", "0")) for p in logic.iter("phase"))
        offset_s = round(float(rng.uniform(0.0, cycle_s)), 2)
        copy = ElementTree.Element("tlLogic", dict(logic.attrib))
        copy.set("programID", "v2xsim")
        copy.set("offset", f"{offset_s:.2f}")
        for phase in logic.iter("phase"):
            ElementTree.SubElement(copy, "phase", dict(phase.attrib))
        lines.append("    " + ElementTree.tostring(copy, encoding="unicode"))
        offsets.append((logic.get("id", ""), offset_s))
    lines.append("</additional>")
    return "\n".join(lines) + "\n", tuple(offsets)


def write_inputs(inputs: SumoInputs, folder: Path, net_path: Path | None = None) -> Path:
    """Write a scene's SUMO inputs into `folder` (the net as a link to `net_path` if given);
    returns the .sumocfg path: `sumo -c <it>` replays the scene's traffic."""
    folder.mkdir(parents=True, exist_ok=True)
    if net_path is not None:
        os.symlink(net_path, folder / NET_FILE)
    else:
        (folder / NET_FILE).write_text(inputs.net_xml)
    (folder / ROUTE_FILE).write_text(inputs.routes_xml)
    (folder / TLS_FILE).write_text(inputs.tls_xml)
    (folder / SUMOCFG_FILE).write_text(inputs.sumocfg_xml)
    return folder / SUMOCFG_FILE


_ACTIVE: list[TrafficSim] = []


class TrafficSim:
    """A running libsumo simulation of one scene (one per process); use as a context manager."""

    def __init__(self, inputs: SumoInputs, net_path: Path) -> None:
        self.inputs = inputs
        self._net_path = net_path
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._sizes: dict[str, np.ndarray] = {
            m.name: np.array([m.width_m, m.length_m, m.height_m]) for m in CAR_MODELS
        }
        self.step_s = 0.0

    def __enter__(self) -> TrafficSim:
        import libsumo

        if _ACTIVE:
            raise RuntimeError("a libsumo simulation is already running in this process")
        os.environ.setdefault("SUMO_HOME", str(sumo_home()))
        self._tmp = scratch_directory("v2xsim_sumo_")
        folder = Path(self._tmp.name)
        write_inputs(self.inputs, folder, self._net_path)
        libsumo.start(["sumo", "-c", str(folder / SUMOCFG_FILE)])
        _ACTIVE.append(self)
        self.step_s = libsumo.simulation.getDeltaT()
        return self

    def __exit__(self, *exc: object) -> None:
        import libsumo

        try:
            if self in _ACTIVE:
                libsumo.close()
        finally:
            if self in _ACTIVE:
                _ACTIVE.remove(self)
            if self._tmp is not None:
                self._tmp.cleanup()
                self._tmp = None

    def step(self, count: int = 1) -> None:
        """Advance `count` SUMO steps."""
        import libsumo

        for _ in range(count):
            libsumo.simulationStep()

    @property
    def time_s(self) -> float:
        import libsumo

        return float(libsumo.simulation.getTime())

    def state(self) -> TrafficState:
        """Every vehicle now, converted to box centre + yaw (docs/sim.md, "Traffic")."""
        import libsumo

        v = libsumo.vehicle
        ids = tuple(sorted(v.getIDList()))
        n = len(ids)
        front = np.empty((n, 2))
        angle = np.empty(n)
        speed = np.empty(n)
        models = []
        edges = []
        for i, vid in enumerate(ids):
            front[i] = v.getPosition(vid)
            angle[i] = v.getAngle(vid)
            speed[i] = v.getSpeed(vid)
            models.append(v.getTypeID(vid))
            edges.append(v.getRoadID(vid))
        size = np.stack([self._sizes[m] for m in models]) if n else np.zeros((0, 3))
        centre, yaw = sumo_to_box(front, angle, size[:, 1])
        return TrafficState(self.time_s, ids, tuple(models), centre, yaw, size, speed, tuple(edges))
