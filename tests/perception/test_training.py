"""Targets encode the boxes they came from, and a tiny detector's loss falls when trained on them."""

import pytest
import torch

from agcp_mj.perception.config import BevGridCfg
from agcp_mj.perception.detector import BevBackbone, CenterHead, decode
from agcp_mj.perception.pillars import PillarEncoder
from agcp_mj.perception.targets import focal_loss, head_loss, make_targets

GRID = BevGridCfg(x_range_m=(-16.0, 16.0), y_range_m=(-8.0, 8.0), pillar_m=0.5)


def box_points(box: list[float], n: int, gen: torch.Generator) -> torch.Tensor:
    """Points on the sides of a box (a crude LiDAR return), with intensity 0.5."""
    x, y, z, length, width, height, _ = box
    u = torch.rand(n, 3, generator=gen) - 0.5
    side = torch.randint(0, 2, (n,), generator=gen).bool()
    u[side, 1] = torch.sign(u[side, 1]) * 0.5
    u[~side, 0] = torch.sign(u[~side, 0]) * 0.5
    pts = torch.stack([x + u[:, 0] * length, y + u[:, 1] * width, z - 0.8 + (u[:, 2] + 0.5) * height], 1)
    return torch.cat([pts, torch.full((n, 1), 0.5)], 1)


def test_targets_decode_back_to_their_boxes():
    boxes = torch.tensor([[3.3, -2.1, -0.8, 4.5, 1.9, 1.6, 0.3], [-9.0, 4.0, -0.7, 9.0, 2.5, 3.5, -1.2]])
    t = make_targets([boxes], GRID)
    head = torch.cat([torch.where(t["heatmap"] == 1, 8.0, -8.0)[:, None], t["regression"]], 1)
    det = decode(head, GRID)[0]
    order = torch.argsort(det.boxes[:, 0], descending=True)
    assert torch.allclose(det.boxes[order], boxes, atol=1e-4)
    assert int(t["centre"].sum()) == 2 and float(t["heatmap"].max()) == 1.0


def test_axis_targets_are_the_same_for_a_box_and_its_turned_twin_and_decode_to_the_same_box():
    from agcp_mj.perception.boxes import bev_iou

    box = torch.tensor([[3.3, -2.1, -0.8, 4.5, 1.9, 1.6, 2.5]])  # 143 degrees: decodes to -37 (the same box)
    twin = box.clone()
    twin[0, 6] -= torch.pi
    a, b = make_targets([box], GRID, yaw="axis"), make_targets([twin], GRID, yaw="axis")
    assert torch.allclose(a["regression"], b["regression"], atol=1e-6)
    d = make_targets([box], GRID), make_targets([twin], GRID)  # the direction targets tell them apart
    assert not torch.allclose(d[0]["regression"], d[1]["regression"], atol=1e-3)
    head = torch.cat([torch.where(a["heatmap"] == 1, 8.0, -8.0)[:, None], a["regression"]], 1)
    det = decode(head, GRID, yaw="axis")[0]
    assert -torch.pi / 2 < float(det.boxes[0, 6]) <= torch.pi / 2
    assert float(det.boxes[0, 6]) == pytest.approx(2.5 - torch.pi, abs=1e-4)
    assert float(bev_iou(det.boxes, box)[0, 0]) == pytest.approx(1.0, abs=1e-4)


def test_focal_loss_is_lower_for_better_predictions():
    target = torch.zeros(1, 8, 8)
    target[0, 3, 3] = 1.0
    good = torch.full((1, 8, 8), -6.0)
    good[0, 3, 3] = 6.0
    assert focal_loss(good, target) < focal_loss(torch.zeros(1, 8, 8), target)


