"""Training targets and losses of the CenterPoint-style head.

Targets on the head's grid (stride s over the pillars): a Gaussian heatmap peak at each box centre (radius
from the box size, CornerNet/CenterNet rule with minimum overlap 0.1) and, at the centre cell, the offset
of the true centre within the cell, z, log size and (sin, cos) of yaw, or of twice the yaw (``yaw_targets``).
Losses: the penalty-reduced focal loss of CenterNet (alpha 2, beta 4) on the heatmap, L1 on the regression
at centre cells, both normalized by the number of boxes.
"""

from __future__ import annotations

import torch

from agcp_mj.perception.config import BevGridCfg


def gaussian_radius(length_cells: torch.Tensor, width_cells: torch.Tensor, min_overlap: float = 0.1) -> torch.Tensor:
    """Radius (cells) within which a shifted box keeps IoU >= ``min_overlap`` (CenterNet's third case)."""
    a, b = 4.0, 2.0 * (length_cells + width_cells)
    c = (1.0 - min_overlap) * length_cells * width_cells
    return ((b + torch.sqrt(torch.clamp(b * b - 4 * a * c, min=0.0))) / (2 * a)).clamp(min=0.0)


def yaw_targets(yaw: torch.Tensor, encoding: str = "direction") -> tuple[torch.Tensor, torch.Tensor]:
    """(sin, cos) of ``yaw`` (``direction``) or of 2 ``yaw`` (``axis``: a box and its 180-degree twin, the
    same box, get the same targets); ``agcp_mj.perception.config.PerceptionCfg.yaw``."""
    angle = 2.0 * yaw if encoding == "axis" else yaw
    return torch.sin(angle), torch.cos(angle)


def yaw_from_targets(sin: torch.Tensor, cos: torch.Tensor, encoding: str = "direction") -> torch.Tensor:
    """The yaw that ``yaw_targets`` encoded as (sin, cos): in (-180, 180] degrees, or (-90, 90] for ``axis``."""
    angle = torch.atan2(sin, cos)
    return angle / 2 if encoding == "axis" else angle


def make_targets(
    boxes: list[torch.Tensor], grid: BevGridCfg, stride: int = 2, yaw: str = "direction"
) -> dict[str, torch.Tensor]:
    """Targets for a batch of ground-truth box sets (each [G_b, 7], ego frame) on the head grid, on the
    boxes' device, the yaw encoded as ``yaw_targets(.., yaw)``. Boxes whose centre cell lies outside the grid
    are left out."""
    H, W = grid.ny // stride, grid.nx // stride
    cell = grid.pillar_m * stride
    B = len(boxes)
    device = boxes[0].device if B else torch.device("cpu")
    heat = torch.zeros(B, H * W, device=device)
    reg = torch.zeros(B, 8, H, W, device=device)
    centre = torch.zeros(B, H, W, dtype=torch.bool, device=device)
    if B == 0 or sum(len(b) for b in boxes) == 0:
        return {"heatmap": heat.view(B, H, W), "regression": reg, "centre": centre}
    bx = torch.cat(boxes).float()
    owner = torch.cat([torch.full((len(b),), i, dtype=torch.long, device=device) for i, b in enumerate(boxes)])
    fx = (bx[:, 0] - grid.x_range_m[0]) / cell - 0.5
    fy = (bx[:, 1] - grid.y_range_m[0]) / cell - 0.5
    ix, iy = torch.round(fx).long(), torch.round(fy).long()
    inside = (ix >= 0) & (ix < W) & (iy >= 0) & (iy < H)
    bx, owner, fx, fy, ix, iy = bx[inside], owner[inside], fx[inside], fy[inside], ix[inside], iy[inside]
    if len(bx):
        sigma = gaussian_radius(bx[:, 3] / cell, bx[:, 4] / cell).clamp(min=1.0) / 3.0
        ys = torch.arange(H, dtype=torch.float32, device=device)
        xs = torch.arange(W, dtype=torch.float32, device=device)
        for chunk in torch.split(torch.arange(len(bx), device=device), 64):  # bounds memory: 64 x H x W
            d2 = (xs[None, None, :] - ix[chunk, None, None]) ** 2 + (ys[None, :, None] - iy[chunk, None, None]) ** 2
            g = torch.exp(-d2 / (2 * sigma[chunk, None, None] ** 2)).view(len(chunk), H * W)
            heat.scatter_reduce_(0, owner[chunk, None].expand(-1, H * W), g, reduce="amax")
        values = torch.stack(
            [
                fx - ix,
                fy - iy,
                bx[:, 2],
                torch.log(bx[:, 3]),
                torch.log(bx[:, 4]),
                torch.log(bx[:, 5]),
                *yaw_targets(bx[:, 6], yaw),
            ],
            1,
        )
        reg[owner, :, iy, ix] = values
        centre[owner, iy, ix] = True
    return {"heatmap": heat.view(B, H, W), "regression": reg, "centre": centre}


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
