"""Warping partner BEV maps into the ego frame and fusing them (paper Sec. II-B, Eq. 3).

Warp: a partner's map is resampled on the ego's grid through the partner pose in the ego frame (SE(2):
dx, dy, dyaw), with ``affine_grid`` / ``grid_sample`` (bilinear; outside the partner's grid: zero).
Fusion: per BEV cell, multi-head attention with the ego feature as the query and the features of the ego
and of every partner that sent that cell as keys and values (Eq. 3), then residual, LayerNorm, a small
feed-forward network and LayerNorm; or an element-wise max over the same set (the NoFusionAT ablation).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from agcp_mj.perception.config import BevGridCfg


def bev_affine(pose_in_ego: torch.Tensor, grid: BevGridCfg) -> torch.Tensor:
    """``affine_grid`` matrices [N, 2, 3] mapping normalized ego-grid coordinates to normalized partner-grid
    coordinates, for partner poses [N, 3] (x, y, yaw of the partner frame in the ego frame)."""
    cx, sx = sum(grid.x_range_m) / 2, (grid.x_range_m[1] - grid.x_range_m[0]) / 2
    cy, sy = sum(grid.y_range_m) / 2, (grid.y_range_m[1] - grid.y_range_m[0]) / 2
    dtype = pose_in_ego.dtype
    n = torch.tensor([[sx, 0, cx], [0, sy, cy], [0, 0, 1]], dtype=dtype, device=pose_in_ego.device)
    n_inv = torch.linalg.inv(n)
    c, s = torch.cos(pose_in_ego[:, 2]), torch.sin(pose_in_ego[:, 2])
    # ego point p_e -> partner point p_p = R^T (p_e - t)
    m = torch.zeros(len(pose_in_ego), 3, 3, dtype=dtype, device=pose_in_ego.device)
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, s, -s, c
    m[:, 0, 2] = -(c * pose_in_ego[:, 0] + s * pose_in_ego[:, 1])
    m[:, 1, 2] = -(-s * pose_in_ego[:, 0] + c * pose_in_ego[:, 1])
    m[:, 2, 2] = 1
    return (n_inv @ m @ n)[:, :2]


def warp_to_ego(
    features: torch.Tensor, pose_in_ego: torch.Tensor, grid: BevGridCfg, sample: torch.Tensor | None = None
) -> torch.Tensor:
    """Partner maps [N, C, H, W] (rows = y, columns = x, each in its own frame) resampled on the ego grid, in
    float32 at least (a bfloat16 pose would be off by up to 0.5 m at 100 m). ``sample``: the
    ``sampling_grid`` of these poses, where the caller warps several maps of them."""
    dtype, sample = _warp_setup(features, pose_in_ego, grid, sample)
    return _bilinear(features.to(dtype), sample)


def warp_dtype(features: torch.Tensor) -> torch.dtype:
    """The dtype a warp of ``features`` runs in: float32 at least."""
    return torch.promote_types(features.dtype, torch.float32)


def sampling_grid(
    pose_in_ego: torch.Tensor, grid: BevGridCfg, shape: Sequence[int], dtype: torch.dtype
) -> torch.Tensor:
    """Where each ego cell samples each partner map, [N, H, W, 2], for maps of ``shape`` [N, C, H, W] (the same
    for any C)."""
    theta = bev_affine(pose_in_ego.to(dtype), grid)
    return nn.functional.affine_grid(theta, list(shape), align_corners=False)


def _warp_setup(
    features: torch.Tensor, pose_in_ego: torch.Tensor, grid: BevGridCfg, sample: torch.Tensor | None
) -> tuple[torch.dtype, torch.Tensor]:
    """The warp's dtype and sampling grid (``sample`` if the caller made it)."""
    dtype = warp_dtype(features)
    return dtype, sampling_grid(pose_in_ego, grid, features.shape, dtype) if sample is None else sample


def _bilinear(features: torch.Tensor, sample: torch.Tensor) -> torch.Tensor:
    return nn.functional.grid_sample(features, sample, mode="bilinear", padding_mode="zeros", align_corners=False)


def warp_to_ego_at(
    features: torch.Tensor,
    pose_in_ego: torch.Tensor,
    grid: BevGridCfg,
    where: torch.Tensor,
    sample: torch.Tensor | None = None,
) -> torch.Tensor:
    """``warp_to_ego`` at the ego cells ``where`` [N, H, W] (bool) only, zero elsewhere: the same bilinear
    samples there. On the CPU, where fewer than half the cells are asked for (sparse messages cover a few per
    cent of the ego's grid), only those are sampled, into a map laid out channels-last (its [N, H, W, C]
    permutation is contiguous: the layout ``SubsetFuser`` reads); otherwise the whole map is warped and the
    rest zeroed. ``sample``: as for ``warp_to_ego``."""
    if features.device.type != "cpu" or where.float().mean() > 0.5:
        return warp_to_ego(features, pose_in_ego, grid, sample) * where[:, None]
    N, C, H, W = features.shape
    dtype, sample = _warp_setup(features, pose_in_ego, grid, sample)
    out = torch.zeros(N, H * W, C, dtype=dtype)
    for n in range(N):
        cells = torch.nonzero(where[n].flatten()).flatten()
        if len(cells):
            points = sample[n].view(H * W, 2)[cells][None, None]  # [1, 1, cells, 2]
            out[n, cells] = _bilinear(features[n : n + 1].to(dtype), points)[0, :, 0].T
    return out.view(N, H, W, C).permute(0, 3, 1, 2)


