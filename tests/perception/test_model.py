"""The cooperative detector assembled: frames, shapes, partners that send nothing change nothing."""

import math

import pytest
import torch

from agcp_mj.perception.config import BevGridCfg, PerceptionCfg
from agcp_mj.perception.message import make_message
from agcp_mj.perception.model import CoopDetector, level_frame

TINY = PerceptionCfg(
    grid=BevGridCfg(x_range_m=(-16.0, 16.0), y_range_m=(-8.0, 8.0), pillar_m=0.5),
    channels=8,
    widths=(8, 16, 16),
    depth=1,
    up_channels=8,
    features=8,
    heads=2,
    heights="sensor",  # the clouds below are in the sensor's level frame: a UAV's road 50 m down
)


def test_level_frame_removes_the_tilt_of_a_downward_sensor():
    # a UAV sensor looking down (rotation of 180 deg about x) 50 m up: a point straight below reads z = -50
    rot = torch.tensor([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    pts = torch.tensor([[0.0, 0.0, 50.0, 0.3], [10.0, 0.0, 50.0, 0.3]])
    level = level_frame(pts, rot)
    assert level[:, :3].tolist() == [[0.0, 0.0, -50.0], [10.0, 0.0, -50.0]]
    yaw = math.pi / 2
    r = torch.tensor([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    assert level_frame(torch.tensor([[5.0, 0.0, 0.0]]), r)[0].tolist() == pytest.approx([5.0, 0.0, 0.0], abs=1e-6)


def test_encode_and_fuse_shapes_and_absent_partners():
    torch.manual_seed(0)
    model = CoopDetector(TINY).eval()
    gen = torch.Generator().manual_seed(1)
    clouds = [
        torch.cat(
            [
                torch.rand(500, 2, generator=gen) * 20 - 10,
                torch.rand(500, 1, generator=gen) - 1.5,
                torch.rand(500, 1, generator=gen),
            ],
            1,
        )
        for _ in range(3)
    ]
    clouds[2][:, 2] -= 50.0  # the UAV's points lie 50 m below it
    with torch.no_grad():
        feats = model.encode(clouds, ["cav", "cav", "uav"])
    H, W = TINY.grid.ny, TINY.grid.nx
    assert feats.features.shape == (3, 8, H, W) and feats.confidence.shape == (3, H, W)
    assert float(feats.features[2].abs().sum()) > 0  # the UAV encoder saw its points
    ego = feats.features[:1]
    with torch.no_grad():
        alone = model.fuse(ego, torch.zeros(0, 8, H, W), torch.zeros(0, H, W, dtype=torch.bool), torch.zeros(0, 3))
        silent = make_message(feats.features[1:], feats.confidence[1:], tau=1.0)  # sends nothing
        poses = torch.tensor([[3.0, 1.0, 0.2], [-4.0, 0.0, 1.0]])
        with_silent = model.fuse(ego, silent.features, silent.mask, poses)
        full = make_message(feats.features[1:], feats.confidence[1:], tau=0.0)
        with_full = model.fuse(ego, full.features, full.mask, poses)
    assert alone.shape == (1, 9, H, W)
    assert torch.allclose(with_silent, alone, atol=1e-5)
    assert not torch.allclose(with_full, alone, atol=1e-3)


def test_cpu_inference_per_agent_equals_the_batched_network():
    """On the CPU, eval-mode encoding runs the convolutions one agent at a time (faster there); the result
    is the batched network's up to float rounding (oneDNN may pick another kernel for a batch of one)."""
    torch.manual_seed(0)
    model = CoopDetector(TINY).eval()
    gen = torch.Generator().manual_seed(2)
    clouds = [  # four different clouds in the grid, so that a mixed-up agent order cannot pass
        torch.cat([torch.rand(400, 2, generator=gen) * 12 - 6, torch.rand(400, 2, generator=gen) - 1], 1)
        for _ in range(4)
    ]
    with torch.no_grad():
        got = model.encode(clouds, ["cav"] * 4)
        canvases = model.encoders["cav"](torch.cat(clouds), torch.arange(4).repeat_interleave(400), 4)
        features = model.neck(model.backbone(canvases))
        head = model.head(features)
    assert torch.allclose(got.features, features, rtol=0, atol=1e-6) and torch.allclose(
        got.head, head, rtol=0, atol=1e-6
    )
    assert not torch.equal(got.features[0], torch.zeros_like(got.features[0]))
    assert not torch.allclose(got.features[0], got.features[1], rtol=0, atol=1e-3)


def test_max_fusion_variant_and_bad_config():
    model = CoopDetector(PerceptionCfg(**{**TINY.__dict__, "fusion": "max"}))
    assert model.fusion.__class__.__name__ == "MaxFusion"
    with pytest.raises(ValueError, match=r"PerceptionCfg\.fusion"):
        PerceptionCfg(fusion="mean")
    with pytest.raises(ValueError, match=r"PerceptionCfg\.grid"):
        PerceptionCfg(grid=BevGridCfg(x_range_m=(-10.0, 10.0), y_range_m=(-5.0, 5.0), pillar_m=1.0))
