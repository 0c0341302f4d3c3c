"""Payload of a sparse BEV message: the bits a partner actually sends.

Encoding: the values of the transmitted cells (``channels`` values of ``bits_per_value`` bits each, cell by
cell in row-major order) plus an index telling the receiver which cells they are, in whichever of two
encodings is smaller, and one bit saying which:

- bitmap: one bit per BEV cell, H x W bits;
- coordinate list: ceil(log2 H) + ceil(log2 W) bits per transmitted cell.

With the paper's full grid (704 x 200 cells, 64 channels) and 8-bit values a dense map is
704 * 200 * 64 * 8 = 72.1e6 bits, the upper end of Table I's data size (72e6 bits).
"""

from __future__ import annotations

import math

import torch


def index_bits(cells_sent: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Bits of the cheaper index (bitmap or coordinate list) plus the one-bit encoding flag."""
    bitmap = torch.full_like(cells_sent, float(height * width))
    coords = cells_sent * float(math.ceil(math.log2(max(height, 2))) + math.ceil(math.log2(max(width, 2))))
    return torch.minimum(bitmap, coords) + 1.0


def payload_bits(
    cells_sent: torch.Tensor, height: int, width: int, channels: int, bits_per_value: int = 8
) -> torch.Tensor:
    """Bits sent for ``cells_sent`` transmitted cells of an H x W x channels BEV map (0 cells: nothing)."""
    cells = cells_sent.to(torch.float64)
    bits = cells * float(channels * bits_per_value) + index_bits(cells, height, width)
    return torch.where(cells > 0, bits, torch.zeros_like(bits))


def mask_payload_bits(mask: torch.Tensor, channels: int, bits_per_value: int = 8) -> torch.Tensor:
    """``payload_bits`` of boolean masks [..., H, W]."""
    height, width = mask.shape[-2:]
    return payload_bits(mask.flatten(-2).sum(-1).to(torch.float64), height, width, channels, bits_per_value)
