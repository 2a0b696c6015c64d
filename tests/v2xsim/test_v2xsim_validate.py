"""`validate` finds planted faults, and says nothing about a good dataset."""

from __future__ import annotations

import json

import pytest

from v2xsim.commands import validate as validate_cmd
from v2xsim.errors import UserError
from v2xsim.validation import validate_dataset

VERSION = "v1.0-trainval"


def _edit_table(root, name, edit):
    path = root / VERSION / f"{name}.json"
    table = json.loads(path.read_text())
    edit(table)
    path.write_text(json.dumps(table))


def _run(path, *extra) -> int:
    import argparse

    parser = argparse.ArgumentParser()
    validate_cmd.add_arguments(parser)
    return validate_cmd.run(parser.parse_args([str(path), *extra]))


def test_good_dataset_is_valid(dataset_dir, capsys):
    assert validate_dataset(dataset_dir, VERSION) == []
    assert _run(dataset_dir) == 0
    assert "valid" in capsys.readouterr().out


def test_missing_point_file(dataset_copy, capsys):
    victim = sorted((dataset_copy / "samples" / "LIDAR_TOP_id_2").iterdir())[0]
    victim.unlink()
    problems = validate_dataset(dataset_copy, VERSION)
    assert any("missing file" in p and victim.name in p for p in problems)
    assert _run(dataset_copy) == 1
    assert victim.name in capsys.readouterr().out


@pytest.mark.parametrize("deleted", [1, 22, 30])
def test_the_count_covers_the_problems_the_list_cuts(dataset_copy, capsys, deleted):
    """With 22 or 30 point files gone it said "21 problems": 20 lines and the "... and N more"
    line counted as one."""
    files = sorted((dataset_copy / "samples").glob("*/*.pcd.bin"))[:deleted]
    for f in files:
        f.unlink()
    problems = validate_dataset(dataset_copy, VERSION)
    assert problems.total == deleted and len(problems) == min(deleted, 20) + (deleted > 20)
    assert _run(dataset_copy) == 1
    noun = "problem" if deleted == 1 else "problems"
    assert f"{dataset_copy}: {deleted} {noun}\n" in capsys.readouterr().err


def test_a_file_is_not_a_dataset_folder(tmp_path):
    path = tmp_path / "bev.png"
    path.write_bytes(b"png")
    with pytest.raises(UserError, match=f"no dataset at {path} \\(not a folder\\)"):
        validate_dataset(path, VERSION)


def test_truncated_point_file(dataset_copy):
    victim = sorted((dataset_copy / "samples" / "LIDAR_TOP_id_1").iterdir())[3]
    data = victim.read_bytes()
    victim.write_bytes(data[:-20])  # one whole point short: only the recorded count shows it
    other = sorted((dataset_copy / "samples" / "LIDAR_TOP_id_1").iterdir())[4]
    other.write_bytes(other.read_bytes()[:-7])
    problems = validate_dataset(dataset_copy, VERSION)
    assert any(victim.name in p and "truncated" in p for p in problems)
    assert any(other.name in p and "truncated" in p for p in problems)


def test_dangling_token(dataset_copy):
    def edit(table):
        table[5]["ego_pose_token"] = "0" * 32

    _edit_table(dataset_copy, "sample_data", edit)
    problems = validate_dataset(dataset_copy, VERSION)
    assert any("ego_pose_token" in p and "0" * 32 in p for p in problems)


def test_nan_box(dataset_copy):
    path = dataset_copy / VERSION / "sample_annotation.json"
    table = json.loads(path.read_text())
    table[2]["translation"][1] = float("nan")
    token = table[2]["token"]
    path.write_text(json.dumps(table))  # writes NaN, as a careless tool would
    problems = validate_dataset(dataset_copy, VERSION)
    assert any(token in p and "non-finite" in p for p in problems)


