"""Boxes ``(x, y, z, l, w, h, yaw)`` and their rotated bird's-eye-view overlap, vectorized in torch.

The BEV IoU of two boxes is the area of the intersection of their footprints (convex quadrilaterals) over
the area of their union. The intersection of two convex polygons is the convex hull of the corners of each
that lie inside the other and of the points where their edges cross: for two quadrilaterals at most 4 + 4
+ 16 candidate points. All pairs are computed at once, over any leading batch dimensions, with a fixed
buffer of 24 candidates: the valid ones are sorted by angle around their mean (an interior point of the
convex intersection) and the shoelace formula gives the area. Each pair is computed in a frame centred on
its first box, so the coordinates stay small and float32 rounding small (about 1e-5 of IoU).
"""

from __future__ import annotations

import numpy as np
import torch

EPS = 1e-6
"""Tolerance (m, and fraction of an edge) of the inside and edge-crossing tests: points on a boundary count."""


def bev_corners(boxes: torch.Tensor) -> torch.Tensor:
    """Footprint corners [..., 4, 2] of boxes [..., 7], counter-clockwise from the front left."""
    x, y, length, width, yaw = boxes[..., 0], boxes[..., 1], boxes[..., 3], boxes[..., 4], boxes[..., 6]
    c, s = torch.cos(yaw)[..., None], torch.sin(yaw)[..., None]
    lx = length[..., None] * torch.tensor([0.5, -0.5, -0.5, 0.5], dtype=boxes.dtype, device=boxes.device)
    ly = width[..., None] * torch.tensor([0.5, 0.5, -0.5, -0.5], dtype=boxes.dtype, device=boxes.device)
    return torch.stack([x[..., None] + c * lx - s * ly, y[..., None] + s * lx + c * ly], dim=-1)


def _cross(ux: torch.Tensor, uy: torch.Tensor, vx: torch.Tensor, vy: torch.Tensor) -> torch.Tensor:
    return ux * vy - uy * vx


def convex_overlap(p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Area [...] of the intersection of convex quadrilaterals p and q [..., 4, 2] (counter-clockwise
    corners; the leading dimensions broadcast)."""
    p, q = torch.broadcast_tensors(p, q)
    px, py = p[..., 0], p[..., 1]
    qx, qy = q[..., 0], q[..., 1]
    ex, ey = p[..., [1, 2, 3, 0], 0] - px, p[..., [1, 2, 3, 0], 1] - py  # edge i of p: p_i -> p_i+1
    fx, fy = q[..., [1, 2, 3, 0], 0] - qx, q[..., [1, 2, 3, 0], 1] - qy
    ex_i, ey_i, fx_j, fy_j = ex[..., :, None], ey[..., :, None], fx[..., None, :], fy[..., None, :]
    dx, dy = qx[..., None, :] - px[..., :, None], qy[..., None, :] - py[..., :, None]  # [..., i, j]: q_j - p_i
    p_in = (_cross(fx_j, fy_j, dx, dy) <= EPS).all(-1)  # p_i left of (or on) every edge j of q
    q_in = (_cross(ex_i, ey_i, dx, dy) >= -EPS).all(-2)  # q_j left of every edge i of p
    # edge i of p meets edge j of q at p_i + t e_i = q_j + u f_j
    den = _cross(ex_i, ey_i, fx_j, fy_j)
    safe = torch.where(den == 0, torch.ones_like(den), den)
    t, u = _cross(dx, dy, fx_j, fy_j) / safe, _cross(dx, dy, ex_i, ey_i) / safe
    hit = (den != 0) & (t >= -EPS) & (t <= 1 + EPS) & (u >= -EPS) & (u <= 1 + EPS)
    vx = torch.cat([px, qx, (px[..., :, None] + t * ex_i).flatten(-2)], -1)  # [..., 24] candidates
    vy = torch.cat([py, qy, (py[..., :, None] + t * ey_i).flatten(-2)], -1)
    valid = torch.cat([p_in, q_in, hit.flatten(-2)], -1)
    w = valid.to(vx.dtype)
    n = w.sum(-1, keepdim=True)
    cx, cy = (vx * w).sum(-1, keepdim=True) / n.clamp(min=1), (vy * w).sum(-1, keepdim=True) / n.clamp(min=1)
    angle = torch.where(valid, torch.atan2(vy - cy, vx - cx), torch.full_like(vx, 4.0))  # invalid ones last
    order = torch.argsort(angle, dim=-1)
    valid = valid.gather(-1, order)
    # padding repeats the first vertex: it closes the polygon and adds no area
    vx = torch.where(valid, vx.gather(-1, order), vx.gather(-1, order[..., :1]))
    vy = torch.where(valid, vy.gather(-1, order), vy.gather(-1, order[..., :1]))
    area = 0.5 * _cross(vx, vy, vx.roll(-1, -1), vy.roll(-1, -1)).sum(-1).abs()
    return torch.where(n[..., 0] >= 3, area, torch.zeros_like(area))


def _pair_overlap(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Intersection areas [P] of the box pairs a[p], b[p] [P, 7], each in a frame centred on its first box."""
    centre = a[:, None, :2]
    return convex_overlap(bev_corners(a) - centre, bev_corners(b) - centre)


def bev_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Rotated BEV IoU [..., N, M] of boxes a [..., N, 7] and b [..., M, 7] (leading dimensions broadcast).
    Only pairs whose footprints' circumscribed circles meet are intersected (the others are 0), one pair
    at a time as far as the arithmetic goes, so a pair's IoU does not depend on the others."""
    lead = torch.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    a = a.expand(*lead, *a.shape[-2:])
    b = b.expand(*lead, *b.shape[-2:])
    radius_a = 0.5 * torch.hypot(a[..., 3], a[..., 4])
    radius_b = 0.5 * torch.hypot(b[..., 3], b[..., 4])
    gap = torch.linalg.norm(a[..., :, None, :2] - b[..., None, :, :2], dim=-1)
    near = gap <= radius_a[..., :, None] + radius_b[..., None, :] + EPS  # [..., N, M]
    inter = torch.zeros(near.shape, dtype=a.dtype, device=a.device)
    index = torch.nonzero(near, as_tuple=True)
    if len(index[0]):
        *batch, i, j = index
        inter[index] = _pair_overlap(a[(*batch, i)], b[(*batch, j)])
    area_a = (a[..., 3] * a[..., 4])[..., :, None]
    area_b = (b[..., 3] * b[..., 4])[..., None, :]
    return inter / torch.clamp(area_a + area_b - inter, min=1e-9)


def greedy_nms(over: np.ndarray) -> list[int]:
    """Greedy NMS on a boolean overlap matrix [K, K] of boxes in descending score order: kept positions."""
    suppressed = np.zeros(len(over), dtype=bool)
    keep = []
    for i in range(len(over)):
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= over[i]
    return keep


def rotated_nms(boxes: torch.Tensor, scores: torch.Tensor, iou_threshold: float) -> torch.Tensor:
    """Greedy NMS on rotated BEV IoU: indices [K] of the kept boxes, highest score first."""
    if len(boxes) == 0:
        return torch.zeros(0, dtype=torch.long, device=boxes.device)
    order = torch.argsort(scores, descending=True)
    over = (bev_iou(boxes[order], boxes[order]) > iou_threshold).cpu().numpy()  # the greedy loop: in numpy
    return order[torch.tensor(greedy_nms(over), dtype=torch.long, device=boxes.device)]
