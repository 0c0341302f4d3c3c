"""Training targets and losses of the CenterPoint-style head.

Targets on the head's grid (stride s over the pillars): a Gaussian heatmap peak at each box centre (radius
from the box size, CornerNet/CenterNet rule with minimum overlap 0.1) and, at the centre cell, the offset
of the true centre within the cell, z, log size and (sin, cos) of yaw. Losses: the penalty-reduced focal
loss of CenterNet (alpha 2, beta 4) on the heatmap, L1 on the regression at centre cells, both normalized
by the number of boxes.
"""

from __future__ import annotations

import math

import torch

from agcp_mj.config import BevGridCfg


def gaussian_radius(length_cells: float, width_cells: float, min_overlap: float = 0.1) -> float:
    """Radius (cells) within which a shifted box keeps IoU >= ``min_overlap`` (CenterNet's third case)."""
    a, b = 4.0, 2.0 * (length_cells + width_cells)
    c = (1.0 - min_overlap) * length_cells * width_cells
    return max(0.0, (b + math.sqrt(max(b * b - 4 * a * c, 0.0))) / (2 * a))


def make_targets(boxes: list[torch.Tensor], grid: BevGridCfg, stride: int = 2) -> dict[str, torch.Tensor]:
    """Targets for a batch of ground-truth box sets (each [G_b, 7], ego frame) on the head grid."""
    H, W = grid.ny // stride, grid.nx // stride
    cell = grid.pillar_m * stride
    B = len(boxes)
    heat = torch.zeros(B, H, W)
    reg = torch.zeros(B, 8, H, W)
    centre = torch.zeros(B, H, W, dtype=torch.bool)
    ys, xs = torch.arange(H, dtype=torch.float32)[:, None], torch.arange(W, dtype=torch.float32)[None, :]
    for b, bx in enumerate(boxes):
        for x, y, z, length, width, height, yaw in bx.tolist():
            fx, fy = (x - grid.x_range_m[0]) / cell - 0.5, (y - grid.y_range_m[0]) / cell - 0.5
            ix, iy = round(fx), round(fy)
            if not (0 <= ix < W and 0 <= iy < H):
                continue
            sigma = max(gaussian_radius(length / cell, width / cell), 1.0) / 3.0
            g = torch.exp(-((xs - ix) ** 2 + (ys - iy) ** 2) / (2 * sigma * sigma))
            heat[b] = torch.maximum(heat[b], g)
            reg[b, :, iy, ix] = torch.tensor(
                [fx - ix, fy - iy, z, math.log(length), math.log(width), math.log(height), math.sin(yaw), math.cos(yaw)]
            )
            centre[b, iy, ix] = True
    return {"heatmap": heat, "regression": reg, "centre": centre}


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 2.0, beta: float = 4.0) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, summed and divided by the number of peaks (at least 1)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1.0).to(p.dtype)
    pos_loss = -torch.log(p) * (1 - p) ** alpha * pos
    neg_loss = -torch.log(1 - p) * p**alpha * (1 - target) ** beta * (1 - pos)
    return (pos_loss.sum() + neg_loss.sum()) / pos.sum().clamp(min=1.0)


def head_loss(head_out: torch.Tensor, targets: dict[str, torch.Tensor], reg_weight: float = 2.0) -> torch.Tensor:
    """Focal loss on the heatmap plus ``reg_weight`` x L1 on the regression at centre cells."""
    heat = focal_loss(head_out[:, 0], targets["heatmap"])
    mask = targets["centre"][:, None].expand_as(targets["regression"])
    l1 = (head_out[:, 1:] - targets["regression"]).abs()[mask].sum() / targets["centre"].sum().clamp(min=1)
    return heat + reg_weight * l1
