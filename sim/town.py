"""The `grid` town: a SUMO network from netgenerate and the static world built around it.

The network (roads, lanes, traffic-light junctions) comes from `netgenerate`; road, sidewalk,
curb and block polygons are derived from it with sumolib + shapely; buildings fill every block
(varied lots, heights and gaps, set back behind the sidewalks) so junction corners occlude.
Everything is one static triangle mesh (global frame: SUMO metres, x east, y north, z up; the
road surface is z = 0) plus a raster map for the dataset's map table.

Generated networks are cached on disk per option hash (atomic writes, safe across processes);
built towns are cached per process.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, box

from sim.config import TownConfig
from sim.processes import run_tied

#: TownMap class values.
MAP_CLASSES: tuple[str, ...] = ("ground", "road", "sidewalk", "building")
MAP_GROUND, MAP_ROAD, MAP_SIDEWALK, MAP_BUILDING = range(4)

#: How far the ground plane reaches past the built-up area (the LiDAR's range and then some).
_GROUND_MARGIN_M = 200.0


def sumo_home() -> Path:
    """The SUMO installation of the `eclipse-sumo` package (bin/ and tools/ inside)."""
    import sumo

    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> Path:
    """Path of a SUMO executable (e.g. "netgenerate") from the eclipse-sumo package."""
    path = sumo_home() / "bin" / name
    if not path.exists():
        raise FileNotFoundError(f"SUMO binary {name!r} not found at {path}; install eclipse-sumo")
    return path


def default_cache_dir() -> Path:
    """$V2XSIM_CACHE_DIR, else ~/.cache/v2xsim: where generated networks are kept."""
    env = os.environ.get("V2XSIM_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "v2xsim"


def netgenerate_args(config: TownConfig) -> list[str]:
    """netgenerate options (without the output file) of the grid network."""
    return [
        "--grid",
        "--grid.x-number", str(config.blocks_x),
        "--grid.y-number", str(config.blocks_y),
        "--grid.length", f"{config.block_length_m:.3f}",
        "--default.lanenumber", str(config.lanes_per_direction),
        "--default.lanewidth", f"{config.lane_width_m:.3f}",
        "--default.speed", f"{config.speed_limit_mps:.3f}",
        "--default-junction-type", "traffic_light",
        "--tls.default-type", "static",
        "--no-turnarounds", "true",
        # shift the grid so the built-up area (outer ring included) starts at (0, 0): nuScenes
        # map masks cannot show negative coordinates
        "--offset.x", f"{config.outer_margin_m:.3f}",
        "--offset.y", f"{config.outer_margin_m:.3f}",
        "--seed", "0",
    ]  # fmt: skip


def generate_network(config: TownConfig, cache_dir: Path | None = None) -> Path:
    """The .net.xml of the grid town, generated once per option set and cached on disk."""
    args = netgenerate_args(config)
    key = hashlib.sha256(" ".join([importlib.metadata.version("eclipse-sumo"), *args]).encode())
    key = key.hexdigest()
    path = (cache_dir or default_cache_dir()) / "networks" / f"grid_{key[:16]}.net.xml"
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        out = Path(tmp) / "net.net.xml"
        env = dict(os.environ, SUMO_HOME=str(sumo_home()))
        result = run_tied(
            [str(sumo_binary("netgenerate")), *args, "--output-file", str(out)],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        if result.returncode != 0 or not out.exists():
            raise RuntimeError(f"netgenerate failed: {result.stderr.strip()[-500:]}")
        # drop the header comment (generation time, temporary paths): same options, same bytes
        text = re.sub(r"<!-- generated on .*?-->\s*", "", out.read_text(), count=1, flags=re.S)
        out.write_text(text)
        os.replace(out, path)
    return path


@dataclass(frozen=True)
class TownMap:
    """Raster picture of the town, north up, for the dataset's map table.

    `classes[r, c]` (H, W) uint8 is one of MAP_CLASSES (0 ground, 1 road, 2 sidewalk,
    3 building). Pixel (r, c) covers global x in origin_x + [c, c + 1) * mpp and y in
    origin_y + [H - 1 - r, H - r) * mpp: `origin_xy_m` is the south-west (lower-left) corner.
    """

    classes: np.ndarray
    metres_per_pixel: float
    origin_xy_m: np.ndarray
    class_names: tuple[str, ...] = MAP_CLASSES

    def to_pixel(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 2) int64 (row, col) of (N, 2) global points (may fall outside the image)."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        col = np.floor((xy[:, 0] - self.origin_xy_m[0]) / self.metres_per_pixel)
        row = (
            self.classes.shape[0]
            - 1
            - np.floor((xy[:, 1] - self.origin_xy_m[1]) / self.metres_per_pixel)
        )
        return np.stack([row, col], axis=1).astype(np.int64)


@dataclass(frozen=True)
class Building:
    """One building: footprint (global xy polygon) and roof height above the road (m)."""

    footprint: Polygon
    height_m: float


@dataclass(frozen=True)
class EdgeGraph:
    """Driving graph for routes: edge ids, lengths and each edge's successors (no U-turns)."""

    edge_ids: tuple[str, ...]
    lengths_m: np.ndarray  #: (E,)
    successors: tuple[tuple[int, ...], ...]  #: indices into edge_ids


