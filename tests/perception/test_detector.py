"""Backbone and head shapes, and decoding a hand-made head output back to the box it encodes."""

import math

import pytest
import torch

from agcp_mj.perception.config import BevGridCfg
from agcp_mj.perception.detector import HEAD_CHANNELS, BevBackbone, CenterHead, decode

GRID = BevGridCfg(x_range_m=(-16.0, 16.0), y_range_m=(-8.0, 8.0), pillar_m=0.5)  # 64 x 32 cells


def test_backbone_and_head_shapes():
    backbone = BevBackbone(8, widths=(8, 16, 32), depth=1, up_channels=8)
    feats = backbone(torch.zeros(2, 8, GRID.ny, GRID.nx))
    assert feats.shape == (2, 24, GRID.ny // 2, GRID.nx // 2)
    out = CenterHead(24, hidden=16)(feats)
    assert out.shape == (2, HEAD_CHANNELS, GRID.ny // 2, GRID.nx // 2)
    assert float(torch.sigmoid(out[:, 0].detach()).mean()) == pytest.approx(0.01, rel=0.5)  # focal-loss prior


def test_decode_recovers_an_encoded_box():
    H, W = GRID.ny // 2, GRID.nx // 2
    head = torch.zeros(1, HEAD_CHANNELS, H, W)
    head[0, 0] = -10.0
    iy, ix = 5, 20  # cell centre: x = -16 + 20.5 * 1.0, y = -8 + 5.5 * 1.0
    yaw = 0.4
    head[0, :, iy, ix] = torch.tensor(
        [4.0, 0.25, -0.25, 0.8, math.log(4.5), math.log(1.9), math.log(1.6), math.sin(yaw), math.cos(yaw)]
    )
    det = decode(head, GRID)[0]
    assert len(det.boxes) == 1
    assert det.boxes[0].tolist() == pytest.approx([-16 + 20.75, -8 + 5.25, 0.8, 4.5, 1.9, 1.6, yaw], abs=1e-5)
    assert float(det.scores[0]) == pytest.approx(float(torch.sigmoid(torch.tensor(4.0))))


def test_decoding_a_batch_equals_decoding_each_map_alone():
    """Random head maps with many overlapping peaks (NMS has work to do), one empty: the batched decoding
    (one IoU call for every map's NMS) gives each map's detections exactly."""
    g = torch.Generator().manual_seed(0)
    head = torch.randn(4, HEAD_CHANNELS, GRID.ny // 2, GRID.nx // 2, generator=g)
    head[:, 3:6] = head[:, 3:6] * 0.3 + 1.0  # boxes of about e^1 = 2.7 m: neighbours overlap
    head[2, 0] = -10.0  # no peak above the threshold
    batch = decode(head, GRID)
    assert [len(d.boxes) for d in batch][2] == 0 and min(len(d.boxes) for i, d in enumerate(batch) if i != 2) > 5
    for b, det in enumerate(batch):
        alone = decode(head[b : b + 1], GRID)[0]
        assert torch.equal(det.boxes, alone.boxes) and torch.equal(det.scores, alone.scores)
