"""`v2xsim info`, `render`, and one-line errors on bad input."""

from __future__ import annotations

import argparse
import importlib.util
import json

import pytest
from PIL import Image

from v2xsim import V2XSim
from v2xsim.commands import info as info_cmd
from v2xsim.commands import render as render_cmd
from v2xsim.errors import UserError
from v2xsim.summary import summarise


def _run(module, *argv: str) -> int:
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return module.run(parser.parse_args(list(argv)))


def test_info(dataset_dir, capsys):
    assert _run(info_cmd, str(dataset_dir), "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    ds = V2XSim("v1.0-trainval", dataset_dir)
    assert doc["scenes"] == 4 and doc["frames"] == len(ds.sample)
    assert doc["scans"] == sum(len(ds.sample_agents(s["token"])) for s in ds.sample)
    assert doc["annotations"] == len(ds.sample_annotation)
    assert sum(doc["scenes_per_split"].values()) == 4
    assert doc["disk_bytes"] > sum(sd["num_points"] * 20 for sd in ds.sample_data) // 2
    assert _run(info_cmd, str(dataset_dir)) == 0
    text = capsys.readouterr().out
    assert "scenes" in text and "points/scan" in text and "MiB" in text
    assert summarise(ds).points_per_scan_min > 0


def test_render(dataset_dir, tmp_path):
    ds = V2XSim("v1.0-trainval", dataset_dir)
    out = tmp_path / "bev.png"
    assert (
        _run(render_cmd, str(dataset_dir), "--sample", ds.sample[3]["token"], "--out", str(out))
        == 0
    )
    with Image.open(out) as img:
        assert img.size[0] > 300
        pixels = img.convert("RGB").getcolors(maxcolors=1 << 20)
    assert len(pixels) > 10  # points in several colours, boxes, axes
    with pytest.raises(UserError, match="no sample"):
        _run(render_cmd, str(dataset_dir), "--sample", "f" * 32, "--out", str(out))
    by_index = tmp_path / "bev3.png"
    assert _run(render_cmd, str(dataset_dir), "--sample", "3", "--out", str(by_index)) == 0
    assert by_index.read_bytes() == out.read_bytes()  # index 3 is the token drawn above
    n = len(ds.sample)
    with pytest.raises(
        UserError, match=f"--sample {n}: .* has {n} samples \\(indices 0-{n - 1}\\)"
    ):
        _run(render_cmd, str(dataset_dir), "--sample", str(n), "--out", str(out))


@pytest.mark.parametrize("range_m", ["0", "-5", "nan", "inf"])
def test_render_refuses_a_picture_of_no_width(dataset_dir, tmp_path, range_m):
    """--range-m 0 or below drew an empty (or mirrored) picture and exited 0; inf reached
    matplotlib ("Axis limits cannot be NaN or Inf", session 63)."""
    out = tmp_path / "bev.png"
    with pytest.raises(UserError, match=f"--range-m {float(range_m)}: must be a finite number > 0"):
        _run(render_cmd, str(dataset_dir), "--range-m", range_m, "--out", str(out))
    assert not out.exists()


def test_render_refuses_a_folder_or_another_format_and_leaves_nothing(dataset_dir, tmp_path):
    """--out at a folder raised IsADirectoryError and left a `.NAME.tmp-PID` beside it; a
    .jpg name got PNG bytes."""
    folder = tmp_path / "pictures"
    folder.mkdir()
    with pytest.raises(UserError, match=f"--out {folder} is a folder"):
        _run(render_cmd, str(dataset_dir), "--out", str(folder))
    for name in ("bev.jpg", "bev"):
        with pytest.raises(UserError, match="the picture is a PNG; give a name ending in .png"):
            _run(render_cmd, str(dataset_dir), "--out", str(tmp_path / name))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pictures"]


def test_a_failed_atomic_write_leaves_no_temporary_file(tmp_path):
    from v2xsim.files import write_bytes_atomic

    target = tmp_path / "taken"
    target.mkdir()  # os.replace cannot put a file over a folder
    with pytest.raises(OSError):
        write_bytes_atomic(target, b"data")
    assert [p.name for p in tmp_path.iterdir()] == ["taken"]


def test_corrupt_table_is_one_clear_error(dataset_copy):
    (dataset_copy / "v1.0-trainval" / "scene.json").write_text("[{]")
    with pytest.raises(UserError, match=r"corrupt JSON in .*scene\.json"):
        _run(info_cmd, str(dataset_copy))


def test_missing_dataset(tmp_path):
    with pytest.raises(UserError, match="no dataset"):
        _run(info_cmd, str(tmp_path / "none"))


@pytest.mark.skipif(
    importlib.util.find_spec("benchmark.command") is None,
    reason="the CLI also imports benchmark.command (another package), not there yet",
)
def test_cli_prints_one_line_errors(dataset_dir, tmp_path, capsys):
    from v2xsim.cli import main

    assert main(["info", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no dataset" in err[0]
    assert main(["generate", "--agents", "6-2", "--out", str(tmp_path / "g")]) == 2
    assert "must not exceed" in capsys.readouterr().err
    assert main(["validate", str(dataset_dir)]) == 0


def test_a_folder_given_as_the_version_is_named_as_such(tmp_path):
    """V2XSim("/some/dataset") took the folder as the version and blamed data/v2xsim for a
    missing generation.json under the folder; the version is the first argument, as NuScenes."""
    from v2xsim import V2XSim

    with pytest.raises(UserError, match=r"version '.*none' is not a version name like "):
        V2XSim(str(tmp_path / "none"))
    with pytest.raises(UserError, match="no dataset at"):
        V2XSim(dataroot=tmp_path / "none")


def test_a_reader_that_leaves_the_pipe_early_is_no_error(dataset_dir):
    """`v2xsim info | head -3` ended in a BrokenPipeError traceback (session 55)."""
    import subprocess
    import sys

    command = [sys.executable, "-m", "v2xsim", "info", str(dataset_dir)]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before a line is written (imports take longer)
    err = proc.stderr.read()
    assert proc.wait() == 0, err
    assert "Traceback" not in err and "Broken pipe" not in err


def test_render_under_a_file_is_one_line(dataset_dir, tmp_path):
    """`render --out afile/r.png` with `afile` a file was a FileExistsError traceback."""
    (tmp_path / "afile").write_text("not a folder")
    with pytest.raises(UserError, match=r"cannot create output folder .*afile: a file is there"):
        _run(render_cmd, str(dataset_dir), "--out", str(tmp_path / "afile" / "r.png"))
    with pytest.raises(UserError, match=r"afile/sub: .*afile is a file, not a folder"):
        _run(render_cmd, str(dataset_dir), "--out", str(tmp_path / "afile" / "sub" / "r.png"))


def _drop(field: str):
    return lambda table: [{k: v for k, v in rec.items() if k != field} for rec in table]


#: (table, damage); `render` reads no splits, so that one is `info`'s alone
_DAMAGE = {
    "scene": lambda table: [],  # the audit's case: KeyError 'scene_0000'
    "splits": lambda table: [],  # AttributeError
    "sensor": _drop("channel"),
    "sample": _drop("next"),
    "sample_annotation": _drop("num_lidar_pts"),
    "instance": lambda table: [1, 2],  # TypeError
}


@pytest.mark.parametrize(
    ("module", "name"),
    [(info_cmd, name) for name in _DAMAGE]
    + [(render_cmd, name) for name in _DAMAGE if name != "splits"],
    ids=lambda v: v if isinstance(v, str) else v.__name__.rsplit(".", 1)[-1],
)
def test_a_damaged_table_is_one_line_that_points_to_validate(dataset_copy, tmp_path, module, name):
    """`info` / `render` on a table damaged so (a record without a key, a list of no records)
    ended in a KeyError / TypeError / AttributeError traceback; `validate` names the damage."""
    path = dataset_copy / "v1.0-trainval" / f"{name}.json"
    path.write_text(json.dumps(_DAMAGE[name](json.loads(path.read_text()))))
    argv = [str(dataset_copy)] + (["--out", str(tmp_path / "bev.png")] * (module is render_cmd))
    with pytest.raises(
        UserError,
        match=f"dataset at {dataset_copy} is damaged .*run `v2xsim validate {dataset_copy}`",
    ):
        _run(module, *argv)


def test_info_on_a_file_says_it_is_not_a_folder(tmp_path):
    """It said "(directory does not exist)" of a file that exists; validate says "not a folder"."""
    (tmp_path / "afile").write_text("")
    with pytest.raises(UserError, match=r"no dataset at .*afile \(not a folder\)"):
        _run(info_cmd, str(tmp_path / "afile"))


_NEEDS_BENCH = pytest.mark.skipif(
    importlib.util.find_spec("benchmark.command") is None,
    reason="the CLI also imports benchmark.command (another package), not there yet",
)


@_NEEDS_BENCH
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["generate", "--scenes", "1.5"], "argument --scenes: invalid int value: '1.5'"),
        (["generate", "--resume", "--overwrite"], "argument --overwrite: not allowed with"),
        (["bench", "disconet", "--eval-split", "train"], "argument --eval-split: invalid choice"),
        (["info", "--bogus"], "unrecognized arguments: --bogus"),
        (["frob"], "argument COMMAND: invalid choice: 'frob'"),
    ],
)
def test_argparse_errors_are_one_line(argv, message, capsys):
    """Each printed the whole usage block (17 lines for generate) before the error."""
    from v2xsim.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2  # argparse's status
    err = capsys.readouterr().err.splitlines()
    prog = "v2xsim" if argv[0] == "frob" else f"v2xsim {argv[0]}"
    assert len(err) == 1 and err[0].startswith(f"{prog}: error: {message}"), err
    assert err[0].endswith(f"(see {prog} --help)")


