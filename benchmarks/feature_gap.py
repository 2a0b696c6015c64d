"""How teacher-like are each network's maps after the collaboration? The KD loss and linear CKA on VAL.

    .venv/bin/python benchmarks/feature_gap.py upper-bound@runs/float32-s3 \
        disconet@runs/float32-s3 disconet@runs/f32-nokd-s3@train.kd_layers= \
        v2vnet@runs/float32-s3 lower-bound@runs/float32-s3

The first network is the teacher (the upper-bound, fed every agent's points); every other one is
fed its own scans, as in `v2xsim bench`. Arguments as in bootstrap_ap.py
(ROW@RUN_DIR[@SECTION.FIELD=VALUE...]). Per network and per map KD can pair (H, M1, ...: the
fused map and the decoder stages after it, `models.backbone.post_collaboration_maps`) it prints,
over every cell of every present agent of the val frames:

- KL: the distillation term itself, the mean over cells x channels of KL(softmax_c(teacher) ||
  softmax_c(network)) (`models.losses.kd_loss`), which DiscoNet minimises;
- CKA: linear centred kernel alignment of the two maps' per-cell vectors (1: one map is a
  rotation and scaling of the other, 0: nothing linear in common);

both over all cells, then over the car cells alone (those covering a positive anchor): most
cells are empty, and both measures, like the paper's KD loss, pool over cells.

Why both: the KL compares channel k with channel k, so it is large for any network never told
the teacher's channel order, however much it knows; CKA is blind to the order (and to any
rotation of the channels). If distillation lowers the KL but leaves CKA where a network without
it has it, what KD taught is the teacher's coordinates, not more of what the teacher sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import script_args  # before torch: it unsets an empty OMP_NUM_THREADS
import torch
import trained_networks
from torch.utils.data import DataLoader

from benchmark.data import collate_frames
from benchmark.train import input_bev
from models.backbone import post_collaboration_maps
from models.losses import car_cells as positive_cells
from models.losses import cell_kl, cells_on_map


@dataclass
class CrossMoments:
    """Running first and second moments of paired rows (x [n, c], y [n, d]) for linear CKA,
    so a split's cells never need to sit in memory at once (float64)."""

    n: int = 0
    sx: torch.Tensor | None = None
    sy: torch.Tensor | None = None
    sxx: torch.Tensor | None = None
    syy: torch.Tensor | None = None
    syx: torch.Tensor | None = None

    def update(self, x: torch.Tensor, y: torch.Tensor) -> None:
        x, y = x.double(), y.double()
        parts = {
            "sx": x.sum(0),
            "sy": y.sum(0),
            "sxx": x.T @ x,
            "syy": y.T @ y,
            "syx": y.T @ x,
        }
        for name, value in parts.items():
            old = getattr(self, name)
            setattr(self, name, value if old is None else old + value)
        self.n += int(x.shape[0])

    def cka(self) -> float:
        """Linear CKA = ||Cyx||_F^2 / (||Cxx||_F ||Cyy||_F) with the centred (co)variances."""
        if self.n == 0:
            raise ValueError("no rows were added")
        mx, my = self.sx / self.n, self.sy / self.n
        cxx = self.sxx - self.n * torch.outer(mx, mx)
        cyy = self.syy - self.n * torch.outer(my, my)
        cyx = self.syx - self.n * torch.outer(my, mx)
        denominator = torch.linalg.norm(cxx) * torch.linalg.norm(cyy)
        return float((torch.linalg.norm(cyx) ** 2 / denominator.clamp_min(1e-300)).item())


SUBSETS = ("all cells", "car cells")


def cells(maps: torch.Tensor, agent_mask: torch.Tensor) -> torch.Tensor:
    """[B, A, C, h, w] -> [cells of present agents, C]."""
    m = maps[agent_mask.to(torch.bool)]
    return m.permute(0, 2, 3, 1).reshape(-1, m.shape[1])


def car_cells(cls_targets: torch.Tensor, agent_mask: torch.Tensor, size: tuple[int, int]):
    """BoolTensor[cells of present agents] of a map of `size` (h, w): True where the cell covers
    a positive anchor (one the target rule pairs with a car), in the order of `cells`."""
    return cells_on_map(positive_cells(cls_targets), size)[agent_mask.to(torch.bool)].reshape(-1)


