"""The on-disk cache of everything training and scoring read: per agent and key frame the BEV
occupancy, the teacher's (all agents') occupancy, the sparse anchor targets, the agent
transforms T(j -> i) and the ground-truth boxes.

Layout: `<cache_root>/<key>/scene_<name>.npz` (one per scene, written atomically) and
`index.json` (written last: a folder without it is incomplete and is finished on the next run,
reusing the scene files already there). `key` hashes the dataset's fingerprint (its tables),
the grid / anchor / target settings and the frame subset, so a changed dataset or grid gets a
new folder and the old one is never read.

Inside a scene file the arrays of key frame f (position f among the cached frames) are named
`<what>_<f>`: `agents_f` (n,) int8 agent indices k, `npts_f` (n,) int32 points of each scan, `T_f` (n, n, 4, 4) float32 lidar_i_SE3_lidar_j,
`occ_f` / `teacher_f` (n, nbytes) uint8 bit-packed (C, H, W) grids, `gt_f` (G, 5) float32
boxes (x, y, w, l, yaw) in their agent's LiDAR frame with `gt_agent_f` (G,) int8 slot,
`pos_flat_f` / `pos_agent_f` / `pos_box_f` (P,) the positive anchors (flat K*H*W index, slot,
index into gt_f). Slots are positions in the sorted agent list of the frame.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from benchmark.bev import occupied_flat_indices, pack_indices, points_in_frame
from benchmark.configs import BenchConfig
from benchmark.targets import assign_targets, ground_truth_mask
from v2xsim.files import write_bytes_atomic

#: bump when the file layout or the meaning of a cached array changes
CACHE_FORMAT = 2  # 2: each agent's own vehicle box (`own`), for late fusion
INDEX_FILE = "index.json"
#: splits the benchmark reads (val is not used for model selection here)
CACHED_SPLITS: tuple[str, ...] = ("train", "test")


class DatasetReader(Protocol):
    """The part of `v2xsim.V2XSim` the cache reads (docs/architecture.md)."""

    def split_scenes(self, split: str) -> list[dict]: ...
    def scene_sample_tokens(self, scene_token: str) -> list[str]: ...
    def sample_agents(self, sample_token: str) -> list[int]: ...
    def agent_points(self, sample_token: str, k: int, frame: str = "sensor") -> np.ndarray: ...
    def lidar_i_SE3_lidar_j(self, sample_token: str, i: int, j: int) -> np.ndarray: ...
    def agent_boxes(self, sample_token: str, k: int) -> list[Any]: ...
    def own_box(self, sample_token: str, k: int) -> Any | None: ...


@dataclass(frozen=True)
class FrameLabels:
    """The labels of one cached key frame without its grids: all that scoring, the visibility
    masks and the pictures' boxes read (a few KB, where the two grids of a 4-agent frame take
    about 850 KB on the paper grid). n agents, slots 0..n-1 in sorted agent order."""

    sample_token: str
    agent_indices: np.ndarray  #: (n,) int agent k of each slot
    lidar_i_SE3_lidar_j: np.ndarray  #: (n, n, 4, 4) float32, T(j -> i)
    gt_boxes: np.ndarray  #: (G, 5) float32 (x, y, w, l, yaw), each in its agent's frame
    gt_agent: np.ndarray  #: (G,) int slot of each box
    num_points: np.ndarray  #: (n,) int points in each agent's scan (early fusion's payload)
    #: (n, 5) float32 each agent's own vehicle in its own frame (NaN where it is not annotated)
    own_boxes: np.ndarray

    @property
    def num_agents(self) -> int:
        return int(len(self.agent_indices))

    def boxes_of(self, slot: int) -> np.ndarray:
        """(G_i, 5) ground-truth boxes of one agent slot."""
        return self.gt_boxes[self.gt_agent == slot]


@dataclass(frozen=True)
class CachedFrame(FrameLabels):
    """One key frame as the cache holds it: its labels, grids and positive anchors."""

    occupancy_packed: np.ndarray  #: (n, nbytes) uint8, own scan
    teacher_packed: np.ndarray | None  #: (n, nbytes) uint8, all agents' points in slot i's
    #: frame; None when the frame was read without it (`BevCache.frame(..., teacher=False)`)
    positive_flat: np.ndarray  #: (P,) int32 anchor index into K * H * W
    positive_agent: np.ndarray  #: (P,) int slot
    positive_box: np.ndarray  #: (P,) int index into gt_boxes


def dataset_fingerprint(dataroot: str | os.PathLike, version: str) -> str:
    """Hash of the dataset's JSON tables (and split / generation files) under `<dataroot>/<version>`."""
    folder = Path(dataroot) / version
    files = sorted(folder.glob("*.json"))
    if not files:
        raise ValueError(f"no dataset tables in {folder}; generate one with `v2xsim generate`")
    h = hashlib.sha256()
    for path in files:
        h.update(path.name.encode())
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()[:16]


