"""Generation is deterministic, parallel = serial, and kill + --resume = an uninterrupted run."""

from __future__ import annotations

import argparse
import json
import re
import time

import pytest
from v2xsim_fixtures import SCENES, SOURCE, make_dataset, tree_digest

from v2xsim import V2XSim
from v2xsim.commands import generate as generate_cmd
from v2xsim.constants import COMPLETE_MARKER
from v2xsim.errors import UserError
from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SyntheticSource
from v2xsim.validation import validate_dataset
from v2xsim.writer import remove_temp_files, scratch_dir


class Interrupted(Exception):
    """Stands in for a kill: raised after some scenes are complete."""


def test_same_seed_same_bytes(dataset_dir, tmp_path):
    again = make_dataset(tmp_path / "again")
    assert tree_digest(again) == tree_digest(dataset_dir)
    other = make_dataset(tmp_path / "other", SyntheticSource(**{**SOURCE.__dict__, "seed": 4}))
    assert tree_digest(other) != tree_digest(dataset_dir)


def test_no_staging_left_and_marker_written(dataset_dir):
    assert not (dataset_dir / ".v2xsim-work").exists()
    marker = json.loads((dataset_dir / "v1.0-trainval" / "generation.json").read_text())
    assert marker["complete"] and marker["scenes"] == SCENES
    assert marker["frames"] == SCENES * SOURCE.frames


def test_progress_bar_counts_scenes_to_one_decimal(tmp_path, capsys):
    """One process moves the bar a frame at a time; float sums printed as 8.550000000000008/14."""
    source = SyntheticSource(**{**SOURCE.__dict__, "frames": 7})
    generate_dataset(source, GenerateOptions(out_dir=tmp_path / "d", scenes=2, progress=True))
    counts = re.findall(r"\| ([0-9.]+)/2 \[", capsys.readouterr().err)
    assert counts and counts[-1] == "2.0"
    assert all(len(c.split(".")[-1]) <= 1 for c in counts), counts


def test_parallel_equals_serial(dataset_dir, tmp_path):
    parallel = make_dataset(tmp_path / "parallel", workers=2)
    assert tree_digest(parallel) == tree_digest(dataset_dir)


def test_kill_and_resume_equals_uninterrupted(dataset_dir, tmp_path):
    out = tmp_path / "killed"
    done = []

    def kill_after_two(summary):
        done.append(summary.scene_index)
        if len(done) == 2:
            raise Interrupted

    with pytest.raises(Interrupted):
        generate_dataset(
            SOURCE, GenerateOptions(out_dir=out, scenes=SCENES, progress=False), kill_after_two
        )
    # what a kill in the middle of scene 2 leaves: a half-written point file and a temp file
    samples = out / "samples" / "LIDAR_TOP_id_1"
    (samples / "scene_0002_0000.pcd.bin").write_bytes(b"\0" * 13)
    (samples / ".scene_0002_0001.pcd.bin.tmp-12345").write_bytes(b"\0" * 40)
    # ... and the SUMO folder of the killed scene job (sim.scratch)
    stale = scratch_dir(out) / "v2xsim_sumo_abcd1234"
    stale.mkdir(parents=True)
    (stale / "routes.rou.xml").write_text("<routes/>")
    assert not (out / "v1.0-trainval").exists()
    with pytest.raises(UserError, match="incomplete"):
        V2XSim("v1.0-trainval", out)
    assert any("incomplete" in p for p in validate_dataset(out, "v1.0-trainval"))
    with pytest.raises(UserError, match="not empty"):
        make_dataset(out)
    with pytest.raises(UserError, match="differ"):
        make_dataset(out, scenes=SCENES + 1, resume=True)

    calls = []

    def resumed(summary):
        calls.append(summary.scene_index)
        assert not stale.exists() and not list(samples.glob(".*.tmp-*"))  # removed before

    generate_dataset(
        SOURCE, GenerateOptions(out_dir=out, scenes=SCENES, progress=False, resume=True), resumed
    )
    assert sorted(calls) == [2, 3]  # the complete scenes were kept
    assert tree_digest(out) == tree_digest(dataset_dir)
    # resuming a complete dataset changes nothing, and must be asked with the same options
    make_dataset(out, resume=True)
    assert tree_digest(out) == tree_digest(dataset_dir)
    with pytest.raises(UserError, match="differ from the dataset"):
        make_dataset(out, scenes=SCENES - 1, resume=True)