@_NEEDS_BENCH
def test_help_is_still_argparse_help(capsys):
    """The one-line errors leave `--help` as a plain argparse parser prints it."""
    from v2xsim.cli import SUBCOMMANDS, main
    from v2xsim.commands import generate as generate_cmd

    with pytest.raises(SystemExit) as exit_info:
        main(["generate", "--help"])
    assert exit_info.value.code == 0
    help_text = SUBCOMMANDS["generate"][1]
    plain = argparse.ArgumentParser(prog="v2xsim generate", description=help_text)
    generate_cmd.add_arguments(plain)
    assert capsys.readouterr().out == plain.format_help()


def test_an_interrupted_atomic_write_keeps_the_old_file_and_no_temporary(tmp_path):
    """A writer that fails or is interrupted (KeyboardInterrupt, not an Exception) half-way
    leaves the old bytes and nothing else."""
    from v2xsim.files import atomic_output, write_bytes_atomic

    target = tmp_path / "table.json"
    write_bytes_atomic(target, b"old")
    for error in (RuntimeError, KeyboardInterrupt):
        with pytest.raises(error), atomic_output(target) as f:
            f.write(b"half of the new")
            raise error()
        assert target.read_bytes() == b"old"
        assert [p.name for p in tmp_path.iterdir()] == ["table.json"]


