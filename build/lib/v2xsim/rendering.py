"""Bird's-eye picture of one sample: every agent's points (a colour per agent) and the boxes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.geometry import transform_points
from v2xsim.files import write_bytes_atomic
from v2xsim.reader import V2XSim

AGENT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def render_sample_bev(
    ds: V2XSim,
    sample_token: str,
    out_path: Path,
    reference_agent: int | None = None,
    range_m: float = 50.0,
    dpi: int = 100,
) -> Path:
    """Draw the sample in `reference_agent`'s LiDAR frame (default: its lowest agent) to a PNG.

    Every agent's points are moved there with T(j -> i); boxes are the ground truth (all
    vehicles, agents included: agents drawn thick), each agent's sensor a cross.
    """
    import matplotlib

    matplotlib.use("Agg")
    import io

    import matplotlib.pyplot as plt

    agents = ds.sample_agents(sample_token)
    if not agents:
        raise ValueError(f"sample {sample_token} has no agents")
    ref = agents[0] if reference_agent is None else reference_agent
    if ref not in agents:
        raise ValueError(f"agent {ref} not in sample {sample_token}; agents: {agents}")
    fig, ax = plt.subplots(figsize=(8, 8))
    for k in agents:
        colour = AGENT_COLOURS[k % len(AGENT_COLOURS)]
        T = ds.lidar_i_SE3_lidar_j(sample_token, ref, k)
        pts = transform_points(T, ds.agent_points(sample_token, k))
        ax.scatter(pts[:, 0], pts[:, 1], s=0.3, c=colour, label=f"agent {k}", linewidths=0)
        ax.plot(T[0, 3], T[1, 3], "x", color=colour, markersize=10, mew=2)
    agent_vehicles = {ds.agent_vehicle_id(sample_token, k) for k in agents}
    for box in ds.agent_boxes(sample_token, ref, include_self=True):
        corners = box.bev_corners()
        closed = np.vstack([corners, corners[:1]])
        vehicle = ds.get("instance", box.instance_token).get("vehicle_id")
        is_agent = vehicle in agent_vehicles
        colour = "black" if box.num_lidar_pts > 0 else "grey"
        ax.plot(closed[:, 0], closed[:, 1], color=colour, linewidth=2.0 if is_agent else 0.8)
        front = (corners[0] + corners[1]) / 2
        ax.plot([box.center_m[0], front[0]], [box.center_m[1], front[1]], color=colour, lw=0.8)
    ax.set_xlim(-range_m, range_m)
    ax.set_ylim(-range_m, range_m)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m, agent {ref} LiDAR frame)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"sample {sample_token[:8]}: {len(agents)} agents")
    ax.legend(loc="upper right", markerscale=20)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    out_path = Path(out_path)
    write_bytes_atomic(out_path, buf.getvalue())
    return out_path
