"""Confidence-guided messages (paper Sec. II-B, Eqs. 1-2): confidence map, mask, sparse features, bits."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from agcp_mj.comm.payload import mask_payload_bits


def confidence_map(heatmap_logits: torch.Tensor, smooth_sigma_cells: float = 1.0, kernel: int = 5) -> torch.Tensor:
    """C = max over classes of sigmoid(head) [B, H, W] from logits [B, K, H, W], optionally smoothed by a
    normalized Gaussian (``smooth_sigma_cells`` <= 0: no smoothing)."""
    conf = torch.sigmoid(heatmap_logits).amax(dim=1)
    if smooth_sigma_cells <= 0:
        return conf
    r = torch.arange(kernel, dtype=conf.dtype, device=conf.device) - (kernel - 1) / 2
    g = torch.exp(-0.5 * (r / smooth_sigma_cells) ** 2)
    g2 = (g[:, None] * g[None, :]) / (g.sum() ** 2)
    return torch.nn.functional.conv2d(conf[:, None], g2[None, None], padding=kernel // 2)[:, 0]


@dataclass(frozen=True)
class Message:
    features: torch.Tensor
    """Sparse features Z = F * M [B, C, H, W]."""
    mask: torch.Tensor
    """M [B, H, W] (bool): the transmitted cells."""
    bits: torch.Tensor
    """Payload [B] in bits (``agcp_mj.comm.payload``)."""

    @property
    def mask_ratio(self) -> torch.Tensor:
        """Share of cells *not* sent [B] (the paper's compression ratio)."""
        return 1.0 - self.mask.flatten(1).float().mean(1)


def send_mask(confidence: torch.Tensor, tau: float) -> torch.Tensor:
    """Eq. 1: M = C > tau, the cells a partner transmits."""
    return confidence > tau


def make_message(
    features: torch.Tensor, confidence: torch.Tensor, tau: float, is_ego: bool = False, bits_per_value: int = 8
) -> Message:
    """Mask M = C > tau (Eq. 1; the ego is never masked) and sparse Z = F * M (Eq. 2) of features
    [B, C, H, W] with confidence [B, H, W]."""
    mask = torch.ones_like(confidence, dtype=torch.bool) if is_ego else send_mask(confidence, tau)
    sparse = features * mask[:, None].to(features.dtype)
    bits = (
        torch.zeros(len(mask), dtype=torch.float64)
        if is_ego
        else mask_payload_bits(mask, features.shape[1], bits_per_value)
    )
    return Message(sparse, mask, bits)