def test_point_files_round_trip_and_bad_ones_are_one_line_errors(tmp_path):
    import numpy as np

    from v2xsim.files import read_json, read_points, write_points

    points = np.arange(15, dtype=np.float32).reshape(3, 5)
    write_points(tmp_path / "a.pcd.bin", points)
    np.testing.assert_array_equal(read_points(tmp_path / "a.pcd.bin"), points)
    with pytest.raises(ValueError, match=r"\(N, 5\)"):
        write_points(tmp_path / "b.pcd.bin", np.zeros((3, 4), np.float32))
    (tmp_path / "c.pcd.bin").write_bytes(points.tobytes()[:-4])
    with pytest.raises(UserError, match="truncated point file .*c.pcd.bin: 56 bytes"):
        read_points(tmp_path / "c.pcd.bin")
    with pytest.raises(UserError, match="missing point file"):
        read_points(tmp_path / "none.pcd.bin")
    with pytest.raises(UserError, match="missing file .*none.json"):
        read_json(tmp_path / "none.json")
    (tmp_path / "latin1.json").write_bytes(b'["caf\xe9"]')
    with pytest.raises(UserError, match="corrupt JSON in .*latin1.json"):
        read_json(tmp_path / "latin1.json")


def test_info_counts_are_the_tables_counts(dataset_copy, capsys):
    """Every figure of `info --json` recounted from the tables; the text says the same."""
    import numpy as np

    from v2xsim.summary import disk_bytes

    dataset_dir = dataset_copy
    path = dataset_dir / "v1.0-trainval" / "sample_annotation.json"
    table = json.loads(path.read_text())
    table[0]["num_lidar_pts"] = 0  # one vehicle no point hit
    path.write_text(json.dumps(table))
    ds = V2XSim("v1.0-trainval", dataset_dir)
    assert _run(info_cmd, str(dataset_dir), "--json") == 0
    doc = json.loads(capsys.readouterr().out)
    scans = [sd for sd in ds.sample_data if sd["channel"].startswith("LIDAR_TOP_id_")]
    assert len(scans) < len(ds.sample_data)  # the LIDAR_TOP alias is no scan
    points = np.array([sd["num_points"] for sd in scans])
    agents: dict[str, int] = {}
    for sample in ds.sample:
        n = str(len(ds.sample_agents(sample["token"])))
        agents[n] = agents.get(n, 0) + 1
    frames = {
        s: sum(r["nbr_samples"] for r in ds.split_scenes(s)) for s in ("train", "val", "test")
    }
    with_points = sum(a["num_lidar_pts"] > 0 for a in ds.sample_annotation)
    assert 0 < with_points < len(ds.sample_annotation)
    assert doc["scans"] == len(scans)
    assert doc["agents_per_sample"] == agents and len(agents) > 1
    assert doc["frames_per_split"] == frames and sum(frames.values()) == len(ds.sample)
    assert doc["annotations_with_points"] == with_points
    assert doc["instances"] == len(ds.instance) != len(ds.scene)
    assert doc["points_per_scan_mean"] == pytest.approx(points.mean())
    assert (doc["points_per_scan_min"], doc["points_per_scan_max"]) == (points.min(), points.max())
    assert doc["seed"] == 3 and doc["town"] == "synthetic"
    assert doc["disk_bytes"] == disk_bytes(dataset_dir)
    assert _run(info_cmd, str(dataset_dir)) == 0
    text = capsys.readouterr().out
    assert f"scans        {len(scans)}\n" in text
    assert f"annotations  {len(ds.sample_annotation)} ({with_points} hit by >= 1 point;" in text
    assert f"disk size    {doc['disk_bytes'] / 2**20:.1f} MiB" in text
    assert f"max {points.max()}" in text