def test_remove_temp_files_counts_temp_files_and_scratch_folders(tmp_path):
    """What killed writers leave: `.<name>.tmp-<pid>` files anywhere in the dataset's folders
    and SUMO folders in the scratch folder; everything else stays."""
    samples = tmp_path / "samples" / "LIDAR_TOP_id_1"
    samples.mkdir(parents=True)
    (samples / ".a.pcd.bin.tmp-1").write_bytes(b"x")
    (samples / "a.pcd.bin").write_bytes(b"x")
    for name in ("v2xsim_sumo_1", "v2xsim_trips_2"):
        (scratch_dir(tmp_path) / name).mkdir(parents=True)
        (scratch_dir(tmp_path) / name / "trips.xml").write_text("<t/>")
    (scratch_dir(tmp_path) / "stray").write_text("x")
    assert remove_temp_files(tmp_path) == 4
    assert [p.name for p in samples.iterdir()] == ["a.pcd.bin"]
    assert list(scratch_dir(tmp_path).iterdir()) == []
    assert remove_temp_files(tmp_path) == 0
    assert remove_temp_files(tmp_path / "nothing-here") == 0


def test_killed_while_cleaning_up(dataset_dir, tmp_path):
    """Killed after the tables were published but before the staging was removed."""
    import shutil

    out = tmp_path / "late"
    shutil.copytree(dataset_dir, out)
    (out / ".v2xsim-work" / "scenes").mkdir(parents=True)
    (out / ".v2xsim-work" / "job.json").write_text("{}")
    make_dataset(out, resume=True)
    assert tree_digest(out) == tree_digest(dataset_dir)


def test_overwrite(dataset_dir, tmp_path):
    out = make_dataset(tmp_path / "ow", SyntheticSource(seed=9, frames=2), scenes=2)
    make_dataset(out, overwrite=True)
    assert tree_digest(out) == tree_digest(dataset_dir)
    (out / "my_thesis.tex").write_text("precious")
    with pytest.raises(UserError, match="refuses"):
        make_dataset(out, overwrite=True)
    assert (out / "my_thesis.tex").exists()


def test_overwrite_of_another_version_names_the_version(tmp_path):
    """--overwrite --version v2 on a v1.0-trainval dataset called v1.0-trainval "not a v2xsim
    dataset"; it is one, of another version, and stays."""
    out = make_dataset(tmp_path / "gr", SyntheticSource(seed=9, frames=2), scenes=2)
    before = tree_digest(out)
    with pytest.raises(
        UserError,
        match=r"holds a v2xsim dataset of another version \(v1\.0-trainval\), .*\(v2\); "
        r"pass --version v1\.0-trainval to replace it",
    ):
        make_dataset(out, overwrite=True, version="v2")
    assert tree_digest(out) == before


def test_a_kill_while_overwriting_leaves_no_dataset_that_looks_whole(tmp_path, monkeypatch):
    """The tables and their marker went last, after the multi-GiB samples/ (session 55): a kill
    there left a half-deleted folder that `V2XSim` loaded and `--resume` took as complete."""
    import shutil

    out = make_dataset(tmp_path / "ow", SyntheticSource(seed=9, frames=2), scenes=2)
    rmtree = shutil.rmtree
    calls = []

    def killed_on_the_second(path, *args, **kwargs):
        calls.append(path.name)
        if len(calls) == 2:
            raise Interrupted
        rmtree(path, *args, **kwargs)

    monkeypatch.setattr(shutil, "rmtree", killed_on_the_second)
    with pytest.raises(Interrupted):
        make_dataset(out, overwrite=True)
    assert calls[0] == "v1.0-trainval"
    with pytest.raises(UserError):
        V2XSim(dataroot=out)


