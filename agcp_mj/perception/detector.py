"""BEV backbone and a CenterPoint-style detection head, with decoding to boxes.

Backbone: three stages of 3 x 3 convolutions (strides 2, 2, 2 from the pillar canvas), each upsampled back
to stride 2 by a transposed convolution and concatenated: features at half the canvas resolution.
Neck: a 1 x 1 convolution to D channels and a transposed convolution back to the pillar resolution: the
BEV feature map F [B, D, ny, nx] that agents exchange (the paper's 704 x 200 x 64 map).
Head, per output cell: a vehicle heatmap logit, the sub-cell centre offset (2), z (1), log size (3) and
(sin, cos) of yaw (2). Decoding: sigmoid heatmap, 3 x 3 max-pool peaks, top-K above a score threshold,
then rotated BEV NMS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from agcp_mj.perception.boxes import bev_iou, greedy_nms
from agcp_mj.perception.config import BevGridCfg
from agcp_mj.perception.targets import yaw_from_targets

HEAD_CHANNELS = 1 + 2 + 1 + 3 + 2


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False),
        nn.BatchNorm2d(cout, eps=1e-3, momentum=0.01),
        nn.ReLU(inplace=True),
    )


class BevBackbone(nn.Module):
    """Stages of ``widths`` channels (each ``depth`` convs, first with stride 2), fused at stride 2."""

    def __init__(
        self, in_channels: int, widths: tuple[int, ...] = (64, 128, 256), depth: int = 2, up_channels: int = 128
    ):
        super().__init__()
        self.stages = nn.ModuleList()
        self.ups = nn.ModuleList()
        cin = in_channels
        for i, w in enumerate(widths):
            self.stages.append(nn.Sequential(_conv(cin, w, 2), *[_conv(w, w) for _ in range(depth - 1)]))
            scale = 2**i
            up = (
                nn.ConvTranspose2d(w, up_channels, scale, scale, bias=False)
                if scale > 1
                else nn.Conv2d(w, up_channels, 1, bias=False)
            )
            self.ups.append(nn.Sequential(up, nn.BatchNorm2d(up_channels, eps=1e-3, momentum=0.01), nn.ReLU(True)))
            cin = w
        self.out_channels = up_channels * len(widths)

    def forward(self, canvas: torch.Tensor) -> torch.Tensor:
        """[B, C, ny, nx] -> [B, out_channels, ny / 2, nx / 2] (grid sides divisible by 2^stages)."""
        outs, x = [], canvas
        for stage, up in zip(self.stages, self.ups, strict=True):
            x = stage(x)
            outs.append(up(x))
        return torch.cat(outs, dim=1)


class Neck(nn.Module):
    """Backbone features at stride 2 -> F [B, channels, ny, nx] at the pillar resolution."""

    def __init__(self, in_channels: int, channels: int = 64):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, channels, 1, bias=False),
            nn.BatchNorm2d(channels, eps=1e-3, momentum=0.01),
            nn.ReLU(True),
            nn.ConvTranspose2d(channels, channels, 2, 2, bias=False),
            nn.BatchNorm2d(channels, eps=1e-3, momentum=0.01),
            nn.ReLU(True),
        )

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features)


class CenterHead(nn.Module):
    """1 x 1 head on BEV features -> [B, 9, H, W] (heatmap logit, dx, dy, z, log l, log w, log h, sin, cos)."""

    def __init__(self, in_channels: int, hidden: int = 64, prior: float = 0.01):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, hidden, 3, padding=1), nn.ReLU(True), nn.Conv2d(hidden, HEAD_CHANNELS, 1)
        )
        nn.init.constant_(self.net[-1].bias[:1], float(torch.logit(torch.tensor(prior))))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.net(features)


def is_center_head(head: nn.Module) -> bool:
    """Whether ``head`` is a ``CenterHead``-shaped net (3 x 3 convolution, ReLU, 1 x 1 convolution), whose
    output at a cell depends only on the features of the cell's 3 x 3 neighbourhood."""
    net = getattr(head, "net", None)
    return isinstance(net, nn.Sequential) and len(net) == 3 and net[0].kernel_size == (3, 3)


def neighbours_3x3(cells: torch.Tensor, H: int, W: int) -> torch.Tensor:
    """The flat indices [n, 9] of the 3 x 3 neighbourhood of each cell of ``cells`` [n] (flat indices of an
    H x W map) in the order of a 3 x 3 convolution's weights (dy, then dx); off the map: H * W."""
    y, x = cells // W, cells % W
    out = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inside = (y + dy >= 0) & (y + dy < H) & (x + dx >= 0) & (x + dx < W)
            out.append(torch.where(inside, cells + dy * W + dx, H * W))
    return torch.stack(out, dim=1)


@dataclass(frozen=True)
class Detections:
    boxes: torch.Tensor
    """[K, 7] (x, y, z, l, w, h, yaw) in the ego frame."""
    scores: torch.Tensor
    """[K]"""


def decode(
    head_out: torch.Tensor,
    grid: BevGridCfg,
    stride: int = 2,
    top_k: int = 100,
    score_threshold: float = 0.1,
    nms_iou: float = 0.1,
    yaw: str = "direction",
) -> list[Detections]:
    """Boxes of each batch element from the head output [B, 9, H, W] at ``stride`` x the pillar size; ``yaw``:
    the encoding the head was trained with (``PerceptionCfg.yaw``; ``axis`` decodes to (-90, 90] degrees)."""
    B, _, H, W = head_out.shape
    heat = torch.sigmoid(head_out[:, 0])
    peaks = heat * (heat == nn.functional.max_pool2d(heat[:, None], 3, 1, 1)[:, 0])
    cell = grid.pillar_m * stride
    scores, idx = torch.topk(peaks.flatten(1), min(top_k, H * W))  # [B, k], each row as alone
    iy, ix = idx // W, idx % W
    reg = head_out[:, 1:].flatten(2).gather(2, idx[:, None].expand(B, HEAD_CHANNELS - 1, idx.shape[1]))
    reg = reg.transpose(1, 2)  # [B, k, 8]
    x = grid.x_range_m[0] + (ix.to(reg.dtype) + 0.5 + reg[..., 0]) * cell
    y = grid.y_range_m[0] + (iy.to(reg.dtype) + 0.5 + reg[..., 1]) * cell
    size = torch.exp(reg[..., 3:6])
    angle = yaw_from_targets(reg[..., 6], reg[..., 7], yaw)
    boxes = torch.cat([x[..., None], y[..., None], reg[..., 2:3], size, angle[..., None]], dim=-1)  # [B, k, 7]
    keep = (scores > score_threshold).cpu()  # a prefix of each row: topk sorts descending
    # NMS of every batch element: one IoU call for all (over the longest prefix), the greedy loops in numpy
    longest = int(keep.sum(1).max()) if B else 0
    over = (bev_iou(boxes[:, :longest], boxes[:, :longest]) > nms_iou).cpu().numpy()
    out, host_scores = [], scores.cpu()
    for b in range(B):
        live = torch.nonzero(keep[b]).flatten()  # the peaks above the threshold, in descending score order
        order = live[torch.argsort(host_scores[b, live], descending=True)].numpy()
        kept = torch.as_tensor(order[greedy_nms(over[b][np.ix_(order, order)])], dtype=torch.long).to(boxes.device)
        out.append(Detections(boxes[b, kept], scores[b, kept]))
    return out