def test_info_text_gives_the_size_in_mebibytes(dataset_dir):
    import dataclasses

    summary = summarise(V2XSim("v1.0-trainval", dataset_dir))
    lines = dataclasses.replace(summary, disk_bytes=3 * 2**20).lines()
    assert lines[-1] == "disk size    3.0 MiB"


def _drawn(monkeypatch, dataset_dir, tmp_path, *argv: str):
    """Run `render` and hand back the figure it drew (matplotlib's, before it is closed)."""
    import matplotlib.pyplot as plt

    figures = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig: (figures.append(fig), close(fig)))
    out = tmp_path / "bev.png"
    assert _run(render_cmd, str(dataset_dir), *argv, "--out", str(out)) == 0
    assert out.is_file()
    (figure,) = figures
    return figure.axes[0]


def test_render_draws_every_agent_in_the_reference_agents_frame(dataset_dir, tmp_path, monkeypatch):
    import numpy as np

    ds = V2XSim("v1.0-trainval", dataset_dir)
    sample = next(s for s in ds.sample if len(ds.sample_agents(s["token"])) >= 3)
    token = sample["token"]
    agents = ds.sample_agents(token)
    index = str(ds.sample.index(sample))
    ax = _drawn(monkeypatch, dataset_dir, tmp_path, "--sample", index, "--range-m", "30")
    assert ax.get_xlim() == (-30.0, 30.0) and ax.get_ylim() == (-30.0, 30.0)
    assert ax.get_xlabel() == f"x (m, agent {agents[0]} LiDAR frame)"  # default: the lowest
    ref = agents[1]
    ax = _drawn(monkeypatch, dataset_dir, tmp_path, "--sample", index, "--agent", str(ref))
    assert ax.get_xlabel() == f"x (m, agent {ref} LiDAR frame)"
    crosses = [line for line in ax.lines if line.get_marker() == "x"]
    assert len(crosses) == len(agents)
    for k, cross in zip(agents, crosses, strict=True):  # each sensor where T(k -> ref) puts it
        T = ds.lidar_i_SE3_lidar_j(token, ref, k)
        np.testing.assert_allclose([cross.get_xdata()[0], cross.get_ydata()[0]], T[:2, 3])
    (scatter,) = [c for c in ax.collections if c.get_label() == f"agent {agents[-1]}"]
    T = ds.lidar_i_SE3_lidar_j(token, ref, agents[-1])
    expected = ds.agent_points(token, agents[-1])[:, :3] @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(scatter.get_offsets(), expected[:, :2], atol=1e-4)
    # every annotated vehicle is a box, the agents' own (the reference's too) drawn thick
    thick = [line for line in ax.lines if line.get_linewidth() == 2.0]
    assert len(thick) == len(agents)
    none = tmp_path / "none.png"
    with pytest.raises(ValueError, match=f"agent 9 not in sample {token}"):
        _run(render_cmd, str(dataset_dir), "--sample", index, "--agent", "9", "--out", str(none))
    assert not none.exists()