def test_a_kill_while_deleting_the_tables_leaves_no_marker(tmp_path, monkeypatch):
    """`rmtree` deletes in directory order, the marker among the tables (8th of 15 once): a kill
    there left a marker over half the tables, and `--resume` said "wrote 2 scenes" (session 63)."""
    import shutil

    out = make_dataset(tmp_path / "ow", SyntheticSource(seed=9, frames=2), scenes=2)

    def killed_after_half(path, *args, **kwargs):  # the marker is the last one it reaches
        files = sorted(path.iterdir(), key=lambda f: f.name == COMPLETE_MARKER)
        for f in files[: len(files) // 2]:
            f.unlink()
        raise Interrupted

    monkeypatch.setattr(shutil, "rmtree", killed_after_half)
    with pytest.raises(Interrupted):
        make_dataset(out, overwrite=True)
    monkeypatch.undo()
    assert not (out / "v1.0-trainval" / COMPLETE_MARKER).exists()
    with pytest.raises(UserError, match="--resume: .* holds no interrupted v2xsim generation"):
        make_dataset(out, SyntheticSource(seed=9, frames=2), scenes=2, resume=True)


@pytest.mark.parametrize("version", ["a/b", "", "..", ".", "samples", ".v2xsim-work"])
def test_a_bad_version_is_refused_before_anything_is_simulated(tmp_path, version):
    """A bad `--version` simulated every scene, then crashed publishing (session 55)."""
    with pytest.raises(UserError, match="is not a version name"):
        make_dataset(tmp_path / "v", version=version)
    assert not (tmp_path / "v").exists()


def test_ray_backend_without_ray(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # as if not installed
    with pytest.raises(UserError, match="pip install 'v2xsim\\[ray\\]'"):
        make_dataset(tmp_path / "ray", backend="ray")
    assert not (tmp_path / "ray").exists()  # no folder a rerun would have to --resume


def _closed_port() -> int:
    """A local TCP port nothing listens on (bound, then let go)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(
    "address, message",
    [
        ("127.0.0.1:{port}", "RAY_ADDRESS=127.0.0.1:{port}: no Ray cluster answers at 127.0.0.1"),
        ("ray://127.0.0.1:{port}", "no Ray cluster answers at 127.0.0.1:{port} ("),
        ("nonsense", "RAY_ADDRESS=nonsense: expected HOST:PORT, ray://HOST:PORT, auto or local"),
    ],
)
def test_a_ray_address_nothing_answers_at_is_one_line(address, message, tmp_path, monkeypatch):
    """Ray retried such an address for minutes (2 min and still waiting, session 64), printing
    its own warnings; now `generate` says so at once, before any scene job."""
    pytest.importorskip("ray")
    port = _closed_port()
    monkeypatch.setenv("RAY_ADDRESS", address.format(port=port))
    start = time.perf_counter()
    with pytest.raises(UserError) as info:
        make_dataset(tmp_path / "ray", backend="ray")
    assert message.format(port=port) in str(info.value) and "\n" not in str(info.value)
    assert time.perf_counter() - start < 30
    assert not (tmp_path / "ray").exists()  # it left .v2xsim-work/ there, which a rerun refused


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    generate_cmd.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(
    "text, message",
    [
        ("6-2", "must not exceed"),
        ("1-9", "within 1-5"),
        ("0-3", "within 1-5"),
        ("a-b", "LOW-HIGH"),
        ("1-2-3", "LOW-HIGH"),
    ],
)
def test_bad_agent_ranges(text, message, tmp_path):
    with pytest.raises(UserError, match=message):
        generate_cmd.run(_parse("--agents", text, "--out", str(tmp_path / "x")))
    assert not (tmp_path / "x").exists()


def test_agent_range_parsing():
    assert generate_cmd.parse_agent_range("2-5") == (2, 5)
    assert generate_cmd.parse_agent_range("3") == (3, 3)


def test_flags_map_onto_sim_config(tmp_path):
    cfg = generate_cmd.sim_config_from_args(
        _parse(
            "--frames",
            "7",
            "--agents",
            "2-3",
            "--seed",
            "5",
            "--vehicles",
            "40",
            "--blocks-x",
            "3",
            "--lidar-channels",
            "16",
            "--no-buildings",
        )
    )
    assert cfg.scene.frames == 7 and (cfg.scene.agents_min, cfg.scene.agents_max) == (2, 3)
    assert cfg.seed == 5 and cfg.traffic.vehicles == 40 and cfg.town.blocks_x == 3
    assert cfg.lidar.channels == 16 and cfg.town.buildings is False
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(cfg.to_dict()))
    again = generate_cmd.sim_config_from_args(_parse("--config", str(path), "--seed", "6"))
    assert again.scene.frames == 7 and again.seed == 6
    path.write_text("{not json")
    with pytest.raises(UserError, match="cfg.json"):
        generate_cmd.sim_config_from_args(_parse("--config", str(path)))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[1, 2]", "a SimConfig is a JSON object of sections .*, got a list"),
        ('{"town": 5}', "TownConfig is a JSON object of its fields .*, got 5"),
        ('{"weather": 1}', "unknown config key 'weather'"),
    ],
)
def test_a_config_file_of_the_wrong_shape_is_one_line(tmp_path, text, message):
    """A list, or a number for a section, raised AttributeError / TypeError tracebacks."""
    path = tmp_path / "cfg.json"
    path.write_text(text)
    with pytest.raises(UserError, match=f"--config {path}: {message}"):
        generate_cmd.sim_config_from_args(_parse("--config", str(path)))


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf"])
def test_annotation_range_must_be_positive(tmp_path, value):
    """-5 wrote a dataset with no annotations at all, and `validate` called it valid; inf was
    taken (every vehicle of the town annotated)."""
    out = tmp_path / "ds"
    with pytest.raises(UserError, match=f"--annotation-range-m must be > 0 .*got {float(value)}"):
        generate_cmd.run(
            _parse(
                "--scenes", "1", "--frames", "2", "--out", str(out), "--annotation-range-m", value
            )
        )
    assert not out.exists()


def test_ray_code_path_with_a_stand_in_ray(dataset_dir, tmp_path, monkeypatch):
    """The Ray backend's orchestration (remote jobs, wait, get) gives the local bytes.

    Ray itself is an optional extra, not installed here: a stand-in module runs each remote
    call in this process and hands results back out of submission order.
    """
    import sys
    import types

    class Ref:
        def __init__(self, value):
            self.value = value

    fake = types.ModuleType("ray")
    fake.init = lambda **kw: None
    fake.remote = lambda fn: types.SimpleNamespace(remote=lambda *a: Ref(fn(*a)))
    fake.wait = lambda refs, num_returns=1: ([refs[-1]], refs[:-1])  # last submitted first
    fake.get = lambda ref: ref.value
    monkeypatch.setitem(sys.modules, "ray", fake)
    out = make_dataset(tmp_path / "ray", backend="ray")
    assert tree_digest(out) == tree_digest(dataset_dir)


def test_real_ray_backend_equals_local(dataset_dir, tmp_path):
    """With Ray installed (`pip install 'v2xsim[ray]'`), a local Ray cluster gives the local bytes."""
    ray = pytest.importorskip("ray")
    try:
        out = make_dataset(tmp_path / "ray-real", backend="ray", workers=2)
    finally:
        ray.shutdown()
    assert tree_digest(out) == tree_digest(dataset_dir)


def test_route_source_flag():
    assert generate_cmd.sim_config_from_args(_parse()).traffic.route_source == "randomtrips"
    cfg = generate_cmd.sim_config_from_args(_parse("--route-source", "random-walk"))
    assert cfg.traffic.route_source == "random-walk"
    with pytest.raises(ValueError, match="route_source must be one of randomtrips, random-walk"):
        generate_cmd.sim_config_from_args(_parse("--route-source", "teleport"))


def test_first_scene_gives_the_later_scenes_of_the_same_town(dataset_dir, tmp_path):
    """--first-scene 2 --scenes 2 simulates exactly scenes 2 and 3 of a 4-scene dataset."""
    later = make_dataset(tmp_path / "later", scenes=2, first_scene=2)
    assert validate_dataset(later, "v1.0-trainval") == []
    ds = V2XSim("v1.0-trainval", later)
    assert [s["name"] for s in ds.scene] == ["scene_0002", "scene_0003"]
    full, part = tree_digest(dataset_dir), tree_digest(later)
    points = [k for k in part if k.startswith("samples/")]
    assert points and all(part[k] == full[k] for k in points)
    assert not any("scene_0000" in k or "scene_0001" in k for k in part)
    marker = json.loads((later / "v1.0-trainval" / "generation.json").read_text())
    assert marker["generation"]["first_scene"] == 2 and marker["scenes"] == 2


def test_only_split_puts_every_scene_in_it(tmp_path):
    out = make_dataset(tmp_path / "held-out", scenes=3, only_split="test")
    assert validate_dataset(out, "v1.0-trainval") == []
    ds = V2XSim("v1.0-trainval", out)
    assert len(ds.split_scenes("test")) == 3
    assert ds.split_scenes("train") == [] and ds.split_scenes("val") == []


def test_default_options_keep_earlier_job_descriptions(dataset_dir):
    """A plain generation's recorded job has no first_scene / only_split keys, so a dataset made
    before they existed still resumes and compares equal."""
    marker = json.loads((dataset_dir / "v1.0-trainval" / "generation.json").read_text())
    assert "first_scene" not in marker["generation"]
    assert "only_split" not in marker["generation"]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"first_scene": -1}, "--first-scene must be at least 0, got -1"),
        ({"only_split": "holdout"}, "--split must be one of train, val, test, got 'holdout'"),
    ],
)
def test_bad_first_scene_or_split(options, message, tmp_path):
    with pytest.raises(UserError, match=message.replace("(", r"\(")):
        make_dataset(tmp_path / "bad", scenes=1, **options)


@pytest.mark.parametrize(
    "argv", [["--scenes", "99999999999"], ["--first-scene", "9999", "--scenes", "2"]]
)
def test_more_scenes_than_their_names_hold_are_refused_before_any_write(tmp_path, argv):
    """--scenes 99999999999 wrote .v2xsim-work/job.json, then was OOM-killed at ~17 GB building
    the list of scene indices; names are scene_%04d, so indices stop at 9999."""
    out = tmp_path / "huge"
    with pytest.raises(UserError, match="passes scene index 9999: .* must be at most 10000"):
        generate_cmd.run(_parse(*argv, "--frames", "2", "--out", str(out)))
    assert not out.exists()


def test_the_last_scene_index_a_name_holds_is_allowed(tmp_path):
    out = make_dataset(tmp_path / "last", scenes=1, first_scene=9999)
    splits = json.loads((out / "v1.0-trainval" / "splits.json").read_text())
    assert sum(splits.values(), []) == ["scene_9999"]


def test_resume_with_another_first_scene_is_refused(tmp_path):
    out = tmp_path / "killed"

    def kill(summary):
        raise Interrupted

    with pytest.raises(Interrupted):
        generate_dataset(
            SOURCE, GenerateOptions(out_dir=out, scenes=2, first_scene=2, progress=False), kill
        )
    with pytest.raises(UserError, match="first_scene"):
        make_dataset(out, scenes=2, resume=True)
    make_dataset(out, scenes=2, first_scene=2, resume=True)
    assert [s["name"] for s in V2XSim("v1.0-trainval", out).scene] == ["scene_0002", "scene_0003"]


def test_first_scene_and_split_flags_reach_the_options(monkeypatch, tmp_path, capsys):
    """The CLI hands --first-scene and --split to the generation (simulating nothing here)."""
    seen = {}

    class Result:
        out_dir, scenes_generated, seconds = tmp_path, 0, 0.0
        marker = {"scenes": 2, "frames": 0, "scans": 0, "annotations": 0}

    monkeypatch.setattr(generate_cmd, "generate_dataset", lambda s, o: seen.update(o=o) or Result)
    args = _parse(
        "--out", str(tmp_path), "--scenes", "2", "--first-scene", "100", "--split", "test"
    )
    assert generate_cmd.run(args) == 0
    assert seen["o"].first_scene == 100 and seen["o"].only_split == "test"
    assert seen["o"].scene_indices == range(100, 102)
    with pytest.raises(SystemExit):
        _parse("--split", "holdout")
    assert "invalid choice: 'holdout'" in capsys.readouterr().err


def test_output_under_a_dangling_link_is_one_clear_error(tmp_path):
    """A `data` link left pointing at a deleted folder once gave a FileExistsError traceback."""
    (tmp_path / "data").symlink_to(tmp_path / "gone")
    with pytest.raises(UserError, match="data is a link to .*gone, which does not exist"):
        make_dataset(tmp_path / "data" / "v2xsim", scenes=1)


def test_output_under_a_file_is_one_clear_error(tmp_path):
    (tmp_path / "data").write_text("not a folder")
    with pytest.raises(UserError, match="cannot create output folder"):
        make_dataset(tmp_path / "data" / "v2xsim", scenes=1)


def _tiny_scene_tables():
    """One scene of one key frame built by hand: 3 vehicles, agents 1 and 2 ride the first two."""
    import numpy as np

    from sim.geometry import se3_from_yaw
    from sim.records import STATIC_HIT_ID, AgentScan, KeyFrame, SceneInfo, VehicleState
    from v2xsim.tables import SceneTables

    def vehicle(vid, x, yaw, speed):
        return VehicleState(
            vid, "tesla.model3", np.array([x, 0.0, 0.8]), np.array([2.0, 4.5, 1.6]), yaw, speed
        )

    def agent(k, veh, hit_ids):
        pose = se3_from_yaw(veh.yaw_rad, np.array([*veh.center_global_m[:2], 0.0]))
        n = len(hit_ids)
        return AgentScan(
            k,
            veh.vehicle_id,
            pose,
            se3_from_yaw(0.0, np.array([0.0, 0.0, 1.6])),
            np.zeros((n, 5), np.float32),
            np.array(hit_ids, np.int32),
        )

    vehicles = (
        vehicle("a", 0.0, 0.7, 0.5),
        vehicle("b", 10.0, -2.0, 0.6),
        vehicle("c", 20.0, 3.0, 0.0),
    )
    s = STATIC_HIT_ID
    agents = (agent(1, vehicles[0], [1, 1, 1, 2, 2, s]), agent(2, vehicles[1], [2, s, s]))
    info = SceneInfo(0, "scene_0000", "J0", np.zeros(2), ("a", "b"), 0, {})
    tables = SceneTables(info, "town", annotation_range_m=70.0)
    tables.add_frame(KeyFrame(0, 0, vehicles, agents))
    return tables.finish()


def test_annotation_records_of_a_hand_made_frame():
    """Heading, moving/stopped (above 0.5 m/s), hit counts of all agents and visibility."""
    import numpy as np

    from sim.geometry import yaw_from_quaternion
    from v2xsim.tables import make_token

    tables = _tiny_scene_tables()
    anns = {rec["instance_token"]: rec for rec in tables["sample_annotation"]}
    by_vehicle = {inst["vehicle_id"]: anns[inst["token"]] for inst in tables["instance"]}
    assert sorted(by_vehicle) == ["a", "b", "c"]
    for vid, yaw in (("a", 0.7), ("b", -2.0), ("c", 3.0)):
        assert np.isclose(yaw_from_quaternion(by_vehicle[vid]["rotation"]), yaw, atol=1e-7)
    moving, stopped = (
        make_token("attribute", "vehicle.moving"),
        make_token("attribute", "vehicle.stopped"),
    )
    assert [by_vehicle[v]["attribute_tokens"] for v in "abc"] == [[stopped], [moving], [stopped]]
    assert [by_vehicle[v]["num_lidar_pts"] for v in "abc"] == [0, 3, 3]
    # a: its one observer (agent 2) misses it; b: agent 1 hits it; c: both agents hit it
    assert [by_vehicle[v]["visibility_token"] for v in "abc"] == ["1", "4", "4"]


def test_visibility_levels_start_at_their_lower_bounds():
    """2, 3 and 4 of 5 observers hitting a vehicle are exactly 40, 60 and 80 %: the higher level."""
    import numpy as np

    from v2xsim.tables import seen_share, visibility_token

    nobody_rides = np.zeros(5, bool)
    levels = [
        visibility_token(seen_share(np.array([1] * n + [0] * (5 - n)), nobody_rides))
        for n in range(6)
    ]
    assert levels == ["1", "1", "2", "3", "4", "4"]


def test_assign_splits_for_few_scenes_and_in_the_given_order():
    from v2xsim.tables import assign_splits

    assert assign_splits(["scene_0001"], seed=0) == {"train": ["scene_0001"], "val": [], "test": []}
    two = assign_splits(["scene_0001", "scene_0000"], seed=0)
    assert (len(two["train"]), len(two["val"]), len(two["test"])) == (1, 0, 1)
    names = [f"scene_{i:04d}" for i in range(20)][::-1]
    splits = assign_splits(names, seed=5)
    assert sorted(sum(splits.values(), [])) == sorted(names)
    assert (len(splits["val"]), len(splits["test"])) == (2, 2)
    for members in splits.values():  # each split keeps the order it was given
        assert members == [n for n in names if n in members]
    assert assign_splits(names, seed=5) == splits != assign_splits(names, seed=6)


def test_killed_while_finalizing_resumes_over_the_old_staging(dataset_dir, tmp_path, monkeypatch):
    """A kill while the tables were written into the staging folder leaves it behind, half
    full: --resume starts that folder again rather than failing on it."""
    import v2xsim.writer

    write_json_atomic = v2xsim.writer.write_json_atomic

    def killed_at_the_sample_table(path, value):
        if path.parent.name.endswith(".staging") and path.name == "sample.json":
            raise Interrupted
        write_json_atomic(path, value)

    out = tmp_path / "killed"
    monkeypatch.setattr(v2xsim.writer, "write_json_atomic", killed_at_the_sample_table)
    with pytest.raises(Interrupted):
        make_dataset(out)
    assert (out / ".v2xsim-work" / "v1.0-trainval.staging" / "scene.json").is_file()
    monkeypatch.setattr(v2xsim.writer, "write_json_atomic", write_json_atomic)
    make_dataset(out, resume=True)
    assert tree_digest(out) == tree_digest(dataset_dir)


def test_resume_and_overwrite_exclude_each_other(tmp_path):
    with pytest.raises(UserError, match="--resume and --overwrite exclude each other"):
        make_dataset(tmp_path / "out", resume=True, overwrite=True)
    assert not (tmp_path / "out").exists()


def test_marker_counts_and_provenance_files(dataset_dir):
    """The completion marker's counts are the tables' (agent scans, not the LIDAR_TOP alias),
    and every scene keeps its provenance files."""
    marker = json.loads((dataset_dir / "v1.0-trainval" / "generation.json").read_text())
    ds = V2XSim("v1.0-trainval", dataset_dir)
    scans = [sd for sd in ds.sample_data if sd["channel"] != "LIDAR_TOP"]
    assert marker["scans"] == len(scans) > marker["frames"]
    assert marker["points"] == sum(sd["num_points"] for sd in scans)
    assert marker["annotations"] == len(ds.sample_annotation)
    assert marker["splits"] == {s: len(ds.split_scenes(s)) for s in ("train", "val", "test")}
    for scene in ds.scene:
        files = sorted(p.name for p in (dataset_dir / "provenance" / scene["name"]).iterdir())
        assert files == ["config.json", "scene.json", "seed.txt"]


def test_a_scene_the_simulation_cannot_make_is_named_once(tmp_path):
    from v2xsim.writer import write_scene

    class Failing:
        town = "town"

        def __init__(self, message):
            self.message = message

        def scene(self, scene_index):
            raise RuntimeError(self.message)

    for message in ("too little traffic", "scene 7: too little traffic"):
        with pytest.raises(UserError) as info:
            write_scene(tmp_path, Failing(message), 7, 70.0)
        assert str(info.value) == "scene 7: too little traffic"


def test_run_options_and_the_town_come_from_the_flags(tmp_path):
    options = generate_cmd.generate_options(
        _parse("--workers", "2", "--no-progress", "--scenes", "3"), tmp_path
    )
    assert (options.workers, options.progress, options.scenes) == (2, False, 3)
    assert options.out_dir == tmp_path
    assert generate_cmd.generate_options(_parse(), tmp_path).progress is True
    with pytest.raises(ValueError, match="unknown town 'harbour'"):
        generate_cmd.sim_config_from_args(_parse("--town", "harbour"))


def test_synthetic_frames_keep_their_promises():
    """SyntheticSource (the tests' and the format benchmark's data): agent counts over the whole
    range, key frames 0.2 s apart and scenes apart in time, boxes on the road moving at their
    velocity, sensors on the roofs, points on the vehicles in range (never the agent's own)."""
    import numpy as np

    from sim.geometry import transform_points
    from sim.records import STATIC_HIT_ID

    source = SyntheticSource(seed=1, frames=3, vehicles=6, agents_min=2, agents_max=4, range_m=40.0)
    counts, last_end_us = set(), -1
    for scene_index in range(12):
        info, frames = source.scene(scene_index)
        counts.add(len(info.agent_vehicle_ids))
        frames = list(frames) if scene_index < 3 else []
        for f, frame in enumerate(frames):
            assert frame.timestamp_us == info.start_time_us + 200_000 * f
            for v, before in zip(frame.vehicles, frames[0].vehicles, strict=True):
                assert v.center_global_m[2] == pytest.approx(v.size_wlh_m[2] / 2)
                np.testing.assert_allclose(v.velocity_global_mps, [v.speed_mps, 0.0])
                moved = v.center_global_m - before.center_global_m
                np.testing.assert_allclose(moved, [0.2 * f * v.speed_mps, 0.0, 0.0], atol=1e-9)
            for k, scan in enumerate(frame.agents):
                ego = frame.vehicles[k]
                assert scan.vehicle_id == ego.vehicle_id == info.agent_vehicle_ids[k]
                assert scan.ego_SE3_lidar[2, 3] == pytest.approx(ego.size_wlh_m[2])
                ground = scan.points_lidar[scan.hit_ids == STATIC_HIT_ID]
                np.testing.assert_allclose(ground[:, 2], -ego.size_wlh_m[2], atol=1e-5)
                xyz = transform_points(
                    scan.global_SE3_ego @ scan.ego_SE3_lidar, scan.points_lidar[:, :3]
                )
                hit = set(scan.hit_ids.tolist()) - {STATIC_HIT_ID}
                near = {
                    i
                    for i, v in enumerate(frame.vehicles)
                    if i != k
                    and np.hypot(*(v.center_global_m[:2] - ego.center_global_m[:2])) <= 40.0
                }
                assert hit == near
                for i in hit:
                    v = frame.vehicles[i]
                    inside = np.abs(xyz[scan.hit_ids == i] - v.center_global_m)
                    assert (
                        inside <= np.array([v.size_wlh_m[1], v.size_wlh_m[0], v.size_wlh_m[2]]) / 2
                    ).all()
        if frames:
            assert info.start_time_us > last_end_us
            last_end_us = frames[-1].timestamp_us
    assert counts == {2, 3, 4}
