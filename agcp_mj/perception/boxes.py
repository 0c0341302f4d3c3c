"""Boxes ``(x, y, z, l, w, h, yaw)`` and their rotated bird's-eye-view overlap, vectorized in torch.

The BEV IoU of two boxes is the area of the intersection of their footprints (convex quadrilaterals) over
the area of their union. The intersection is found by clipping one footprint by the four edges of the other
(Sutherland-Hodgman), for all pairs at once with fixed-size vertex buffers (a convex quadrilateral clipped
by a convex quadrilateral has at most 8 vertices).
"""

from __future__ import annotations

import numpy as np
import torch

MAX_VERTS = 8


def bev_corners(boxes: torch.Tensor) -> torch.Tensor:
    """Footprint corners [..., 4, 2] of boxes [..., 7], counter-clockwise from the front left."""
    x, y, length, width, yaw = boxes[..., 0], boxes[..., 1], boxes[..., 3], boxes[..., 4], boxes[..., 6]
    c, s = torch.cos(yaw)[..., None], torch.sin(yaw)[..., None]
    lx = length[..., None] * torch.tensor([0.5, -0.5, -0.5, 0.5], dtype=boxes.dtype, device=boxes.device)
    ly = width[..., None] * torch.tensor([0.5, 0.5, -0.5, -0.5], dtype=boxes.dtype, device=boxes.device)
    return torch.stack([x[..., None] + c * lx - s * ly, y[..., None] + s * lx + c * ly], dim=-1)


def _polygon_area(verts: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """Shoelace area [...] of polygons stored in the first ``count`` of ``verts`` [..., K, 2]."""
    k = torch.arange(verts.shape[-2], device=verts.device)
    valid = k < count[..., None]
    first = verts[..., :1, :]
    v = torch.where(valid[..., None], verts, first)  # padding repeats the first vertex: no area
    nxt = torch.roll(v, -1, dims=-2)
    cross = v[..., 0] * nxt[..., 1] - v[..., 1] * nxt[..., 0]
    return 0.5 * torch.abs(cross.sum(-1))


def _clip(
    poly: torch.Tensor, count: torch.Tensor, a: torch.Tensor, b: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Clips polygons [..., K, 2] (first ``count`` vertices valid) by the half-plane left of edge a -> b [..., 2]."""
    K = poly.shape[-2]
    k = torch.arange(K, device=poly.device)
    valid = k < count[..., None]
    # the next vertex of i is i + 1, or 0 after the last valid one
    nxt_idx = torch.where(k[None] + 1 < count[..., None], k[None] + 1, torch.zeros_like(k)[None]).expand_as(valid)
    nxt = torch.gather(poly, -2, nxt_idx[..., None].expand(*nxt_idx.shape, 2))
    edge = (b - a)[..., None, :]
    side = lambda p: edge[..., 0] * (p[..., 1] - a[..., None, 1]) - edge[..., 1] * (p[..., 0] - a[..., None, 0])  # noqa: E731
    s_cur, s_nxt = side(poly), side(nxt)
    inside_cur, inside_nxt = s_cur >= 0, s_nxt >= 0
    t = (s_cur / torch.where(s_cur - s_nxt == 0, torch.ones_like(s_cur), s_cur - s_nxt))[..., None]
    crossing = poly + t * (nxt - poly)
    # each vertex emits (itself if inside, the crossing if the edge to the next one crosses the line)
    emit_v = valid & inside_cur
    emit_x = valid & (inside_cur != inside_nxt)
    cand = torch.stack([poly, crossing], dim=-2).flatten(-3, -2)  # [..., 2K, 2]
    keep = torch.stack([emit_v, emit_x], dim=-1).flatten(-2)  # [..., 2K]
    order = torch.argsort((~keep).to(torch.int8), dim=-1, stable=True)[..., :K]
    packed = torch.gather(cand, -2, order[..., None].expand(*order.shape, 2))
    return packed, torch.clamp(keep.sum(-1), max=K)


def bev_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Rotated BEV IoU [N, M] of boxes a [N, 7] and b [M, 7]."""
    ca, cb = bev_corners(a), bev_corners(b)
    N, M = len(a), len(b)
    poly = torch.zeros(N, M, MAX_VERTS, 2, dtype=a.dtype, device=a.device)
    poly[:, :, :4] = ca[:, None]
    count = torch.full((N, M), 4, dtype=torch.long, device=a.device)
    for e in range(4):
        p, q = cb[:, e][None].expand(N, M, 2), cb[:, (e + 1) % 4][None].expand(N, M, 2)
        poly, count = _clip(poly, count, p, q)
    inter = torch.where(count >= 3, _polygon_area(poly, count), torch.zeros(N, M, dtype=a.dtype, device=a.device))
    area_a = (a[:, 3] * a[:, 4])[:, None]
    area_b = (b[:, 3] * b[:, 4])[None]
    return inter / torch.clamp(area_a + area_b - inter, min=1e-9)


def rotated_nms(boxes: torch.Tensor, scores: torch.Tensor, iou_threshold: float) -> torch.Tensor:
    """Greedy NMS on rotated BEV IoU: indices [K] of the kept boxes, highest score first."""
    if len(boxes) == 0:
        return torch.zeros(0, dtype=torch.long, device=boxes.device)
    order = torch.argsort(scores, descending=True)
    over = (bev_iou(boxes[order], boxes[order]) > iou_threshold).cpu().numpy()  # the greedy loop: in numpy
    suppressed = np.zeros(len(order), dtype=bool)
    keep = []
    for i in range(len(order)):
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= over[i]
    return order[torch.tensor(keep, dtype=torch.long, device=boxes.device)]