@dataclass(frozen=True)
class Town:
    """A built town: its SUMO network, polygons, buildings and static world mesh (global frame)."""

    config: TownConfig
    seed: int
    net_path: Path
    net_xml: str
    junction_ids: tuple[str, ...]
    junction_xy_m: np.ndarray  #: (J, 2)
    graph: EdgeGraph
    road_area: Polygon | MultiPolygon
    block_areas: tuple[Polygon, ...]  #: raised platforms between roads (sidewalk + lots)
    sidewalk_area: Polygon | MultiPolygon
    buildings: tuple[Building, ...]
    bounds_xy_m: np.ndarray  #: (4,) min x, min y, max x, max y of the built-up area
    world_vertices: np.ndarray  #: (V, 3) float32
    world_faces: np.ndarray  #: (F, 3) int32

    def town_map(self) -> TownMap:
        """Rasterise roads, sidewalks and buildings at `config.map_metres_per_pixel`."""
        return _rasterise(self)


def _polygons(geometry) -> list[Polygon]:
    if geometry.is_empty:
        return []
    if isinstance(geometry, Polygon):
        return [geometry]
    return [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def _extrude(polygon: Polygon, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and faces (F, 3) of a polygon's top cap at z1 and its walls z0..z1."""
    triangles = shapely.constrained_delaunay_triangles(polygon)
    tri_coords = [np.asarray(t.exterior.coords)[:3] for t in _polygons(triangles)]
    verts, faces = [], []
    count = 0
    if tri_coords:
        cap = np.stack(tri_coords)  # (T, 3, 2)
        cap3 = np.concatenate([cap, np.full(cap.shape[:2] + (1,), z1)], axis=2).reshape(-1, 3)
        verts.append(cap3)
        faces.append(np.arange(len(cap3)).reshape(-1, 3))
        count = len(cap3)
    for ring in [polygon.exterior, *polygon.interiors]:
        xy = np.asarray(ring.coords)[:, :2]
        a, b = xy[:-1], xy[1:]
        n = len(a)
        if n == 0 or z1 <= z0:
            continue
        quad = np.concatenate(
            [
                np.column_stack([a, np.full(n, z0)]),
                np.column_stack([b, np.full(n, z0)]),
                np.column_stack([b, np.full(n, z1)]),
                np.column_stack([a, np.full(n, z1)]),
            ]
        )  # (4n, 3): blocks of n
        idx = np.arange(n)
        f = np.concatenate(
            [
                np.column_stack([idx, idx + n, idx + 2 * n]),
                np.column_stack([idx, idx + 2 * n, idx + 3 * n]),
            ]
        )
        verts.append(quad)
        faces.append(f + count)
        count += len(quad)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    return np.concatenate(verts), np.concatenate(faces)


def _lots(zone: Polygon, config: TownConfig, rng: np.random.Generator) -> list[Building]:
    """Cut a block's building zone into lots of random frontage; build on most of them.

    Lots at the zone's corners (the junction corners) are always built on, so that every
    junction has occluding corners; other lots are built with `building_fill_probability`.
    """
    minx, miny, maxx, maxy = zone.bounds
    lot_lo, lot_hi = config.building_lot_range_m

    def cuts(lo: float, hi: float) -> np.ndarray:
        widths = []
        total = hi - lo
        while sum(widths) < total:
            widths.append(rng.uniform(lot_lo, lot_hi))
        edges = lo + np.concatenate([[0.0], np.cumsum(widths)])
        edges[-1] = hi
        if (
            len(edges) > 2 and edges[-1] - edges[-2] < lot_lo / 2
        ):  # merge a sliver into its neighbour
            edges = np.delete(edges, -2)
        return edges

    xs, ys = cuts(minx, maxx), cuts(miny, maxy)
    out = []
    h_lo, h_hi = config.building_height_range_m
    g_lo, g_hi = config.building_gap_range_m
    last_i, last_j = len(xs) - 2, len(ys) - 2
    for i in range(last_i + 1):
        for j in range(last_j + 1):
            corner = i in (0, last_i) and j in (0, last_j)
            fill = rng.random() < config.building_fill_probability
            half_gap = 0.5 * rng.uniform(g_lo, g_hi)
            height = rng.uniform(h_lo, h_hi)
            if not (fill or corner):
                continue
            # gaps only between neighbouring lots: fronts stay flush with the setback line
            cell = box(
                xs[i] + (half_gap if i > 0 else 0.0),
                ys[j] + (half_gap if j > 0 else 0.0),
                xs[i + 1] - (half_gap if i < last_i else 0.0),
                ys[j + 1] - (half_gap if j < last_j else 0.0),
            )
            for part in _polygons(cell.intersection(zone)):
                if part.area >= 20.0:
                    out.append(Building(shapely.set_precision(part, 0.01), float(height)))
    return out


def _pole_positions(road, config: TownConfig) -> np.ndarray:
    """(P, 2) lamp-pole positions every pole_spacing_m along the kerbs, 0.6 m onto the sidewalk."""
    kerb = road.buffer(0.6, join_style="mitre")
    out = []
    for poly in _polygons(kerb):
        for ring in [poly.exterior, *poly.interiors]:
            count = int(ring.length // config.pole_spacing_m)
            for d in np.arange(count) * config.pole_spacing_m:
                p = ring.interpolate(float(d))
                out.append((p.x, p.y))
    return np.array(out, float).reshape(-1, 2)


def _build(config: TownConfig, seed: int, cache_dir: Path | None) -> Town:
    import sumolib

    net_path = generate_network(config, cache_dir)
    net = sumolib.net.readNet(str(net_path))
    nodes = sorted(net.getNodes(), key=lambda n: n.getID())
    junction_ids = tuple(n.getID() for n in nodes)
    junction_xy = np.array([n.getCoord()[:2] for n in nodes], float)

    edges = sorted(net.getEdges(), key=lambda e: e.getID())
    index = {e.getID(): i for i, e in enumerate(edges)}
    successors = []
    for e in edges:
        back = (e.getToNode().getID(), e.getFromNode().getID())
        nxt = [
            index[o.getID()]
            for o in e.getOutgoing()
            if (o.getFromNode().getID(), o.getToNode().getID()) != back
        ]
        successors.append(tuple(sorted(nxt)))
    graph = EdgeGraph(
        tuple(e.getID() for e in edges), np.array([e.getLength() for e in edges]), tuple(successors)
    )

    lane_polys = [
        shapely.LineString(lane.getShape()).buffer(lane.getWidth() / 2.0, cap_style="flat")
        for e in edges
        for lane in e.getLanes()
    ]
    junction_polys = [Polygon(n.getShape()).buffer(0) for n in nodes if len(n.getShape()) >= 3]
    road = shapely.union_all([*lane_polys, *junction_polys]).buffer(0.05).buffer(-0.05)

    # Block rectangles between the grid's road lines, plus an outer ring of depth outer_margin_m.
    xs = np.unique(np.round(junction_xy[:, 0], 3))
    ys = np.unique(np.round(junction_xy[:, 1], 3))
    margin = config.outer_margin_m
    x_lines = np.concatenate([[xs[0] - margin], xs, [xs[-1] + margin]])
    y_lines = np.concatenate([[ys[0] - margin], ys, [ys[-1] + margin]])
    bounds = np.array([x_lines[0], y_lines[0], x_lines[-1], y_lines[-1]])
    road_clear = road.buffer(0.01)
    blocks: list[Polygon] = []
    for i in range(len(x_lines) - 1):
        for j in range(len(y_lines) - 1):
            cell = box(x_lines[i], y_lines[j], x_lines[i + 1], y_lines[j + 1])
            blocks.extend(p for p in _polygons(cell.difference(road_clear)) if p.area > 1.0)
    blocks_union = shapely.union_all(blocks)
    sidewalk = blocks_union.intersection(road.buffer(config.sidewalk_width_m))

    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x70E1]))
    buildings: list[Building] = []
    if config.buildings:
        front = config.sidewalk_width_m + config.setback_m
        with np.errstate(divide="ignore", invalid="ignore"):  # GEOS on collinear points
            near = road.buffer(front + config.building_depth_m, join_style="mitre")
            far = road.buffer(front, join_style="mitre")
        for block in blocks:
            zone = block.difference(far).intersection(near)
            for part in _polygons(zone):
                if part.area > 20.0:
                    buildings.extend(_lots(part, config, rng))

    verts, faces = [], []
    count = 0

    def add(v: np.ndarray, f: np.ndarray) -> None:
        nonlocal count
        if len(f):
            verts.append(v)
            faces.append(f + count)
            count += len(v)

    g = _GROUND_MARGIN_M
    gx0, gy0, gx1, gy1 = bounds[0] - g, bounds[1] - g, bounds[2] + g, bounds[3] + g
    add(
        np.array([[gx0, gy0, 0.0], [gx1, gy0, 0.0], [gx1, gy1, 0.0], [gx0, gy1, 0.0]]),
        np.array([[0, 1, 2], [0, 2, 3]]),
    )
    for block in blocks:  # raised platforms: their walls are the curbs, their tops the sidewalks
        add(*_extrude(block, 0.0, config.curb_height_m))
    for b in buildings:
        add(*_extrude(b.footprint, config.curb_height_m, b.height_m))
    poles = _pole_positions(road, config) if config.street_poles else np.zeros((0, 2))
    for xy in poles:
        add(*_extrude(box(*(xy - 0.12), *(xy + 0.12)), config.curb_height_m, config.pole_height_m))

    return Town(
        config=config,
        seed=seed,
        net_path=net_path,
        net_xml=net_path.read_text(),
        junction_ids=junction_ids,
        junction_xy_m=junction_xy,
        graph=graph,
        road_area=road,
        block_areas=tuple(blocks),
        sidewalk_area=sidewalk,
        buildings=tuple(buildings),
        bounds_xy_m=bounds,
        world_vertices=np.concatenate(verts).astype(np.float32),
        world_faces=np.concatenate(faces).astype(np.int32),
    )


