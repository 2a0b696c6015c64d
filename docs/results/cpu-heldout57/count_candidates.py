"""Candidates above the score threshold per (frame, agent) crop of seed 7's teacher and DiscoNet
(session 57): does `cpu`'s cap of 1,000 (`EvalConfig.max_candidates`) ever bind?

    .venv/bin/python docs/results/cpu-heldout57/count_candidates.py runs/ties54-s7
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

import benchmark.inference as inf
from benchmark.configs import CPU
from benchmark.plan import JobFactory
from benchmark.runner import frame_sets, open_bench_data
from benchmark.train import load_trained, setup_distributed


def main() -> None:
    torch.set_num_threads(2)
    counts: list[int] = []
    candidates = inf._candidates

    def counting(cls_logits, box_deltas, anchors, threshold, max_candidates):
        counts.append(int((torch.sigmoid(cls_logits.float()) > threshold).sum()))
        return candidates(cls_logits, box_deltas, anchors, threshold, max_candidates)

    inf._candidates = counting
    out = Path(sys.argv[1])
    data = open_bench_data(Path("data/v2xsim"), "v1.0-trainval")
    sets = frame_sets(data, CPU, out / "cache", setup_distributed(), progress=False)
    jobs = JobFactory(CPU, data.fingerprint)
    ev = CPU.eval
    for job in (jobs.teacher(), jobs.plain("disconet")):
        counts.clear()
        model = load_trained(out, CPU, job)
        inf.predict(
            model,
            sets.scored,
            job.input_grid,
            ev.score_threshold,
            ev.nms_iou,
            merge_iou=ev.merge_iou,
            max_candidates=None,
            progress=False,
        )
        c = np.array(counts)
        print(
            f"{job.run_name}: {len(c)} crops, candidates median {np.median(c):.0f}, "
            f"max {c.max()}, over 1000: {(c > 1000).sum()}"
        )


if __name__ == "__main__":
    main()
