"""Does T change what the KD loss asks of a student? The loss and its gradient at T = 1 and T.

    PYTHONPATH=. .venv/bin/python docs/results/cpu-temp65/loss_at_T.py \
        upper-bound@runs/t65-s7 --frames 20 --temperature 4

No student of the series is read: the stand-in student is the teacher itself fed the agent's
own grid (the lower-bound's input), so the two maps differ where a student's would, by what the
partners add. Per KD map, over every cell of every present agent of `--frames` evenly spread
train frames: the KD term (`models.losses.kd_loss`) at T = 1, at T, and its large-T limit (half
the squared distance of the channel-centred maps, averaged over cells x channels, / C); and the
cosine between the loss's gradients with respect to the student's map at T = 1 and at T (1: T
asks the student for the same change, only scaled).
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))
import trained_networks  # noqa: E402
from script_args import script_parser  # noqa: E402
from torch.utils.data import DataLoader  # noqa: E402

from benchmark.data import collate_frames  # noqa: E402
from models.losses import kd_loss  # noqa: E402


def main() -> None:
    parser = script_parser(__doc__)
    trained_networks.add_arguments(parser)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--temperature", type=float, default=4.0)
    args = parser.parse_args(sys.argv[1:])
    nets = trained_networks.resolve(args)
    (row, run, trained_with), *_ = nets.networks()
    teacher = trained_networks.load_network(row, run, trained_with)
    frames = nets.train_set(args.frames)
    frames.with_teacher = True
    layers, temp = nets.config.train.kd_layers, args.temperature
    # per map, summed over batches: KD at 1, KD at T, the limit, g1·gT, |g1|², |gT|²
    sums = {n: torch.zeros(6, dtype=torch.float64) for n in layers}
    loader = DataLoader(frames, batch_size=4, shuffle=False, collate_fn=collate_frames)
    batches = 0
    for batch in loader:
        geo = (batch.agent_mask, batch.lidar_i_SE3_lidar_j)
        with torch.no_grad():
            t_feats = teacher(batch.teacher_bev, *geo).features
            s_feats = teacher(batch.bev, *geo).features
        batches += 1
        for name in layers:
            s = s_feats[name].double().requires_grad_(True)
            t = {name: t_feats[name].double()}
            one = kd_loss({name: s}, t, (name,), batch.agent_mask)
            (g1,) = torch.autograd.grad(one, s)
            hot = kd_loss({name: s}, t, (name,), batch.agent_mask, temperature=temp)
            (gt,) = torch.autograd.grad(hot, s)
            m = batch.agent_mask.to(torch.bool)
            d = (t[name] - s.detach())[m]
            centred = d - d.mean(dim=1, keepdim=True)
            limit = 0.5 * (centred**2).mean() / d.shape[1]
            parts = (
                one.detach(),
                hot.detach(),
                limit,
                (g1 * gt).sum(),
                (g1**2).sum(),
                (gt**2).sum(),
            )
            sums[name] += torch.tensor([float(v) for v in parts], dtype=torch.float64)
    print(
        f"teacher {row.label} @ {run}, fed the teacher's grid and the agent's own; "
        f"{len(frames)} train frames; T = {temp:g}"
    )
    for name in layers:
        kd1, kdt, limit, dot, n1, nt = (float(v) for v in sums[name])
        kd1, kdt, limit = kd1 / batches, kdt / batches, limit / batches
        cos = dot / (n1 * nt) ** 0.5
        print(
            f"  {name}: KD at T=1 {kd1:.3e}, at T={temp:g} {kdt:.3e} ({kdt / kd1:.2f}x), "
            f"large-T limit {limit:.3e} ({limit / kd1:.2f}x); gradient cosine T=1 vs T={temp:g} "
            f"{cos:.3f}"
        )


if __name__ == "__main__":
    main()