def test_bad_boxes_and_poses_are_named(dataset_copy):
    ann_path = dataset_copy / VERSION / "sample_annotation.json"
    anns = json.loads(ann_path.read_text())
    anns[3]["size"][0] = 0.0
    anns[4]["rotation"] = [1.0, 1.0, 0.0, 0.0]
    ann_path.write_text(json.dumps(anns))

    def edit(table):
        table[1]["translation"][0] = float("inf")

    _edit_table(dataset_copy, "ego_pose", edit)
    ego_token = json.loads((dataset_copy / VERSION / "ego_pose.json").read_text())[1]["token"]
    problems = validate_dataset(dataset_copy, VERSION, check_points=False)
    bad = [p for p in problems if "non-positive size or non-unit rotation" in p]
    assert [anns[3]["token"] in bad[0], anns[4]["token"] in bad[1]] == [True, True]
    assert any(ego_token in p and "malformed pose" in p for p in problems)
    # a box that is not three numbers: the record-by-record checks name it and still the others
    anns[6]["translation"] = [1.0, 2.0]
    ann_path.write_text(json.dumps(anns))
    again = validate_dataset(dataset_copy, VERSION, check_points=False)
    assert any(anns[6]["token"] in p and "malformed box" in p for p in again)
    assert [p for p in again if "non-unit" in p] == bad


def test_bad_points_broken_chain_and_split(dataset_copy):
    import numpy as np

    victim = sorted((dataset_copy / "samples" / "LIDAR_TOP_id_1").iterdir())[0]
    pts = np.fromfile(victim, dtype="<f4").reshape(-1, 5)
    pts[0, 4] = 200.0  # ring out of range
    pts.tofile(victim)

    def edit_scene(table):
        table[0]["nbr_samples"] += 1

    _edit_table(dataset_copy, "scene", edit_scene)
    splits = json.loads((dataset_copy / VERSION / "splits.json").read_text())
    splits["val"].append(splits["train"][0])
    (dataset_copy / VERSION / "splits.json").write_text(json.dumps(splits))
    problems = validate_dataset(dataset_copy, VERSION)
    assert any(victim.name in p and "ring" in p for p in problems)
    assert any("nbr_samples" in p for p in problems)
    assert any("exactly one" in p for p in problems)


def test_agent_counts(dataset_copy):
    """A sample whose agent channels are all gone (only the LIDAR_TOP alias left)."""
    sample = json.loads((dataset_copy / VERSION / "sample.json").read_text())[0]
    first = sample["token"]
    keep = {sample["data"]["LIDAR_TOP"]}
    path = dataset_copy / VERSION / "sample_data.json"
    table = [
        sd
        for sd in json.loads(path.read_text())
        if sd["sample_token"] != first or sd["token"] in keep
    ]
    path.write_text(json.dumps(table))
    problems = validate_dataset(dataset_copy, VERSION)
    assert any(first in p and "0 agent channels" in p for p in problems)


def test_corrupt_json_names_the_file(dataset_copy):
    (dataset_copy / VERSION / "instance.json").write_text('[{"token": ')
    problems = validate_dataset(dataset_copy, VERSION)
    assert len(problems) == 1 and "instance.json" in problems[0] and "corrupt JSON" in problems[0]


def test_incomplete_dataset(dataset_copy):
    (dataset_copy / VERSION / "generation.json").unlink()
    assert any("incomplete" in p for p in validate_dataset(dataset_copy, VERSION))


def test_an_incomplete_dataset_with_nothing_to_resume_says_overwrite(dataset_copy):
    """Without a work folder there is no generation to resume, yet the reader said --resume."""
    from v2xsim import V2XSim

    (dataset_copy / VERSION / "generation.json").unlink()
    assert not (dataset_copy / ".v2xsim-work").exists()
    with pytest.raises(UserError, match="no interrupted generation to resume there: .*--overwrite"):
        V2XSim(VERSION, dataset_copy)


def test_missing_dataset(tmp_path):
    from v2xsim.errors import UserError

    with pytest.raises(UserError, match="no dataset"):
        validate_dataset(tmp_path / "nothing", VERSION)


def _second_scene_links_back(tables):
    first = tables["scene"][1]["first_sample_token"]
    sample = next(s for s in tables["sample"] if s["token"] == first)
    sample["prev"] = tables["scene"][0]["last_sample_token"]


def _reverse_times(tables):
    for name in ("sample", "sample_data", "ego_pose"):
        for rec in tables[name]:
            rec["timestamp"] = 10**9 - rec["timestamp"]


def _times_in_seconds(tables):
    for name in ("sample", "sample_data", "ego_pose"):
        for rec in tables[name]:
            rec["timestamp"] = rec["timestamp"] / 1e6