def test_render_without_sample_draws_the_first_sample(dataset_dir, tmp_path):
    first, default = tmp_path / "first.png", tmp_path / "default.png"
    assert _run(render_cmd, str(dataset_dir), "--sample", "0", "--out", str(first)) == 0
    assert _run(render_cmd, str(dataset_dir), "--out", str(default)) == 0
    assert default.read_bytes() == first.read_bytes()


def test_damage_names_the_version_to_validate_and_reads_as_a_sentence(tmp_path):
    from v2xsim.commands import damage_as_user_error

    with pytest.raises(UserError) as caught, damage_as_user_error(tmp_path, "v1.0-mini"):
        raise KeyError("scene scene_0003 not found")
    message = str(caught.value)
    assert "(KeyError: scene scene_0003 not found); run " in message
    assert message.endswith(
        f"`v2xsim validate {tmp_path} --version v1.0-mini` to list its problems"
    )
    with pytest.raises(UserError, match=r"\(KeyError: 'scene_0003'\)"):
        with damage_as_user_error(tmp_path, "v1.0-trainval"):
            raise KeyError("scene_0003")


@_NEEDS_BENCH
def test_cli_exit_statuses(dataset_copy, tmp_path, capsys, monkeypatch):
    """A failed validate exits 1 through the CLI, a library ValueError is one line and 2, an
    interrupted command 130, and no command at all is argparse's one-line error."""
    from v2xsim.cli import main

    next((dataset_copy / "samples" / "LIDAR_TOP_id_1").iterdir()).unlink()
    assert main(["validate", str(dataset_copy)]) == 1
    capsys.readouterr()
    assert main(["generate", "--town", "harbour", "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("v2xsim generate: error: unknown town 'harbour'")

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(info_cmd, "run", interrupted)
    assert main(["info", str(dataset_copy)]) == 130
    assert "v2xsim info: interrupted (resume with --resume)" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main([])
    assert exit_info.value.code == 2
    assert "the following arguments are required: COMMAND" in capsys.readouterr().err


def test_an_empty_thread_count_is_unset_and_the_error_stays_one_line(tmp_path):
    """`OMP_NUM_THREADS= v2xsim bench nosuch` printed libgomp's "Invalid value for environment
    variable OMP_NUM_THREADS" above the one-line error when torch loaded (session 65)."""
    import os
    import subprocess
    import sys

    from v2xsim.cli import drop_empty_thread_count

    for value, kept in (("", False), ("  ", False), ("2", True)):
        environ = {"OMP_NUM_THREADS": value, "HOME": "/x"}
        drop_empty_thread_count(environ)
        assert ("OMP_NUM_THREADS" in environ) == kept and environ["HOME"] == "/x"
    env = {**os.environ, "OMP_NUM_THREADS": ""}
    command = [sys.executable, "-m", "v2xsim", "bench", "nosuch", "--data", str(tmp_path)]
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [done.stderr.strip()], done.stderr
    assert done.stderr.startswith("v2xsim bench: error: unknown method 'nosuch'")