def car_cell_share(dataset, sizes: dict[str, tuple[int, int]], batch_frames: int = 4):
    """{map name: the share of its cells (of present agents) that are car cells} on `dataset`."""
    dataset.with_teacher = False
    cars = dict.fromkeys(sizes, 0)
    total = dict.fromkeys(sizes, 0)
    loader = DataLoader(dataset, batch_size=batch_frames, shuffle=False, collate_fn=collate_frames)
    for batch in loader:
        for name, size in sizes.items():
            keep = car_cells(batch.cls_targets, batch.agent_mask, size)
            cars[name] += int(keep.sum())
            total[name] += int(keep.numel())
    return {name: cars[name] / max(1, total[name]) for name in sizes}


@torch.no_grad()
def feature_gap(
    model, input_grid: str, teacher, dataset, layers: tuple[str, ...], batch_frames: int = 4
) -> dict[str, dict[str, tuple[float, float]]]:
    """{subset: {layer: (KD term, linear CKA)}} of `model`'s maps against `teacher`'s on
    `dataset`, over SUBSETS: every cell of every present agent, and the cells on cars alone
    (most cells are empty road and buildings, and both measures pool over cells). The KD term
    is the mean over cells x channels, as `kd_loss`; NaN where a subset has no cell."""
    dataset.with_teacher = True
    kl_sum = {(u, n): 0.0 for u in SUBSETS for n in layers}
    elements = {(u, n): 0 for u in SUBSETS for n in layers}
    moments = {(u, n): CrossMoments() for u in SUBSETS for n in layers}
    loader = DataLoader(dataset, batch_size=batch_frames, shuffle=False, collate_fn=collate_frames)
    for batch in loader:
        args = (batch.agent_mask, batch.lidar_i_SE3_lidar_j)
        t_out = teacher(batch.teacher_bev, *args)
        s_out = model(input_bev(batch, input_grid), *args)
        for name in layers:
            s = cells(s_out.features[name], batch.agent_mask)
            t = cells(t_out.features[name], batch.agent_mask)
            size = tuple(s_out.features[name].shape[-2:])
            kl = cell_kl(s.double(), t.double())
            for subset, keep in (
                ("all cells", slice(None)),
                ("car cells", car_cells(batch.cls_targets, batch.agent_mask, size)),
            ):
                kl_sum[subset, name] += float(kl[keep].sum())
                elements[subset, name] += int(kl[keep].numel()) * s.shape[1]
                if int(kl[keep].numel()):
                    moments[subset, name].update(t[keep], s[keep])
    return {
        u: {
            n: (
                kl_sum[u, n] / elements[u, n] if elements[u, n] else float("nan"),
                moments[u, n].cka() if moments[u, n].n else float("nan"),
            )
            for n in layers
        }
        for u in SUBSETS
    }


def main() -> None:
    parser = script_args.script_parser(__doc__)
    trained_networks.add_arguments(parser)
    trained_networks.add_val_arguments(parser)
    nets = trained_networks.resolve(parser.parse_args())
    if len(nets.rows) < 2:
        raise SystemExit(
            "give the teacher first (e.g. upper-bound@RUN), then the networks to compare"
        )
    config = nets.config
    val = nets.val_set()
    maps = post_collaboration_maps(config.model.collab_level)  # {name: encoder level}
    layers = tuple(maps)
    (t_row, t_run, t_config), *others = nets.networks()
    teacher = trained_networks.load_network(t_row, t_run, t_config)
    print(f"val: {len(val)} frames; teacher {t_row.label} @ {t_run}; KL / CKA per map")
    grid = config.grid.shape[1:]
    sizes = {n: (grid[0] >> level, grid[1] >> level) for n, level in maps.items()}
    share = car_cell_share(val, sizes, config.train.batch_frames)
    print("car cells: " + ", ".join(f"{n} {100 * v:.2f} %" for n, v in share.items()))
    width = max(len(row.label) for row, _, _ in others)
    for row, run, trained_with in others:
        model = trained_networks.load_network(row, run, trained_with)
        gap = feature_gap(
            model, row.job.input_grid, teacher, val, layers, config.train.batch_frames
        )
        for subset, per_layer in gap.items():
            text = "  ".join(f"{n} {kl:.4f} / {cka:.3f}" for n, (kl, cka) in per_layer.items())
            print(f"{row.label:{width}s} @ {run}, {subset}: {text}", flush=True)


if __name__ == "__main__":
    main()
