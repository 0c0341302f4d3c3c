"""Box-level merging of the partners' messages: boxes land where the partner's pose puts them, a message's
unsent cells give no box, NMS keeps the best of overlapping boxes, and a box-merged trace replays its live
episode exactly (``tests/env/test_record.py``)."""

import math

import torch

from agcp_mj.perception.ap import frame_aps
from agcp_mj.perception.boxmerge import BoxMerger, boxes_to_ego, merge_detections, message_detections, message_heads
from agcp_mj.perception.config import BevGridCfg, PerceptionCfg
from agcp_mj.perception.detector import Detections
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.subsets import all_subsets, many_subset_aps

GRID = BevGridCfg(x_range_m=(-16.0, 16.0), y_range_m=(-8.0, 8.0), pillar_m=0.5)


def _car(x: float, y: float, yaw: float = 0.0) -> list[float]:
    return [x, y, 0.8, 4.5, 1.9, 1.6, yaw]


def test_a_partners_box_moves_into_the_ego_frame_through_its_pose():
    # 10 m ahead of a partner that stands at (5, 5) facing +y (90 deg): 10 m up the ego's y axis from it
    box = torch.tensor([_car(10.0, 0.0, 0.0)])
    moved = boxes_to_ego(box, torch.tensor([5.0, 5.0, math.pi / 2]))
    assert torch.allclose(moved[0, :2], torch.tensor([5.0, 15.0]), atol=1e-6)
    assert math.isclose(float(moved[0, 6]), math.pi / 2, abs_tol=1e-6)
    assert torch.equal(moved[0, 2:6], box[0, 2:6])  # height and size unchanged


def test_nms_keeps_the_higher_scored_of_overlapping_boxes_and_every_separate_one():
    ego = Detections(torch.tensor([_car(0.0, 0.0), _car(10.0, 0.0)]), torch.tensor([0.6, 0.5]))
    partner = Detections(torch.tensor([_car(0.3, 0.1), _car(-10.0, 3.0)]), torch.tensor([0.9, 0.4]))
    merged = merge_detections([ego, partner])
    assert torch.allclose(merged.scores, torch.tensor([0.9, 0.5, 0.4]))
    assert torch.equal(merged.boxes[0], partner.boxes[0])


def _peaked_model() -> CoopDetector:
    """A tiny detector whose head scores every cell 0.99 with a 4 x 2 m box at the cell centre, yaw 0."""
    model = CoopDetector(PerceptionCfg(grid=GRID, channels=8, widths=(8, 16), up_channels=8, features=8)).eval()
    last = model.head.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([4.6, 0.0, 0.0, 0.8, math.log(4.0), math.log(2.0), math.log(1.5), 0.0, 1.0]))
    return model


def test_a_message_gives_boxes_only_at_the_cells_it_sent():
    model = _peaked_model()
    H, W = GRID.ny, GRID.nx
    features = torch.zeros(2, 8, H, W)
    mask = torch.zeros(2, H, W, dtype=torch.bool)
    mask[0, H // 2, W // 2 + 4] = True  # partner 0 sends one cell, 2 m ahead of itself (cells of 0.5 m)
    poses = torch.tensor([[3.0, -2.0, 0.0], [0.0, 0.0, 0.0]])
    dets = message_detections(model, features, mask, poses)
    assert len(dets[1].boxes) == 0  # nothing sent, nothing seen
    (box,) = dets[0].boxes
    assert torch.allclose(box[:2], torch.tensor([3.0 + 2.25, -2.0 + 0.25]), atol=1e-5)  # the cell centre, moved
    far = message_detections(model, features, mask, torch.tensor([[40.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert len(far[0].boxes) == 0  # centred off the ego's grid: dropped


def test_merged_subsets_score_what_their_members_see():
    model = _peaked_model()
    ego = Detections(torch.tensor([_car(0.0, 4.0)]), torch.tensor([0.8]))
    empty = Detections(torch.zeros(0, 7), torch.zeros(0))
    partners = [Detections(torch.tensor([_car(8.0, 0.0)]), torch.tensor([0.7])), empty]
    merger = BoxMerger(model, ego, partners)
    assert merger.senders == 0b01  # the second partner has no box: it changes no subset
    gt = torch.tensor([_car(0.0, 4.0), _car(8.0, 0.0)])
    include = all_subsets(2)
    (aps,) = many_subset_aps([(merger, include, gt)], chunk=3)
    direct = frame_aps([(d.boxes, d.scores) for d in merger.detections(include)], gt)
    assert aps.tolist() == direct
    assert aps[0] < aps[1] == 1.0 and aps[2] == aps[0] and aps[3] == aps[1]


def test_the_head_at_the_sent_cells_only_equals_the_head_on_the_whole_sparse_map():
    torch.manual_seed(0)
    model = CoopDetector(PerceptionCfg(grid=GRID, channels=8, widths=(8, 16), up_channels=8, features=8)).eval()
    H, W = GRID.ny, GRID.nx
    mask = torch.rand(3, H, W) < torch.tensor([0.1, 0.4, 1.0])[:, None, None]  # sparse, sparse, every cell
    mask[0, 0, :] = True  # cells on the map's edge: their neighbourhoods leave it
    features = torch.randn(3, 8, H, W) * mask[:, None]
    dense = model.head(features)
    fast = message_heads(model.head, features, mask, full=dense)
    sent = mask[:, None].expand_as(dense)
    assert torch.allclose(fast[sent], dense[sent], atol=1e-5)
    assert bool((fast[:, 0][~mask] == -1e4).all())  # no peak where nothing was sent


def test_scoring_every_subset_with_shared_ious_gives_each_subsets_own_ap():
    gen = torch.Generator().manual_seed(3)

    def cars(n: int) -> Detections:
        xy = torch.rand(n, 2, generator=gen) * torch.tensor([30.0, 14.0]) - torch.tensor([15.0, 7.0])
        boxes = torch.tensor([_car(float(x), float(y), 0.3) for x, y in xy])
        return Detections(boxes, torch.rand(n, generator=gen).round(decimals=1))  # ties among the scores

    ego, partners = cars(4), [cars(5), cars(3), cars(6)]
    merger = BoxMerger(_peaked_model(), ego, partners)
    found = torch.cat([ego.boxes[:2], partners[0].boxes[:3], partners[2].boxes[:2], cars(3).boxes])
    moved = found + torch.tensor([0.8, 0.3, 0, 0, 0, 0, 0])
    gts = torch.stack([found, moved])  # two delivery delays: the vehicles where they were, and moved on
    include = all_subsets(3)
    shared = merger.aps(include, gts)
    for row, dets in zip(shared, merger.detections(include), strict=True):
        assert row == [frame_aps([(dets.boxes, dets.scores)], g)[0] for g in gts]
    assert len({a for row in shared for a in row}) > 4  # the subsets and delays differ
