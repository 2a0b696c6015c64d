"""The official nuscenes-devkit reads a generated dataset unchanged."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from nuscenes.nuscenes import NuScenes  # noqa: E402
from nuscenes.utils.data_classes import LidarPointCloud  # noqa: E402

from v2xsim import V2XSim  # noqa: E402


def test_devkit_loads_every_table(dataset_dir):
    nusc = NuScenes(version="v1.0-trainval", dataroot=str(dataset_dir), verbose=False)
    ours = V2XSim("v1.0-trainval", dataset_dir)
    assert len(nusc.scene) == len(ours.scene) == 4
    for table in ours.table_names:
        assert len(getattr(nusc, table)) == len(getattr(ours, table)), table
    sample = nusc.sample[0]
    channels = sorted(ch for ch in sample["data"] if ch.startswith("LIDAR_TOP_id_"))
    assert channels == [f"LIDAR_TOP_id_{k}" for k in ours.sample_agents(sample["token"])]
    assert "LIDAR_TOP" in sample["data"]
    assert len(sample["anns"]) > 0
    ann = nusc.get("sample_annotation", sample["anns"][0])
    assert ann["category_name"].startswith("vehicle.")
    log = nusc.get("log", nusc.scene[0]["log_token"])
    assert nusc.get("map", log["map_token"])["mask"].mask().max() == 255


def test_devkit_reads_every_point_file(dataset_dir):
    nusc = NuScenes(version="v1.0-trainval", dataroot=str(dataset_dir), verbose=False)
    for sd in nusc.sample_data:
        pc = LidarPointCloud.from_file(str(dataset_dir / sd["filename"]))
        assert pc.points.shape == (4, sd["num_points"])
        assert np.isfinite(pc.points).all()


def test_devkit_boxes_match_reader(dataset_dir):
    """The devkit's boxes in a channel's sensor frame are our AgentBoxes (plus the agent itself)."""
    nusc = NuScenes(version="v1.0-trainval", dataroot=str(dataset_dir), verbose=False)
    ours = V2XSim("v1.0-trainval", dataset_dir)
    token = ours.sample[2]["token"]
    for k in ours.sample_agents(token):
        _, boxes, _ = nusc.get_sample_data(nusc.get("sample", token)["data"][f"LIDAR_TOP_id_{k}"])
        mine = {b.token: b for b in ours.agent_boxes(token, k, include_self=True)}
        assert len(boxes) == len(mine)
        for box in boxes:
            np.testing.assert_allclose(box.center, mine[box.token].center_m, atol=1e-6)
            assert abs(box.orientation.yaw_pitch_roll[0] - mine[box.token].yaw_rad) < 1e-6


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_devkit_renders_an_agent_channel(dataset_dir, tmp_path):
    nusc = NuScenes(version="v1.0-trainval", dataroot=str(dataset_dir), verbose=False)
    sample = nusc.sample[1]
    out = tmp_path / "agent2.png"
    nusc.render_sample_data(sample["data"]["LIDAR_TOP_id_2"], out_path=str(out), verbose=False)
    assert out.stat().st_size > 1000
    import matplotlib.pyplot as plt

    plt.close("all")
