"""The novelty summary of a candidate: what it detects that the ego does not, in the ego's frame."""

import math

import pytest
import torch

from agcp_mj.perception.detector import Detections
from agcp_mj.perception.novelty import NOVELTY_FEATURES, novelty_features


def _cars(*xy: tuple[float, float]) -> torch.Tensor:
    return torch.tensor([[x, y, 0.8, 4.5, 1.9, 1.6, 0.0] for x, y in xy]).reshape(-1, 7)


def test_a_partner_that_sees_a_hidden_car_is_novel_and_one_that_sees_the_egos_cars_is_not():
    ego = Detections(_cars((10.0, 0.0), (20.0, 3.0)), torch.tensor([0.9, 0.8]))
    # the crossing CAV sees the ego's first car (1 m off: the same vehicle) and a car behind a building
    crossing = Detections(_cars((10.5, 0.8), (30.0, -20.0)), torch.tensor([0.7, 0.6]))
    # the car behind sees exactly what the ego sees
    behind = Detections(_cars((10.0, 0.2), (20.2, 3.0)), torch.tensor([0.8, 0.9]))
    # a UAV with one faint box nowhere near the ego's (below the confident score: in the score sum only)
    faint = Detections(_cars((-30.0, 5.0)), torch.tensor([0.2]))
    q = novelty_features(ego, [crossing, behind, faint])
    assert q.shape == (3, len(NOVELTY_FEATURES))
    novel, novel_score, shared, peak = q.T
    assert novel.tolist() == pytest.approx([0.1, 0.0, 0.0])
    assert shared.tolist() == pytest.approx([0.1, 0.2, 0.0])
    assert novel_score.tolist() == pytest.approx([0.06, 0.0, 0.02])
    assert peak.tolist() == pytest.approx([0.6, 0.0, 0.2])


def test_with_an_ego_that_sees_nothing_every_partner_box_is_novel():
    empty = Detections(torch.zeros(0, 7), torch.zeros(0))
    partner = Detections(_cars((5.0, 0.0), (15.0, 0.0), (25.0, 0.0)), torch.tensor([0.9, 0.5, 0.35]))
    q = novelty_features(empty, [partner, empty])
    assert q[0].tolist() == pytest.approx([0.3, 0.175, 0.0, 0.9])
    assert q[1].tolist() == [0.0, 0.0, 0.0, 0.0]  # a partner without boxes adds nothing


def test_matching_is_by_centre_distance_in_the_ego_frame():
    ego = Detections(_cars((0.0, 0.0)), torch.tensor([0.9]))
    near = Detections(_cars((2.0 * math.cos(0.3) - 1e-3, 2.0 * math.sin(0.3))), torch.tensor([0.8]))
    far = Detections(_cars((2.0 * math.cos(0.3) + 1e-2, 2.0 * math.sin(0.3))), torch.tensor([0.8]))
    q = novelty_features(ego, [near, far], match_m=2.0)
    assert q[:, 0].tolist() == pytest.approx([0.0, 0.1])  # just inside 2 m: the same car; just outside: novel
