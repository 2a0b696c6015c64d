"""Generation is deterministic, parallel = serial, and kill + --resume = an uninterrupted run."""

from __future__ import annotations

import argparse
import json
import re

import pytest
from v2xsim_fixtures import SCENES, SOURCE, make_dataset, tree_digest

from v2xsim import V2XSim
from v2xsim.commands import generate as generate_cmd
from v2xsim.errors import UserError
from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SyntheticSource
from v2xsim.validation import validate_dataset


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
    assert not (out / "v1.0-trainval").exists()
    with pytest.raises(UserError, match="incomplete"):
        V2XSim("v1.0-trainval", out)
    assert any("incomplete" in p for p in validate_dataset(out, "v1.0-trainval"))
    with pytest.raises(UserError, match="not empty"):
        make_dataset(out)
    with pytest.raises(UserError, match="differ"):
        make_dataset(out, scenes=SCENES + 1, resume=True)

    calls = []
    generate_dataset(
        SOURCE,
        GenerateOptions(out_dir=out, scenes=SCENES, progress=False, resume=True),
        lambda s: calls.append(s.scene_index),
    )
    assert sorted(calls) == [2, 3]  # the complete scenes were kept
    assert tree_digest(out) == tree_digest(dataset_dir)
    # resuming a complete dataset changes nothing, and must be asked with the same options
    make_dataset(out, resume=True)
    assert tree_digest(out) == tree_digest(dataset_dir)
    with pytest.raises(UserError, match="differ from the dataset"):
        make_dataset(out, scenes=SCENES - 1, resume=True)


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


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    generate_cmd.add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(
    "text, message",
    [("6-2", "must not exceed"), ("1-9", "within 1-5"), ("0-3", "within 1-5"), ("a-b", "LOW-HIGH")],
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