class AttentionFusion(nn.Module):
    """Eq. 3: per-cell multi-head attention, ego query over the ego and the partners that sent the cell."""

    def __init__(self, channels: int, heads: int = 4, ffn: int = 2):
        super().__init__()
        self.attn = nn.MultiheadAttention(channels, heads, batch_first=True)
        self.norm1 = nn.LayerNorm(channels)
        self.ffn = nn.Sequential(
            nn.Linear(channels, ffn * channels), nn.ReLU(True), nn.Linear(ffn * channels, channels)
        )
        self.norm2 = nn.LayerNorm(channels)

    def scores_values(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The ego query's scaled scores against every agent [N, heads, A] and the agents' values
        [N, A, heads, C / heads], from tokens [N, A, C] (agent 0 the ego) and the weights of ``self.attn``."""
        N, A, C = tokens.shape
        h = self.attn.num_heads
        w, b = self.attn.in_proj_weight, self.attn.in_proj_bias
        q = nn.functional.linear(tokens[:, 0], w[:C], b[:C]).view(N, h, C // h)
        k = nn.functional.linear(tokens, w[C : 2 * C], b[C : 2 * C]).view(N, A, h, C // h)
        v = nn.functional.linear(tokens, w[2 * C :], b[2 * C :]).view(N, A, h, C // h)
        return torch.einsum("nhd,nahd->nha", q, k) / (C // h) ** 0.5, v

    def mix(self, scores: torch.Tensor, values: torch.Tensor, missing: torch.Tensor) -> torch.Tensor:
        """Softmax over the agents present (``missing`` [N, A] excluded) and the output projection, [N, C]."""
        N, _, h, d = values.shape
        weights = torch.softmax(scores.masked_fill(missing[:, None, :], float("-inf")).float(), dim=-1)
        out = torch.einsum("nha,nahd->nhd", weights.to(values.dtype), values)
        return self.attn.out_proj(out.reshape(N, h * d))

    def mix_submasks(self, scores: torch.Tensor, values: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        """``mix`` of every cell under each of several agent sets: scores [N, heads, A] and values
        [N, A, heads, d] of the cells' agents, ``present`` [Q, A] (bool, each set) -> [N, Q, C]."""
        N, _, h, d = values.shape
        hidden = scores[:, None].masked_fill(~present[None, :, None, :], float("-inf"))  # [N, Q, heads, A]
        weights = torch.softmax(hidden.float(), dim=-1).to(values.dtype)
        return self.attn.out_proj(torch.einsum("nqha,nahd->nqhd", weights, values).reshape(N, len(present), h * d))

    def attend(self, tokens: torch.Tensor, missing: torch.Tensor) -> torch.Tensor:
        """Multi-head attention of the ego token (agent 0) over the agents of each cell, [N, A, C] -> [N, C],
        with the weights of ``self.attn``. Written out (A is at most a few agents) rather than through
        ``nn.MultiheadAttention``, whose cuDNN attention kernel fails on CUDA for the ~10^5 cells of a map."""
        return self.mix(*self.scores_values(tokens), missing)

    def finish(self, ego: torch.Tensor, attended: torch.Tensor) -> torch.Tensor:
        """The residual LayerNorm and feed-forward layer after the attention, [N, C]."""
        x = self.norm1(ego + attended)
        return self.norm2(x + self.ffn(x))

    def ego_only(self, ego: torch.Tensor) -> torch.Tensor:
        """``attend`` where only the ego provides the cell: softmax over one key is 1, the output is the
        ego's projected value, [N, C] -> [N, C]."""
        C = ego.shape[-1]
        w, b = self.attn.in_proj_weight, self.attn.in_proj_bias
        return self.attn.out_proj(nn.functional.linear(ego, w[2 * C :], b[2 * C :]))

    def forward(self, features: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        """
        Args:
            features: [B, A, C, H, W], agent 0 the ego, partners already in the ego frame.
            present: [B, A, H, W] bool, which agents provide each cell (agent 0 must be True everywhere).

        Returns:
            Fused features [B, C, H, W]. Attention runs only on the cells some partner sent (with sparse
            messages a few per cent of them); the others take ``ego_only``, its exact value there.
        """
        B, A, C, H, W = features.shape
        ego = features[:, 0].permute(0, 2, 3, 1).reshape(B * H * W, C)
        shared = present[:, 1:].any(1).reshape(-1) if A > 1 else torch.zeros_like(ego[:, 0], dtype=torch.bool)
        cells, alone = torch.nonzero(shared).flatten(), torch.nonzero(~shared).flatten()
        attended = torch.zeros_like(ego)
        if len(alone):
            attended = attended.index_copy(0, alone, self.ego_only(ego[alone]).to(ego.dtype))
        if len(cells):
            tokens = features.permute(0, 3, 4, 1, 2).reshape(B * H * W, A, C)[cells]
            missing = ~present.permute(0, 2, 3, 1).reshape(B * H * W, A)[cells]
            attended = attended.index_copy(0, cells, self.attend(tokens, missing).to(ego.dtype))
        return self.finish(ego, attended).view(B, H, W, C).permute(0, 3, 1, 2)


class MaxFusion(nn.Module):
    """Element-wise max over the agents that provide each cell."""

    def forward(self, features: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
        masked = torch.where(present[:, :, None], features, torch.full_like(features, -torch.inf))
        return masked.amax(dim=1)