def anchors_khw5(config: BenchConfig) -> np.ndarray:
    """(K, H, W, 5) float64 anchors (x, y, w, l, yaw) of the config's grid, head-output order."""
    from models.anchors import make_anchors

    anchors = make_anchors(config.grid, config.anchors)  # [H, W, K, 5]
    arr = anchors.detach().cpu().numpy() if hasattr(anchors, "detach") else np.asarray(anchors)
    return np.ascontiguousarray(np.transpose(arr, (2, 0, 1, 3)).astype(np.float64))


def cache_key(
    data_fingerprint: str, config: BenchConfig, splits: Sequence[str] = CACHED_SPLITS
) -> str:
    """Folder name: hash of the cache format, the dataset and the config's grid / anchors / rule
    and frames of `splits`."""
    payload = {
        "format": CACHE_FORMAT,
        "data": data_fingerprint,
        "config": config.cache_fingerprint(splits),
    }
    if tuple(splits) != CACHED_SPLITS:  # another set of splits is another cache (the default
        payload["splits"] = list(splits)  # one's key is unchanged, so its caches stay valid)
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_bytes_atomic(path, buf.getvalue())


def _box_array(boxes: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(G, 5) (x, y, w, l, yaw), (G, 3) centres and (G,) hit counts of `AgentBox`es."""
    if not boxes:
        return np.zeros((0, 5)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    centres = np.array([np.asarray(b.center_m, dtype=np.float64) for b in boxes])
    sizes = np.array([np.asarray(b.size_wlh_m, dtype=np.float64) for b in boxes])
    yaws = np.array([float(b.yaw_rad) for b in boxes])
    hits = np.array([int(b.num_lidar_pts) for b in boxes])
    xywlr = np.column_stack([centres[:, 0], centres[:, 1], sizes[:, 0], sizes[:, 1], yaws])
    return xywlr, centres, hits


def build_frame_arrays(
    ds: DatasetReader, sample_token: str, config: BenchConfig, anchors: np.ndarray
) -> dict[str, np.ndarray]:
    """The cached arrays of one key frame (names without the `_f` suffix)."""
    grid = config.grid
    agents = list(ds.sample_agents(sample_token))[: config.data.max_agents]
    n = len(agents)
    points = [ds.agent_points(sample_token, k, frame="sensor") for k in agents]
    transforms = np.zeros((n, n, 4, 4), dtype=np.float64)
    for a, i in enumerate(agents):
        for b, j in enumerate(agents):
            transforms[a, b] = np.eye(4) if a == b else ds.lidar_i_SE3_lidar_j(sample_token, i, j)
    occ, teacher, gt, gt_agent = [], [], [], []
    pos_flat, pos_agent, pos_box = [], [], []
    for a, k in enumerate(agents):
        occ.append(pack_indices(occupied_flat_indices(points[a], grid), grid))
        union = points_in_frame(points, list(transforms[a]))
        teacher.append(pack_indices(occupied_flat_indices(union, grid), grid))
        xywlr, centres, hits = _box_array(ds.agent_boxes(sample_token, k))
        boxes = xywlr[ground_truth_mask(centres, hits, grid)]
        t = assign_targets(boxes, anchors, grid, config.targets)
        offset = sum(len(g) for g in gt)
        pos_flat.append(t.positive_flat)
        pos_agent.append(np.full(len(t.positive_flat), a, dtype=np.int8))
        pos_box.append(t.positive_box + offset)
        gt.append(boxes.astype(np.float32))
        gt_agent.append(np.full(len(boxes), a, dtype=np.int8))
    own = np.full((n, 5), np.nan)
    for a, k in enumerate(agents):
        box = ds.own_box(sample_token, k)
        if box is not None:
            own[a] = _box_array([box])[0][0]
    nbytes = int(np.ceil(np.prod(grid.shape) / 8))
    return {
        "agents": np.asarray(agents, dtype=np.int8),
        "npts": np.asarray([len(p) for p in points], dtype=np.int32),
        "T": transforms.astype(np.float32),
        "occ": np.stack(occ) if occ else np.zeros((0, nbytes), np.uint8),
        "teacher": np.stack(teacher) if teacher else np.zeros((0, nbytes), np.uint8),
        "gt": np.concatenate(gt) if gt else np.zeros((0, 5), np.float32),
        "gt_agent": np.concatenate(gt_agent) if gt_agent else np.zeros(0, np.int8),
        "own": own.astype(np.float32),
        "pos_flat": np.concatenate(pos_flat).astype(np.int32)
        if pos_flat
        else np.zeros(0, np.int32),
        "pos_agent": np.concatenate(pos_agent) if pos_agent else np.zeros(0, np.int8),
        "pos_box": np.concatenate(pos_box).astype(np.int32) if pos_box else np.zeros(0, np.int32),
    }


#: scene files a `BevCache` keeps open: opening one re-reads its zip directory (about 1.5 ms of
#: the 4.3 ms a frame took), and training draws frames from every scene in random order; at
#: most an eighth of the process's open-file limit (macOS's default soft limit is 256)
MAX_OPEN_SCENES = 128


def _max_open_scenes() -> int:
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    except (ImportError, OSError, ValueError):  # no `resource` (Windows)
        return min(MAX_OPEN_SCENES, 32)
    if soft == resource.RLIM_INFINITY:
        return MAX_OPEN_SCENES
    return max(1, min(MAX_OPEN_SCENES, soft // 8))


class BevCache:
    """Read side of a finished cache folder: frames by split, decoded lazily per frame.

    Scene files stay open (up to MAX_OPEN_SCENES, fewer under a low open-file limit; least
    recently used closed first); a forked process (a DataLoader worker) opens its own, because
    the handles share file offsets with the parent's.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        try:
            with open(self.folder / INDEX_FILE) as f:
                self.index = json.load(f)
        except (OSError, ValueError) as exc:  # written atomically: damaged from outside
            raise self._damaged(INDEX_FILE, exc) from None
        self._frames: dict[str, list[tuple[str, int, str]]] = {}
        for split, scenes in self.index["splits"].items():
            rows = []
            for scene in scenes:
                for pos, token in enumerate(scene["sample_tokens"]):
                    rows.append((scene["file"], pos, token))
            self._frames[split] = rows
        self._open: OrderedDict[str, Any] = OrderedDict()
        self._pid = os.getpid()

    @property
    def key(self) -> str:
        return self.folder.name

    def num_frames(self, split: str) -> int:
        return len(self._frames.get(split, []))

    def scene_of(self, split: str, index: int) -> str:
        """The scene file a cached frame is in: frames of one scene are not independent draws
        (`benchmarks/bootstrap_ap.py --resample scenes`)."""
        return self._frames[split][index][0]

    def _scene(self, file: str) -> Any:
        """The open `NpzFile` of a scene file."""
        if self._pid != os.getpid():  # forked: the inherited handles are the parent's
            self._open = OrderedDict()
            self._pid = os.getpid()
        z = self._open.get(file)
        if z is None:
            try:
                z = self._open[file] = np.load(self.folder / file, allow_pickle=False)
            except (OSError, ValueError, zipfile.BadZipFile) as exc:
                raise self._damaged(file, exc) from None
            while len(self._open) > _max_open_scenes():
                self._open.popitem(last=False)[1].close()
        else:
            self._open.move_to_end(file)
        return z

    def _arrays(self, split: str, index: int, names: Sequence[str]) -> tuple[str, dict]:
        file, pos, token = self._frames[split][index]
        z = self._scene(file)
        try:
            return token, {name: z[f"{name}_{pos}"] for name in names}
        except (KeyError, OSError, ValueError, zipfile.BadZipFile) as exc:
            raise self._damaged(file, exc) from None

    def _damaged(self, file: str, exc: Exception) -> ValueError:
        """The one-line error of a cache file that cannot be read (the folder rebuilds whole)."""
        return ValueError(
            f"BEV cache file {self.folder / file} is unreadable ({type(exc).__name__}: "
            f"{str(exc)[:80]}); delete the folder {self.folder} and rerun: it is built again"
        )

    def labels(self, split: str, index: int) -> FrameLabels:
        """A frame's labels alone (no grids read)."""
        token, a = self._arrays(split, index, _LABEL_ARRAYS)
        return FrameLabels(sample_token=token, **_label_fields(a))

    def frame(self, split: str, index: int, teacher: bool = True) -> CachedFrame:
        """A frame's labels, grids and positives; `teacher=False` skips reading the teacher's
        grid (`teacher_packed` is then None)."""
        names = _LABEL_ARRAYS + _GRID_ARRAYS[: None if teacher else 1] + _POSITIVE_ARRAYS
        token, a = self._arrays(split, index, names)
        return CachedFrame(
            sample_token=token,
            **_label_fields(a),
            occupancy_packed=a["occ"],
            teacher_packed=a["teacher"] if teacher else None,
            positive_flat=a["pos_flat"],
            positive_agent=a["pos_agent"].astype(np.int64),
            positive_box=a["pos_box"].astype(np.int64),
        )

    def __getstate__(self) -> dict:
        """Pickled (for a spawned training worker) without the open files: they reopen."""
        return {**self.__dict__, "_open": OrderedDict()}

    def close(self) -> None:
        """Close the open scene files (they reopen on the next read)."""
        while self._open:
            self._open.popitem()[1].close()


def _label_fields(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return dict(
        agent_indices=a["agents"].astype(np.int64),
        lidar_i_SE3_lidar_j=a["T"],
        gt_boxes=a["gt"],
        gt_agent=a["gt_agent"].astype(np.int64),
        num_points=a["npts"].astype(np.int64),
        own_boxes=a["own"],
    )


_LABEL_ARRAYS = ("agents", "npts", "T", "gt", "gt_agent", "own")
_GRID_ARRAYS = ("occ", "teacher")
_POSITIVE_ARRAYS = ("pos_flat", "pos_agent", "pos_box")


def _scene_file(scene: dict) -> str:
    name = str(scene.get("name", scene["token"]))
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
    return f"scene_{safe}_{str(scene['token'])[:8]}.npz"


def build_cache(
    ds: DatasetReader,
    data_fingerprint: str,
    config: BenchConfig,
    cache_root: str | os.PathLike,
    splits: Sequence[str] = CACHED_SPLITS,
    progress: bool = True,
) -> BevCache:
    """Compute (once) and return the cache of `config`'s grids / targets for `ds`.

    Reuses a finished folder with the same key untouched; finishes a half-written one.
    """
    anchors = anchors_khw5(config)
    key = cache_key(data_fingerprint, config, splits)
    folder = Path(cache_root) / key
    if (folder / INDEX_FILE).is_file():
        return BevCache(folder)
    folder.mkdir(parents=True, exist_ok=True)
    plan: dict[str, list[dict]] = {}
    for split in splits:
        rows = []
        stride = config.data.stride(split)
        for scene in ds.split_scenes(split):
            tokens = list(ds.scene_sample_tokens(scene["token"]))[::stride]
            rows.append(
                {"file": _scene_file(scene), "token": scene["token"], "sample_tokens": tokens}
            )
        plan[split] = rows
    todo = [s for rows in plan.values() for s in rows if not (folder / s["file"]).is_file()]
    total = sum(len(s["sample_tokens"]) for s in todo)
    with tqdm(
        total=total, desc=f"caching BEV grids ({config.name})", unit="frame", disable=not progress
    ) as bar:
        for scene in todo:
            arrays: dict[str, np.ndarray] = {}
            for pos, token in enumerate(scene["sample_tokens"]):
                for name, arr in build_frame_arrays(ds, token, config, anchors).items():
                    arrays[f"{name}_{pos}"] = arr
                bar.update(1)
            _atomic_savez(folder / scene["file"], arrays)
    index = {
        "format": CACHE_FORMAT,
        "data_fingerprint": data_fingerprint,
        "config": config.name,
        "cache_fingerprint": config.cache_fingerprint(splits),
        "grid_shape": list(config.grid.shape),
        "splits": plan,
    }
    write_bytes_atomic(folder / INDEX_FILE, json.dumps(index, indent=1).encode())
    return BevCache(folder)