def _first_annotation_moved(tables):
    inst = next(i for i in tables["instance"] if i["nbr_annotations"] > 2)
    first = next(
        a for a in tables["sample_annotation"] if a["token"] == inst["first_annotation_token"]
    )
    inst["first_annotation_token"] = first["next"]


def _agent_reads_another_agents_file(tables):
    by_sample = {}
    for sd in tables["sample_data"]:
        if "/LIDAR_TOP_id_" in sd["filename"]:
            by_sample.setdefault(sd["sample_token"], []).append(sd)
    records = next(
        r for r in by_sample.values() if len({x["filename"].split("/")[1] for x in r}) > 1
    )
    records.sort(key=lambda sd: sd["filename"])
    records[-1]["filename"] = records[0]["filename"]
    records[-1]["num_points"] = records[0]["num_points"]


def _chain_jumps_channel(tables):
    channel = {}
    sensors = {s["token"]: s["channel"] for s in tables["sensor"]}
    cs = {c["token"]: sensors[c["sensor_token"]] for c in tables["calibrated_sensor"]}
    for sd in tables["sample_data"]:
        channel[sd["token"]] = cs[sd["calibrated_sensor_token"]]
    index = {sd["token"]: sd for sd in tables["sample_data"]}
    a = next(
        sd
        for sd in tables["sample_data"]
        if channel[sd["token"]] == "LIDAR_TOP_id_1" and sd["next"]
    )
    b = next(
        sd
        for sd in tables["sample_data"]
        if channel[sd["token"]] == "LIDAR_TOP_id_2"
        and sd["prev"]
        and sd["sample_token"] == index[a["next"]]["sample_token"]
    )
    index[a["next"]]["prev"], index[b["prev"]]["next"] = b["prev"], a["next"]
    a["next"], b["prev"] = b["token"], a["token"]


def _ego_pose_scaled(tables):
    tables["ego_pose"][3]["rotation"] = [2 * q for q in tables["ego_pose"][3]["rotation"]]


def _negative_count(tables):
    tables["sample_annotation"][4]["num_lidar_pts"] = -5


def _string_count(tables):
    tables["sample_annotation"][4]["num_lidar_pts"] = "12"


def _string_key_frame(tables):
    tables["sample_data"][2]["is_key_frame"] = "false"


def _sizes_swapped(tables):
    for ann in tables["sample_annotation"]:
        ann["size"] = [ann["size"][1], ann["size"][0], ann["size"][2]]


def _one_sample_with_too_many_agents(tables):
    """The synthetic source has 2-3 agents a sample: one sample's agent channels cut to one."""
    sample = tables["sample"][0]
    cut = sorted(k for k in sample["data"] if k.startswith("LIDAR_TOP_id_"))[1:]
    gone = {sample["data"][k] for k in cut}
    for sd in tables["sample_data"]:
        if sd["token"] in gone:
            sd["is_key_frame"] = False  # kept in the table (no dangling chain), not a key frame
    for k in cut:
        del sample["data"][k]


def _vehicle_ids_cut(tables):
    tables["scene"][0]["agent_vehicle_ids"] = tables["scene"][0]["agent_vehicle_ids"][:-1]


def _next_does_not_point_back(tables):
    ann = next(a for a in tables["sample_annotation"] if a["next"] and a["prev"])
    nxt = next(a for a in tables["sample_annotation"] if a["token"] == ann["next"])
    nxt["prev"] = ann["prev"]


def _two_samples_at_one_time(tables):
    first, second = tables["sample"][0], tables["sample"][1]
    assert first["next"] == second["token"]
    for name in ("sample_data", "ego_pose"):
        for rec in tables[name]:
            if rec["timestamp"] == second["timestamp"]:
                rec["timestamp"] = first["timestamp"]
    second["timestamp"] = first["timestamp"]


def _ego_pose_of_another_time(tables):
    tables["ego_pose"][0]["timestamp"] += 1


def _count_minus_one(tables):
    tables["sample_annotation"][4]["num_lidar_pts"] = -1


def _count_as_true(tables):
    tables["instance"][0]["nbr_annotations"] = True


