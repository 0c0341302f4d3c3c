"""Preprocessing and the pillar encoder: frames, crops, downsampling, where a point lands on the canvas."""

import math

import pytest
import torch

from agcp_mj.perception.config import BevGridCfg
from agcp_mj.perception.pillars import PillarEncoder, crop, transform_points, voxel_downsample

SMALL = BevGridCfg(x_range_m=(-8.0, 8.0), y_range_m=(-4.0, 4.0), z_range_m=(-3.0, 1.0), pillar_m=0.5)


def test_paper_grid_is_704_by_200():
    g = BevGridCfg()
    assert (g.nx, g.ny) == (704, 200)
    with pytest.raises(ValueError, match=r"BevGridCfg\.x_range_m"):
        BevGridCfg(x_range_m=(-10.0, 10.1))


def test_transform_rotates_then_translates_and_keeps_intensity():
    yaw = math.pi / 2
    rot = torch.tensor([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    pts = torch.tensor([[1.0, 0.0, 0.0, 0.7]])
    out = transform_points(pts, rot, torch.tensor([10.0, 0.0, 1.0]))
    assert out[0].tolist() == pytest.approx([10.0, 1.0, 1.0, 0.7], abs=1e-6)


def test_crop_and_voxel_downsample():
    pts = torch.tensor([[0.0, 0.0, 0.0, 1.0], [7.99, 3.99, 0.99, 1.0], [8.0, 0.0, 0.0, 1.0], [0.0, 0.0, -3.5, 1.0]])
    assert crop(pts, SMALL).tolist() == [True, True, False, False]
    cloud = torch.tensor([[0.1, 0.1, 0.1, 0.2], [0.3, 0.3, 0.3, 0.4], [1.1, 0.1, 0.1, 1.0]])
    down = voxel_downsample(cloud, 0.5)
    assert len(down) == 2
    assert sorted(down[:, 3].tolist()) == pytest.approx([0.3, 1.0])  # the mean of the first voxel's two points


def test_a_point_lands_in_its_cell_and_empty_cells_stay_zero():
    torch.manual_seed(0)
    enc = PillarEncoder(SMALL, channels=8).eval()
    pts = torch.tensor([[2.1, -1.3, 0.0, 0.5], [2.2, -1.2, 0.2, 0.5], [-7.9, 3.9, 0.0, 1.0]])
    canvas = enc(pts, torch.tensor([0, 0, 1]), batch_size=2)
    assert canvas.shape == (2, 8, SMALL.ny, SMALL.nx)
    ix, iy = int((2.1 + 8.0) / 0.5), int((-1.3 + 4.0) / 0.5)
    occupied = canvas.abs().sum(1) > 0
    assert occupied[0].nonzero().tolist() == [[iy, ix]]  # both points in one pillar, world 0 only
    assert occupied[1].nonzero().tolist() == [[int((3.9 + 4) / 0.5), 0]]
    empty = enc(torch.zeros(0, 4), torch.zeros(0, dtype=torch.long), batch_size=1)
    assert torch.count_nonzero(empty) == 0
