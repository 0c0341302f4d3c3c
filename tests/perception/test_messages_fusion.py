"""Confidence masks and payloads, warping a known cell by a known transform, attention and max fusion."""

import math

import pytest
import torch

from agcp_mj.perception.config import BevGridCfg
from agcp_mj.perception.fusion import AttentionFusion, MaxFusion, warp_to_ego, warp_to_ego_at
from agcp_mj.perception.message import confidence_map, make_message

GRID = BevGridCfg(x_range_m=(-16.0, 16.0), y_range_m=(-8.0, 8.0), pillar_m=1.0)  # 32 x 16 cells


def cell_of(x: float, y: float) -> tuple[int, int]:
    return int(y - GRID.y_range_m[0]), int(x - GRID.x_range_m[0])


def test_mask_ratio_rises_with_tau_and_the_ego_is_never_masked():
    torch.manual_seed(0)
    logits = torch.randn(1, 1, 16, 32) * 3
    conf = confidence_map(logits, smooth_sigma_cells=0)
    feats = torch.randn(1, 8, 16, 32)
    ratios = [float(make_message(feats, conf, tau).mask_ratio) for tau in (0.0, 0.3, 0.6, 0.9, 1.0)]
    assert ratios == sorted(ratios) and ratios[0] == 0.0 and ratios[-1] == 1.0
    ego = make_message(feats, conf, 0.99, is_ego=True)
    assert bool(ego.mask.all()) and float(ego.mask_ratio) == 0.0
    msg = make_message(feats, conf, 0.5)
    n = int(msg.mask.sum())
    assert float(msg.bits[0]) == n * 8 * 8 + min(16 * 32, n * (4 + 5)) + 1
    assert torch.all(msg.features[:, :, ~msg.mask[0]] == 0)


def test_smoothing_keeps_a_constant_map_and_spreads_a_peak():
    flat = confidence_map(torch.zeros(1, 1, 9, 9))
    assert torch.allclose(flat[0, 2:-2, 2:-2], torch.full((5, 5), 0.5))
    peak = torch.full((1, 1, 9, 9), -20.0)
    peak[0, 0, 4, 4] = 20.0
    smooth = confidence_map(peak)
    assert float(smooth[0, 4, 4]) < 1.0 and 0.05 < float(smooth[0, 4, 5]) < float(smooth[0, 4, 4])
    assert float(smooth.sum()) == pytest.approx(1.0, abs=1e-6)  # a normalized kernel keeps the mass


@pytest.mark.parametrize(
    ("pose", "src", "dst"),
    [
        ((5.0, 2.0, 0.0), (0.5, 0.5), (5.5, 2.5)),  # a partner 5 m ahead and 2 m left: its origin cell moves there
        ((0.0, 0.0, math.pi / 2), (3.5, 0.5), (-0.5, 3.5)),  # rotated a quarter turn: its +x axis is the ego's +y
    ],
)
def test_warp_moves_a_feature_to_the_right_cell(pose, src, dst):
    feats = torch.zeros(1, 1, GRID.ny, GRID.nx)
    feats[0, 0][cell_of(*src)] = 1.0
    warped = warp_to_ego(feats, torch.tensor([pose]), GRID)[0, 0]
    assert cell_of(*dst) == tuple(int(i) for i in torch.nonzero(warped > 0.5)[0])
    assert float(warped.sum()) == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("density", [0.9, 0.05])  # the whole-map path and the per-cell path
def test_a_warp_at_some_cells_equals_the_whole_warp_there_and_is_zero_elsewhere(density):
    torch.manual_seed(0)
    features = torch.randn(3, 4, GRID.ny, GRID.nx)
    poses = torch.tensor([[1.3, -0.7, 0.4], [-2.0, 0.5, 2.9], [0.2, 0.1, -1.2]])
    where = torch.rand(3, GRID.ny, GRID.nx) < density
    at = warp_to_ego_at(features, poses, GRID, where)
    assert torch.equal(at, warp_to_ego(features, poses, GRID) * where[:, None])  # bit for bit


def test_attention_fusion_ignores_absent_partners_and_their_order():
    torch.manual_seed(0)
    fusion = AttentionFusion(8, heads=2).eval()
    feats = torch.randn(1, 3, 8, 4, 5)
    present = torch.ones(1, 3, 4, 5, dtype=torch.bool)
    alone = present.clone()
    alone[:, 1:] = False
    ego_only = fusion(feats[:, :1], present[:, :1])
    assert torch.allclose(fusion(feats, alone), ego_only, atol=1e-5)  # absent partners change nothing
    swapped = fusion(feats[:, [0, 2, 1]], present)
    assert torch.allclose(fusion(feats, present), swapped, atol=1e-5)
    assert not torch.allclose(fusion(feats, present), ego_only, atol=1e-3)  # present partners do


def test_max_fusion():
    feats = torch.tensor([1.0, 5.0, 3.0]).view(1, 3, 1, 1, 1)
    present = torch.tensor([True, False, True]).view(1, 3, 1, 1)
    assert float(MaxFusion()(feats, present)) == 3.0


def test_written_out_attention_equals_torch_multihead_attention():
    torch.manual_seed(0)
    fusion = AttentionFusion(16, heads=4).eval()
    tokens = torch.randn(50, 5, 16)
    missing = torch.rand(50, 5) < 0.4
    missing[:, 0] = False  # the ego is always there
    with torch.no_grad():
        ref, _ = fusion.attn(tokens[:, :1], tokens, tokens, key_padding_mask=missing, need_weights=False)
        assert torch.allclose(fusion.attend(tokens, missing), ref[:, 0], atol=1e-5)


def test_attention_runs_only_where_partners_sent_and_equals_the_dense_result():
    torch.manual_seed(1)
    fusion = AttentionFusion(8, heads=2).eval()
    feats = torch.randn(2, 4, 8, 6, 7)
    present = torch.rand(2, 4, 6, 7) < 0.15
    present[:, 0] = True
    with torch.no_grad():
        got = fusion(feats, present)
        tokens = feats.permute(0, 3, 4, 1, 2).reshape(-1, 4, 8)
        missing = ~present.permute(0, 2, 3, 1).reshape(-1, 4)
        x = fusion.norm1(tokens[:, 0] + fusion.attend(tokens, missing))  # every cell through attention
        dense = fusion.norm2(x + fusion.ffn(x)).view(2, 6, 7, 8).permute(0, 3, 1, 2)
    assert torch.allclose(got, dense, atol=1e-5)
    assert 0 < int(present[:, 1:].any(1).sum()) < 2 * 6 * 7  # both kinds of cells were there
