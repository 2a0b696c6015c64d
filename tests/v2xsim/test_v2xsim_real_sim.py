"""`v2xsim generate` on a tiny real simulation (SUMO + ray-cast LiDAR): 2-3 scenes x 4-12 frames."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from nuscenes.nuscenes import NuScenes
from nuscenes.utils.data_classes import LidarPointCloud
from process_fixtures import running
from v2xsim_fixtures import tree_digest

from sim.config import SceneConfig, SimConfig, TownConfig, TrafficConfig
from v2xsim import V2XSim
from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SimSource
from v2xsim.validation import validate_dataset

CONFIG = SimConfig(
    town=TownConfig(blocks_x=3, blocks_y=3),
    traffic=TrafficConfig(vehicles=40, warmup_s=2.0),
    scene=SceneConfig(frames=4),
    seed=1,
)
SOURCE = SimSource(CONFIG)


@pytest.fixture(scope="module")
def real_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("real") / "data"
    generate_dataset(SOURCE, GenerateOptions(out_dir=out, scenes=2, progress=False))
    return out


def test_real_dataset_is_valid_and_devkit_loads_it(real_dir):
    assert validate_dataset(real_dir, "v1.0-trainval") == []
    nusc = NuScenes("v1.0-trainval", str(real_dir), verbose=False)
    assert len(nusc.sample) == 8
    for sd in nusc.sample_data:
        pc = LidarPointCloud.from_file(str(real_dir / sd["filename"]))
        assert pc.points.shape[1] == sd["num_points"] > 1000
    ds = V2XSim("v1.0-trainval", real_dir)
    token = ds.sample[0]["token"]
    agents = ds.sample_agents(token)
    assert 2 <= len(agents) <= 5 and agents == list(range(1, len(agents) + 1))
    boxes = ds.agent_boxes(token, agents[0])
    assert boxes and any(b.num_lidar_pts > 0 for b in boxes)
    # every box some agent hits holds points of some agent (hit ids agree with the geometry)
    for box in boxes:
        if box.num_lidar_pts == 0:
            continue
        held = 0
        for k in agents:
            T = ds.lidar_i_SE3_lidar_j(token, agents[0], k)
            pts = ds.agent_points(token, k)
            moved = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
            held += int(box.contains(moved, margin_m=0.05).sum())
        assert held >= box.num_lidar_pts * 0.9
    prov = real_dir / "provenance" / "scene_0000"
    assert {"net.net.xml", "routes.rou.xml", "sim_config.json", "seed.json"} <= {
        p.name for p in prov.iterdir()
    }
    assert (
        SimConfig.from_dict(__import__("json").loads((prov / "sim_config.json").read_text()))
        == CONFIG
    )


def test_a_cars_points_on_its_box_faces_count_as_inside(real_dir):
    """The mesh fills its box, so a car's points lie on the faces and float32 puts half of them
    just outside: strict tests found 71 % of `num_lidar_pts` (session 55). Every agent's own
    points inside a box, summed over the agents, make up its count of every agent's hits (and
    a few ground points under its edges)."""
    from benchmark.visibility import count_points_in_boxes

    ds = V2XSim("v1.0-trainval", real_dir)
    found, hits = {}, {}
    for sample in ds.sample:
        token = sample["token"]
        for k in ds.sample_agents(token):
            boxes = ds.agent_boxes(token, k)
            points = ds.agent_points(token, k)
            centres = np.array([b.center_m for b in boxes])
            sizes = np.array([b.size_wlh_m for b in boxes])
            yaws = np.array([b.yaw_rad for b in boxes])
            counts = count_points_in_boxes(points, centres, sizes, yaws, ground_clearance_m=0.0)
            for box, n, inside in zip(boxes, counts, ds.points_in_boxes(token, k), strict=True):
                key = (token, box.instance_token)
                found[key] = found.get(key, 0) + int(n)
                hits[key] = box.num_lidar_pts
                assert len(inside) >= n  # `contains` keeps them too (and the ground under)
    total_found, total_hits = sum(found.values()), sum(hits.values())
    assert total_hits > 1000
    assert total_hits <= total_found <= 1.01 * total_hits
    assert sum(1 for key, n in hits.items() if n > 0 and found[key] == 0) == 0


def test_real_parallel_and_resume_equal_serial(real_dir, tmp_path):
    par = tmp_path / "par"
    generate_dataset(SOURCE, GenerateOptions(out_dir=par, scenes=2, workers=2, progress=False))
    assert tree_digest(par) == tree_digest(real_dir)

    class Stop(Exception):
        pass

    def stop(_summary):
        raise Stop

    res = tmp_path / "res"
    with pytest.raises(Stop):
        generate_dataset(SOURCE, GenerateOptions(out_dir=res, scenes=2, progress=False), stop)
    generate_dataset(SOURCE, GenerateOptions(out_dir=res, scenes=2, progress=False, resume=True))
    assert tree_digest(res) == tree_digest(real_dir)


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    """A real `kill -9` of `v2xsim generate` in the middle of a run, then --resume."""
    cfg = dataclasses.replace(CONFIG, scene=SceneConfig(frames=12))
    args = [
        "--scenes",
        "3",
        "--frames",
        "12",
        "--blocks-x",
        "3",
        "--blocks-y",
        "3",
        "--vehicles",
        "40",
        "--warmup-s",
        "2",
        "--seed",
        "1",
        "--no-progress",
    ]
    code = "import sys; from v2xsim.cli import main; sys.exit(main(sys.argv[1:]))"
    killed = tmp_path / "killed"
    system_temp = tmp_path / "system-temp"  # the killed run's $TMPDIR
    system_temp.mkdir()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "TMPDIR": str(system_temp)}
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "generate", *args, "--out", str(killed)],
        env=env,
        stderr=subprocess.DEVNULL,
    )
    scenes_dir = killed / ".v2xsim-work" / "scenes"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if scenes_dir.is_dir() and len(list(scenes_dir.glob("*.json"))) >= 1:
            break
        time.sleep(0.01)
    time.sleep(0.15)  # into the next scene
    if proc.poll() is not None:
        pytest.skip("the run finished before it could be killed")
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (killed / "v1.0-trainval").exists()
    # the killed scene's SUMO files are in the output, where --resume removes them
    assert not list(system_temp.glob("v2xsim_*"))
    assert [p.name[:12] for p in (killed / ".v2xsim-work" / "scratch").iterdir()] in (
        [],
        ["v2xsim_sumo_"],
        ["v2xsim_trips"],
    )
    subprocess.run(
        [sys.executable, "-c", code, "generate", *args, "--out", str(killed), "--resume"],
        env=env,
        check=True,
        stderr=subprocess.DEVNULL,
    )
    whole = tmp_path / "whole"
    generate_dataset(SimSource(cfg), GenerateOptions(out_dir=whole, scenes=3, progress=False))
    assert tree_digest(killed) == tree_digest(whole)
    assert np.isfinite(
        V2XSim("v1.0-trainval", killed).agent_points(
            V2XSim("v1.0-trainval", killed).sample[0]["token"], 1
        )
    ).all()


def _process_tree() -> dict[int, tuple[int, str]]:
    """{pid: (parent pid, command line)} of every process /proc shows."""
    tree = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
        tree[int(stat.parent.name)] = (ppid, cmdline)
    return tree


def _descendants(pid: int) -> dict[int, str]:
    tree = _process_tree()
    found, frontier = {}, [pid]
    while frontier:
        parent = frontier.pop()
        for child, (ppid, cmdline) in tree.items():
            if ppid == parent and child not in found:
                found[child] = cmdline
                frontier.append(child)
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_a_killed_parallel_run_leaves_nothing_running(tmp_path):
    """`kill -9` of `generate --workers 2` left its two workers simulating beside the `--resume`
    that followed, then waiting for work forever, and their randomTrips.py routing on."""
    code = "import sys; from v2xsim.cli import main; sys.exit(main(sys.argv[1:]))"
    args = ["--scenes", "4", "--frames", "12", "--blocks-x", "3", "--blocks-y", "3"]
    args += ["--vehicles", "40", "--warmup-s", "2", "--seed", "1", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "generate", *args, "--workers", "2"]
        + ["--out", str(tmp_path / "killed")],
        env=env,
        stderr=subprocess.DEVNULL,
    )
    seen: dict[int, str] = {}
    deadline = time.monotonic() + 120
    try:  # until a worker runs randomTrips.py: the workers and their child are all there
        while time.monotonic() < deadline and proc.poll() is None:
            seen.update(_descendants(proc.pid))
            if any("randomTrips" in cmdline for cmdline in seen.values()):
                break
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    if not any("randomTrips" in cmdline for cmdline in seen.values()):
        pytest.skip("no randomTrips.py seen before the run ended")
    workers = [pid for pid, cmdline in seen.items() if "spawn_main" in cmdline]
    assert len(workers) == 2
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(running(pid) for pid in seen):
        time.sleep(0.1)
    left = {pid: cmdline[:80] for pid, cmdline in seen.items() if running(pid)}
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"still running after the run was killed: {left}"


def test_too_little_traffic_is_a_one_line_error(tmp_path):
    from v2xsim.errors import UserError

    cfg = dataclasses.replace(CONFIG, traffic=TrafficConfig(vehicles=1, warmup_s=2.0))
    with pytest.raises(UserError, match="^scene 0: (?!scene)"):
        generate_dataset(
            SimSource(cfg), GenerateOptions(out_dir=tmp_path / "x", scenes=1, progress=False)
        )
    assert not (tmp_path / "x" / "v1.0-trainval").exists()


def test_too_little_traffic_on_ray_is_the_same_one_line_error(tmp_path):
    """On `--backend ray` it was Ray's whole task traceback (73 coloured lines, session 63)."""
    from v2xsim.errors import UserError

    ray = pytest.importorskip("ray")
    cfg = dataclasses.replace(CONFIG, traffic=TrafficConfig(vehicles=1, warmup_s=2.0))
    messages = []
    for backend in ("local", "ray"):
        options = GenerateOptions(
            out_dir=tmp_path / backend, scenes=2, progress=False, backend=backend
        )
        try:
            with pytest.raises(UserError) as info:
                generate_dataset(SimSource(cfg), options)
        finally:
            if backend == "ray":
                ray.shutdown()
        messages.append(str(info.value))
    local, on_ray = messages
    assert local.startswith("scene ") and "\n" not in local
    assert on_ray.startswith("scene ") and "\n" not in on_ray and "ray::" not in on_ray


def test_a_relative_output_folder_gives_the_same_dataset(real_dir, tmp_path, monkeypatch):
    """`make demo` runs `generate --out data/demo/v2xsim`: with a relative output the SUMO
    scratch folder was relative too, and randomTrips (run inside it) failed on scene 0."""
    monkeypatch.chdir(tmp_path)
    generate_dataset(
        SOURCE, GenerateOptions(out_dir=Path("rel") / "data", scenes=2, progress=False)
    )
    assert tree_digest(tmp_path / "rel" / "data") == tree_digest(real_dir)