CORRUPTIONS = {
    "a scene's first sample has a prev": (
        _second_scene_links_back,
        "first_sample_token has a prev",
    ),
    "timestamps reversed": (_reverse_times, "do not rise"),
    "timestamps in seconds": (_times_in_seconds, "timestamp"),
    "first annotation moved": (_first_annotation_moved, "nbr_annotations"),
    "an agent reads another agent's file": (_agent_reads_another_agents_file, "is not in samples/"),
    "a chain jumps channels": (_chain_jumps_channel, "next is on channel"),
    "a non-unit ego pose": (_ego_pose_scaled, "not a unit quaternion"),
    "a negative count": (_negative_count, "num_lidar_pts -5"),
    "a count as a string": (_string_count, "num_lidar_pts '12'"),
    "a key frame flag as a string": (_string_key_frame, "is_key_frame 'false'"),
    "sizes as (l, w, h)": (_sizes_swapped, "width > length"),
    "a sample outside the agents range": (_one_sample_with_too_many_agents, "agent channels"),
    "a scene's samples with other agents": (_one_sample_with_too_many_agents, "different agents"),
    "a scene's vehicle ids one short": (_vehicle_ids_cut, "agent_vehicle_ids"),
    "a next whose prev does not point back": (_next_does_not_point_back, "does not point back"),
    "two samples at one time": (_two_samples_at_one_time, "do not rise"),
    "an ego pose of another time": (_ego_pose_of_another_time, "ego_pose has another timestamp"),
    "a count of -1": (_count_minus_one, "num_lidar_pts -1 is not an integer >= 0"),
    "a count as true": (_count_as_true, "nbr_annotations True is not an integer >= 0"),
}


@pytest.mark.parametrize("name", list(CORRUPTIONS))
def test_validate_names_each_corruption_it_used_to_pass(dataset_copy, name):
    """Each of these passed as valid before session 55 (and the devkit loads every one)."""
    table_names = (
        "scene",
        "sample",
        "sample_data",
        "ego_pose",
        "instance",
        "sample_annotation",
        "sensor",
        "calibrated_sensor",
    )
    root = dataset_copy / VERSION
    tables = {t: json.loads((root / f"{t}.json").read_text()) for t in table_names}
    edit, words = CORRUPTIONS[name]
    edit(tables)
    for t, table in tables.items():
        (root / f"{t}.json").write_text(json.dumps(table))
    problems = validate_dataset(dataset_copy, VERSION, check_points=False)
    assert any(words in line for line in problems), list(problems)


def test_a_marker_of_another_run_and_a_broken_map_are_named(dataset_copy):
    marker = dataset_copy / VERSION / "generation.json"
    data = json.loads(marker.read_text())
    data["scenes"] += 1
    marker.write_text(json.dumps(data))
    (map_record,) = json.loads((dataset_copy / VERSION / "map.json").read_text())
    (dataset_copy / map_record["filename"]).write_bytes(b"not a picture")
    problems = validate_dataset(dataset_copy, VERSION, check_points=False)
    assert any("generation.json: scenes" in line for line in problems), list(problems)
    assert any("is not an image" in line for line in problems), list(problems)


@pytest.mark.parametrize("version", ["../data", "a/b", "..", ""])
def test_a_path_as_the_version_is_refused_as_info_and_generate_do(dataset_dir, version):
    """`validate ds --version ../ds` listed 14 "missing file" problems (it looked in the
    dataset's parent) where `info` and `generate` refuse the name."""
    with pytest.raises(UserError, match=f"version {version!r} is not a version name like "):
        validate_dataset(dataset_dir, version)


@pytest.mark.parametrize(
    ("name", "field"), [("sensor", "channel"), ("sample_data", "calibrated_sensor_token")]
)
def test_a_scan_of_no_known_channel_is_a_problem_not_a_crash(dataset_copy, name, field):
    """A sensor without its channel (or a scan without its calibrated sensor) gave an
    AttributeError traceback from the agent count; `info` points users here for such damage."""
    _edit_table(dataset_copy, name, lambda t: [r.pop(field) for r in t])
    assert validate_dataset(dataset_copy, VERSION, check_points=False).total > 0


