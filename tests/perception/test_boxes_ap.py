"""Rotated BEV IoU, NMS and AP on hand-made cases."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agcp_mj.perception import APAccumulator, bev_corners, bev_iou, frame_ap, frame_aps, rotated_nms, voc_ap


def box(x, y, length=4.0, width=2.0, yaw=0.0):
    return [x, y, 0.8, length, width, 1.6, yaw]


def boxes_t(*rows):
    return torch.tensor(rows, dtype=torch.float64)


def test_iou_of_shifted_and_rotated_boxes():
    iou = bev_iou(
        boxes_t(box(0, 0)),
        boxes_t(box(0, 0), box(1, 0), box(0, 0, yaw=math.pi / 2), box(10, 0), box(0, 0, yaw=math.pi)),
    )
    assert iou[0].tolist() == pytest.approx([1.0, 6 / 10, 4 / 12, 0.0, 1.0])


def test_corners_are_counter_clockwise_and_rotate_with_yaw():
    c = bev_corners(boxes_t(box(1, 2, 4, 2, math.pi / 2)))[0]
    assert np.allclose(c.numpy(), [[0.0, 4.0], [0.0, 0.0], [2.0, 0.0], [2.0, 4.0]], atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=2),
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(1.0, 6.0),
    st.floats(0.5, 3.0),
)
def test_iou_matches_a_monte_carlo_estimate(offset, yaw_a, yaw_b, length, width):
    a, b = boxes_t(box(0, 0, length, width, yaw_a)), boxes_t(box(offset[0], offset[1], 4.0, 1.8, yaw_b))
    rng = np.random.default_rng(0)
    pts = rng.uniform(-7, 7, size=(400_000, 2))  # both boxes lie inside; standard error < 0.005

    def inside(bx):
        x, y, _, ln, wd, _, yaw = bx[0].tolist()
        c, s = math.cos(yaw), math.sin(yaw)
        lx = (pts[:, 0] - x) * c + (pts[:, 1] - y) * s
        ly = -(pts[:, 0] - x) * s + (pts[:, 1] - y) * c
        return (np.abs(lx) <= ln / 2) & (np.abs(ly) <= wd / 2)

    ia, ib = inside(a), inside(b)
    mc = (ia & ib).sum() / max((ia | ib).sum(), 1)
    assert float(bev_iou(a, b)) == pytest.approx(mc, abs=0.02)
    assert float(bev_iou(a, b)) == pytest.approx(float(bev_iou(b, a)), abs=1e-9)


def _clipped_area(a, b):
    """Exact reference: footprint a clipped by the four edges of footprint b (Sutherland-Hodgman, scalar
    Python in float64), shoelace area of what is left."""
    poly = [tuple(p) for p in bev_corners(boxes_t(a))[0].tolist()]
    cb = [tuple(p) for p in bev_corners(boxes_t(b))[0].tolist()]
    for (ax, ay), (bx, by) in zip(cb, cb[1:] + cb[:1], strict=True):
        side = lambda p: (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax)  # noqa: E731, B023
        out = []
        for cur, nxt in zip(poly, poly[1:] + poly[:1], strict=True):
            if side(cur) >= 0:
                out.append(cur)
            if (side(cur) >= 0) != (side(nxt) >= 0):
                t = side(cur) / (side(cur) - side(nxt))
                out.append((cur[0] + t * (nxt[0] - cur[0]), cur[1] + t * (nxt[1] - cur[1])))
        poly = out
        if not poly:
            return 0.0
    return 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(poly, poly[1:] + poly[:1], strict=True)))


def test_iou_matches_exact_clipping_in_batches_and_both_precisions():
    """Random pairs 50 m from the origin (as in the ego frame), plus identical, quarter-turned, nested, corner-
    and edge-touching pairs, against the scalar reference; float32 within 1e-4 of IoU; a batch of
    [2, N] x [2, M] boxes equals its rows computed alone."""
    rng = np.random.default_rng(3)
    pairs = []
    for _ in range(300):
        shape = lambda: (rng.uniform(1, 6), rng.uniform(0.5, 3), rng.uniform(-4, 4))  # noqa: E731
        a = box(50 + rng.uniform(-1, 1), -20 + rng.uniform(-1, 1), *shape())
        b = box(a[0] + rng.uniform(-4, 4), a[1] + rng.uniform(-4, 4), *shape())
        pairs.append((a, b))
    pairs += [(box(50, 3), box(50, 3)), (box(50, 3), box(50, 3, yaw=math.pi / 2)), (box(50, 3), box(50, 3, 2, 1, 0.3)),
              (box(0, 0), box(4, 2)), (box(0, 0), box(4, 0)), (box(0, 0), box(0, 2, yaw=math.pi))]  # fmt: skip
    a, b = boxes_t(*[p[0] for p in pairs]), boxes_t(*[p[1] for p in pairs])
    iou = bev_iou(a[:, None], b[:, None])[:, 0, 0]
    for (pa, pb), got in zip(pairs, iou.tolist(), strict=True):
        inter = _clipped_area(pa, pb)
        assert got == pytest.approx(inter / (pa[3] * pa[4] + pb[3] * pb[4] - inter), abs=1e-9)
    assert iou[-6:].tolist() == pytest.approx([1.0, 4 / 12, 2 / 8, 0.0, 0.0, 0.0], abs=1e-9)
    assert (bev_iou(a[:, None].float(), b[:, None].float())[:, 0, 0].double() - iou).abs().max() < 1e-4
    batch = bev_iou(a[:20].view(2, 10, 7), b[:30].view(2, 15, 7))
    assert torch.equal(batch[1], bev_iou(a[10:20], b[15:30]))


def test_nms_keeps_the_best_of_overlapping_boxes():
    boxes = boxes_t(box(0, 0), box(0.3, 0), box(20, 0), box(20.2, 0.1, yaw=0.1))
    keep = rotated_nms(boxes, torch.tensor([0.6, 0.9, 0.5, 0.7]), 0.3)
    assert keep.tolist() == [1, 3]


def test_ap_perfect_shifted_duplicates_and_empty():
    gt = boxes_t(box(0, 0), box(10, 0), box(20, 5))
    assert frame_ap(gt, torch.tensor([0.9, 0.8, 0.7]), gt) == pytest.approx(1.0)
    shifted = gt.clone()
    shifted[:, 0] += 1.0  # IoU 0.6: a hit at 0.5, a miss at 0.7
    acc = APAccumulator()
    acc.add(shifted, torch.tensor([0.9, 0.8, 0.7]), gt)
    ap = acc.ap()
    assert ap[0.5] == pytest.approx(1.0) and ap[0.7] == pytest.approx(0.0)
    # a duplicate of a found box is a false positive: precision drops after the first hit
    dup = boxes_t(box(0, 0), box(0.1, 0), box(10, 0), box(20, 5))
    assert frame_ap(dup, torch.tensor([0.9, 0.8, 0.7, 0.6]), gt) == pytest.approx(1 / 3 + 2 / 3 * 3 / 4)
    empty = torch.zeros(0, 7, dtype=torch.float64)
    assert frame_ap(empty, torch.zeros(0), empty) == 1.0
    assert frame_ap(gt, torch.tensor([0.9, 0.8, 0.7]), empty) == 0.0
    assert frame_ap(empty, torch.zeros(0), gt) == 0.0


def test_global_sort_across_frames():
    """Frame 1 has a confident false positive, frame 2 a low-score true positive: sorted globally the false
    positive comes first for every frame, not only its own."""
    acc = APAccumulator(iou_thresholds=(0.5,))
    acc.add(boxes_t(box(0, 0), box(50, 50)), torch.tensor([0.5, 0.95]), boxes_t(box(0, 0)))
    acc.add(boxes_t(box(10, 0)), torch.tensor([0.4]), boxes_t(box(10, 0)))
    # global order: FP (0.95), TP (0.5), TP (0.4) -> precision 0, 1/2, 2/3 at recall 0, 1/2, 1
    assert acc.ap()[0.5] == pytest.approx(0.5 * 2 / 3 + 0.5 * 2 / 3)


def test_voc_all_point_interpolation():
    assert voc_ap(torch.tensor([0.5, 1.0]), torch.tensor([1.0, 0.5])) == pytest.approx(0.5 + 0.25)


def test_frame_aps_of_many_detection_sets_equal_frame_ap_of_each():
    gt = boxes_t(box(0, 0), box(10, 0), box(20, 5))
    sets = [
        (gt.clone(), torch.tensor([0.9, 0.8, 0.7])),
        (boxes_t(box(0.1, 0), box(0, 0), box(30, 0)), torch.tensor([0.5, 0.9, 0.95])),
        (torch.zeros(0, 7, dtype=torch.float64), torch.zeros(0)),
        (boxes_t(box(10.5, 0.2, yaw=0.2)), torch.tensor([0.3])),
    ]
    assert frame_aps(sets, gt) == [frame_ap(b, s, gt) for b, s in sets]
    assert frame_aps(sets, gt)[:3] == pytest.approx([1.0, 1 / 3 * 1 / 2, 0.0])
    empty = torch.zeros(0, 7, dtype=torch.float64)
    assert frame_aps(sets, empty) == [0.0, 0.0, 1.0, 0.0]