@functools.lru_cache(maxsize=4)
def _cached_build(config: TownConfig, seed: int, cache_dir: str | None) -> Town:
    return _build(config, seed, Path(cache_dir) if cache_dir else None)


def build_town(config: TownConfig, seed: int = 0, cache_dir: Path | None = None) -> Town:
    """The town for `config`; buildings are drawn from `seed`. Cached per process, per network
    folder: the default one is resolved now, so a changed $V2XSIM_CACHE_DIR is honoured."""
    return _cached_build(config, int(seed), str(cache_dir or default_cache_dir()))


def _rasterise(town: Town) -> TownMap:
    from PIL import Image, ImageDraw

    mpp = town.config.map_metres_per_pixel
    x0, y0, x1, y1 = town.bounds_xy_m
    width = int(np.ceil((x1 - x0) / mpp))
    height = int(np.ceil((y1 - y0) / mpp))
    classes = np.full((height, width), MAP_GROUND, np.uint8)

    def to_px(coords) -> list[tuple[float, float]]:
        xy = np.asarray(coords)[:, :2]
        cols = (xy[:, 0] - x0) / mpp
        rows = height - (xy[:, 1] - y0) / mpp
        return list(zip(cols.tolist(), rows.tolist(), strict=True))

    def fill(geometries, value: int) -> None:
        # each class on its own layer, so that a polygon's holes never erase an earlier class
        # (and a polygon with holes on a layer of its own, so its holes erase only itself)
        layer = Image.new("1", (width, height), 0)
        draw = ImageDraw.Draw(layer)
        mask = np.zeros((height, width), bool)
        for geometry in geometries:
            for poly in _polygons(geometry):
                if not poly.interiors:
                    draw.polygon(to_px(poly.exterior.coords), fill=1)
                    continue
                own = Image.new("1", (width, height), 0)
                own_draw = ImageDraw.Draw(own)
                own_draw.polygon(to_px(poly.exterior.coords), fill=1)
                for hole in poly.interiors:
                    own_draw.polygon(to_px(hole.coords), fill=0)
                mask |= np.asarray(own, dtype=bool)
        mask |= np.asarray(layer, dtype=bool)
        classes[mask] = value

    fill([town.road_area], MAP_ROAD)
    fill([town.sidewalk_area], MAP_SIDEWALK)
    fill([b.footprint for b in town.buildings], MAP_BUILDING)
    return TownMap(classes, float(mpp), np.array([x0, y0], float))