def test_a_tiny_detector_learns():
    gen = torch.Generator().manual_seed(0)
    torch.manual_seed(0)
    encoder = PillarEncoder(GRID, channels=16)
    backbone = BevBackbone(16, widths=(16, 24, 32), depth=1, up_channels=16)
    head = CenterHead(backbone.out_channels, hidden=32)
    params = [*encoder.parameters(), *backbone.parameters(), *head.parameters()]
    opt = torch.optim.Adam(params, lr=3e-3)
    boxes = [
        torch.tensor([[4.0, 2.0, -0.8, 4.5, 1.9, 1.6, 0.0], [-6.0, -3.0, -0.8, 4.5, 1.9, 1.6, 1.0]]),
        torch.tensor([[0.0, 0.0, -0.8, 4.5, 1.9, 1.6, 0.5]]),
    ]
    targets = make_targets(boxes, GRID)
    points = [torch.cat([box_points(b.tolist(), 300, gen) for b in bx]) for bx in boxes]
    batch = torch.cat([torch.full((len(p),), i) for i, p in enumerate(points)])
    cloud = torch.cat(points)
    losses = []
    for _ in range(60):
        out = head(backbone(encoder(cloud, batch, 2)))
        loss = head_loss(out, targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]
    assert losses[-1] == pytest.approx(min(losses), rel=0.5)


def test_balanced_single_agent_loss_weighs_a_rare_view_like_a_common_one():
    from agcp_mj.perception.config import PerceptionCfg
    from agcp_mj.perception.model import CoopDetector
    from agcp_mj.perception.training import single_agent_loss

    grid = BevGridCfg(x_range_m=(-12.8, 12.8), y_range_m=(-6.4, 6.4), pillar_m=0.4)
    model = CoopDetector(PerceptionCfg(grid=grid))
    H, W = grid.ny // model.stride, grid.nx // model.stride
    head = torch.zeros(3, 9, H, W)
    car = lambda x, y: [x, y, 0.8, 4.5, 1.9, 1.6, 0.0]  # noqa: E731
    boxes = [torch.tensor([car(0.0, 0.0), car(6.0, 2.0)]), torch.tensor([car(8.0, -2.0)]), torch.tensor([car(-6, 1)])]
    types = ["cav", "cav", "rsu"]
    cavs = head_loss(head[:2], make_targets(boxes[:2], grid, model.stride))
    rsu = head_loss(head[2:], make_targets(boxes[2:], grid, model.stride))
    pooled = head_loss(head, make_targets(boxes, grid, model.stride))
    assert float(single_agent_loss(model, head, boxes, types, False)) == pytest.approx(float(pooled))
    assert float(single_agent_loss(model, head, boxes, types, True)) == pytest.approx(float((cavs + rsu) / 2))
    # pooled, the RSU's one target is one of four peaks; balanced, its loss is half of the total
    assert float(pooled) != pytest.approx(float((cavs + rsu) / 2))


def test_turning_an_agents_frame_keeps_the_world_where_it_is():
    from agcp_mj.perception.samples import Frame, boxes_in_level_frame, relative_poses, turn_frames

    gen = torch.Generator().manual_seed(0)
    poses = torch.tensor([[0.0, 0.0, 1.8, 0.0], [30.0, -4.0, 6.5, 2.356]], dtype=torch.float64)
    pts = [torch.rand(50, 4, generator=gen, dtype=torch.float64) * 40 - 20 for _ in range(2)]
    boxes = torch.tensor([[20.0, 3.0, 0.8, 4.5, 1.9, 1.6, 0.2]], dtype=torch.float64)
    frame = Frame(points=pts, types=["cav", "rsu"], poses=poses, boxes=boxes, hits=torch.ones(2, 1),
                  own_vehicle=torch.tensor([-1, -1]))  # fmt: skip
    turned = turn_frames(frame, torch.tensor([0.0, -0.785]))

    def in_ego(f: Frame) -> torch.Tensor:  # the RSU's points in the ego's level frame
        rel = relative_poses(f.poses[0], f.poses[1:])[0]
        c, s = torch.cos(rel[2]), torch.sin(rel[2])
        x, y = f.points[1][:, 0], f.points[1][:, 1]
        return torch.stack([rel[0] + c * x - s * y, rel[1] + s * x + c * y], 1)

    assert torch.allclose(in_ego(turned), in_ego(frame), atol=1e-9)
    assert torch.equal(turned.points[0], frame.points[0]) and torch.equal(turned.points[1][:, 2:], pts[1][:, 2:])
    # the car ran at 0.2 - 2.356 rad in the RSU's frame, 45 degrees off its x axis; turned, 0.785 less off it
    before, after = (boxes_in_level_frame(boxes, f.poses[1])[0] for f in (frame, turned))
    assert float(after[6]) == pytest.approx(float(before[6]) + 0.785)
    assert float(torch.linalg.norm(after[:2])) == pytest.approx(float(torch.linalg.norm(before[:2])))
