"""How peaked is the teacher's channel softmax, the distribution the KD loss matches, at T?

    PYTHONPATH=. .venv/bin/python docs/results/cpu-temp65/teacher_softmax.py \
        upper-bound@runs/t65-s7 --frames 40

On `--frames` evenly spread TRAIN frames (those the KD term sees), for every map DiscoNet
distils (`train.kd_layers`) and T in 1, 2, 4, 8: over every cell of every present agent, the
mean normalised entropy H(σ(t / T)) / log C (1: uniform over the C channels, 0: one channel)
and the mean largest probability. Reads the teacher only, no student.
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

TEMPERATURES = (1.0, 2.0, 4.0, 8.0)


@torch.no_grad()
def main() -> None:
    parser = script_parser(__doc__)
    trained_networks.add_arguments(parser)
    parser.add_argument("--frames", type=int, default=40)
    nets = trained_networks.resolve(parser.parse_args(sys.argv[1:]))
    (row, run, trained_with), *_ = nets.networks()
    teacher = trained_networks.load_network(row, run, trained_with)
    frames = nets.train_set(parser.parse_args(sys.argv[1:]).frames)
    frames.with_teacher = True
    layers = nets.config.train.kd_layers
    ent = {(n, t): 0.0 for n in layers for t in TEMPERATURES}
    top = dict.fromkeys(ent, 0.0)
    count = dict.fromkeys(layers, 0)
    channels = {}
    loader = DataLoader(frames, batch_size=4, shuffle=False, collate_fn=collate_frames)
    for batch in loader:
        out = teacher(batch.teacher_bev, batch.agent_mask, batch.lidar_i_SE3_lidar_j)
        for name in layers:
            m = out.features[name][batch.agent_mask.to(torch.bool)].double()
            cells = m.permute(0, 2, 3, 1).reshape(-1, m.shape[1])
            channels[name] = cells.shape[1]
            count[name] += cells.shape[0]
            for t in TEMPERATURES:
                logp = torch.log_softmax(cells / t, dim=1)
                h = -(logp.exp() * logp).sum(1) / torch.log(torch.tensor(float(cells.shape[1])))
                ent[name, t] += float(h.sum())
                top[name, t] += float(logp.exp().amax(1).sum())
    print(
        f"teacher {row.label} @ {run}; {len(frames)} train frames; per map: C, then per T "
        "the mean normalised entropy / the mean largest probability"
    )
    for name in layers:
        parts = "  ".join(
            f"T={t:g}: {ent[name, t] / count[name]:.3f} / {top[name, t] / count[name]:.3f}"
            for t in TEMPERATURES
        )
        print(f"  {name} (C={channels[name]}, {count[name]} cells): {parts}")
    for t in TEMPERATURES:
        mean = sum(ent[n, t] / count[n] for n in layers) / len(layers)
        print(f"  T={t:g}: normalised entropy averaged over the maps {mean:.3f}")


if __name__ == "__main__":
    main()