def test_bad_point_values_and_a_split_of_an_unknown_scene(dataset_copy):
    """Ring = channels (the default 128 here) or not a whole number, a negative intensity and a
    split naming a scene the table lacks are each named."""
    import numpy as np

    files = sorted((dataset_copy / "samples" / "LIDAR_TOP_id_1").iterdir())[:3]
    for victim, (column, value) in zip(files, ((4, 128.0), (4, 2.5), (3, -0.1)), strict=True):
        pts = np.fromfile(victim, dtype="<f4").reshape(-1, 5)
        pts[0, column] = value
        pts.tofile(victim)
    splits = json.loads((dataset_copy / VERSION / "splits.json").read_text())
    splits["test"].append("scene_0099")
    (dataset_copy / VERSION / "splits.json").write_text(json.dumps(splits))
    problems = validate_dataset(dataset_copy, VERSION)
    assert sorted(problems) == sorted(
        [
            f"samples/LIDAR_TOP_id_1/{files[0].name}: ring values outside 0..127 or not integers",
            f"samples/LIDAR_TOP_id_1/{files[1].name}: ring values outside 0..127 or not integers",
            f"samples/LIDAR_TOP_id_1/{files[2].name}: intensity outside [0, 1]",
            "splits.json: scene 'scene_0099' is not in the scene table",
        ]
    )


def test_the_cut_line_counts_the_lines_left_out(dataset_copy):
    for f in sorted((dataset_copy / "samples").glob("*/*.pcd.bin"))[:23]:
        f.unlink()
    problems = validate_dataset(dataset_copy, VERSION)
    assert problems[-1] == "... and 3 more file problems"


@pytest.mark.parametrize("key", ["frames", "scans", "annotations"])
def test_each_marker_count_is_checked(dataset_copy, key):
    marker = dataset_copy / VERSION / "generation.json"
    data = json.loads(marker.read_text())
    data[key] -= 1
    marker.write_text(json.dumps(data))
    problems = validate_dataset(dataset_copy, VERSION, check_points=False)
    assert list(problems) == [
        f"generation.json: {key} {data[key]} but the tables hold {data[key] + 1}"
    ]


def test_no_points_checks_the_sizes_and_not_the_values(dataset_copy, capsys):
    import numpy as np

    victim = sorted((dataset_copy / "samples" / "LIDAR_TOP_id_1").iterdir())[0]
    pts = np.fromfile(victim, dtype="<f4").reshape(-1, 5)
    pts[0, 0] = np.nan  # same size, a bad value
    pts.tofile(victim)
    assert _run(dataset_copy, "--no-points") == 0
    assert _run(dataset_copy) == 1
    assert f"{victim.name}: non-finite values" in capsys.readouterr().out


MISTYPED = [
    ("sample", "anns", None, "anns None is not a list of strings"),
    ("sample", "data", [], "data [] is not an object of strings to strings"),
    ("sample", "token", ["t"], "sample record 0: token ['t'] is not a string"),
    ("sample_annotation", "attribute_tokens", None, "attribute_tokens None is not a list"),
    ("sample_data", "calibrated_sensor_token", ["x"], "calibrated_sensor_token ['x'] is not a"),
    ("calibrated_sensor", "sensor_token", ["x"], "sensor_token ['x'] is not a string"),
    ("map", "log_tokens", None, "log_tokens None is not a list of strings"),
    ("scene", "name", ["x"], "name ['x'] is not a string"),
    ("scene", "log_token", ["x"], "log_token ['x'] is not a string"),
    ("sensor", "channel", None, "channel None is not a string"),
    ("sample_data", "num_points", [1], "num_points [1] is not an integer >= 0"),
    ("sample", "anns", "missing", "no anns field"),
]


@pytest.mark.parametrize(("table", "field", "value", "words"), MISTYPED)
def test_a_mistyped_field_is_a_problem_not_a_crash(
    dataset_copy, capsys, table, field, value, words
):
    """Each of these made `validate` end in a TypeError or AttributeError traceback (session 63):
    the checks index by, hash and iterate those fields."""

    def edit(records):
        if value == "missing":
            del records[0][field]
        else:
            records[0][field] = value

    _edit_table(dataset_copy, table, edit)
    problems = validate_dataset(dataset_copy, VERSION, check_points=False)
    assert any(words in line for line in problems), list(problems)
    assert _run(dataset_copy) == 1
    assert "Traceback" not in capsys.readouterr().err
