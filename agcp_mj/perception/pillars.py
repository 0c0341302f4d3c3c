"""Point-cloud preprocessing and a pure-torch pillar encoder (no spconv).

Pipeline for one agent's scan: points in its sensor frame -> ego frame (``transform_points``) -> region of
interest (``crop``) -> optional voxel downsampling (``voxel_downsample``) -> ``PillarEncoder``: per point
features [x, y, z, intensity, x - x_pillar_mean, y - y_pillar_mean, z - z_pillar_mean, x - x_cell, y - y_cell]
-> Linear -> BatchNorm -> ReLU -> max over the pillar's points -> scattered into a dense BEV canvas
[B, C, ny, nx] (row = y index, column = x index).
"""

from __future__ import annotations

import torch
from torch import nn

from agcp_mj.perception.config import BevGridCfg


def transform_points(points: torch.Tensor, rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """Points [..., N, 3+] moved by ``p' = R p + t`` (R [..., 3, 3], t [..., 3]); extra columns are kept."""
    xyz = points[..., :3] @ rotation.transpose(-1, -2) + translation[..., None, :]
    return torch.cat([xyz, points[..., 3:]], dim=-1)


def crop(points: torch.Tensor, grid: BevGridCfg) -> torch.Tensor:
    """Mask [N] of the points [N, 3+] inside the grid's x, y and z ranges (upper bounds excluded)."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return (
        (x >= grid.x_range_m[0])
        & (x < grid.x_range_m[1])
        & (y >= grid.y_range_m[0])
        & (y < grid.y_range_m[1])
        & (z >= grid.z_range_m[0])
        & (z < grid.z_range_m[1])
    )


def voxel_downsample(points: torch.Tensor, voxel_m: float) -> torch.Tensor:
    """One point per occupied voxel of edge ``voxel_m``: the mean of the voxel's points (all columns)."""
    if len(points) == 0:
        return points
    keys = torch.floor(points[:, :3] / voxel_m).to(torch.int64)
    _, inverse = torch.unique(keys, dim=0, return_inverse=True)
    n = int(inverse.max()) + 1
    sums = torch.zeros(n, points.shape[1], dtype=points.dtype, device=points.device).index_add_(0, inverse, points)
    counts = torch.bincount(inverse, minlength=n).to(points.dtype)
    return sums / counts[:, None]


class PillarEncoder(nn.Module):
    """Pillar feature net and scatter: points of B clouds -> BEV features [B, channels, ny, nx]."""

    point_features = 9

    def __init__(self, grid: BevGridCfg, channels: int = 64):
        super().__init__()
        self.grid = grid
        self.channels = channels
        self.linear = nn.Linear(self.point_features, channels, bias=False)
        self.norm = nn.BatchNorm1d(channels, eps=1e-3, momentum=0.01)

    def forward(self, points: torch.Tensor, batch: torch.Tensor, batch_size: int) -> torch.Tensor:
        """
        Args:
            points: [N, 4] (x, y, z, intensity) in the ego frame, already cropped to the grid.
            batch: [N] index of the cloud each point belongs to.
            batch_size: B.
        """
        g = self.grid
        nx, ny = g.nx, g.ny
        canvas = points.new_zeros(batch_size, self.channels, ny * nx)
        if len(points) == 0:
            return canvas.view(batch_size, self.channels, ny, nx)
        ix = torch.clamp(((points[:, 0] - g.x_range_m[0]) / g.pillar_m).long(), 0, nx - 1)
        iy = torch.clamp(((points[:, 1] - g.y_range_m[0]) / g.pillar_m).long(), 0, ny - 1)
        key = (batch * ny + iy) * nx + ix
        unique, inverse = torch.unique(key, return_inverse=True)
        counts = torch.bincount(inverse, minlength=len(unique)).to(points.dtype)
        mean = (
            torch.zeros(len(unique), 3, dtype=points.dtype, device=points.device).index_add_(0, inverse, points[:, :3])
            / counts[:, None]
        )
        cell_x = g.x_range_m[0] + (ix.to(points.dtype) + 0.5) * g.pillar_m
        cell_y = g.y_range_m[0] + (iy.to(points.dtype) + 0.5) * g.pillar_m
        feats = torch.cat(
            [
                points[:, :4],
                points[:, :3] - mean[inverse],
                torch.stack([points[:, 0] - cell_x, points[:, 1] - cell_y], dim=1),
            ],
            dim=1,
        )
        h = torch.relu(self.norm(self.linear(feats)))
        pillar = torch.full((len(unique), self.channels), -torch.inf, dtype=h.dtype, device=h.device)
        pillar = pillar.scatter_reduce(0, inverse[:, None].expand(-1, self.channels), h, reduce="amax")
        b = unique // (ny * nx)
        cell = unique % (ny * nx)
        canvas[b, :, cell] = pillar.to(canvas.dtype)  # autocast may have made it bfloat16
        return canvas.view(batch_size, self.channels, ny, nx)
