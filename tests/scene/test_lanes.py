import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agcp_mj.scene.lanes import CORNER_SMOOTHING_M, Lane, LaneNetwork
from tests.scene.factory import circle


def test_circle_lane_has_length_and_curvature_of_the_circle():
    lane = Lane.from_polyline("c", circle(50.0), closed=True)
    assert lane.length_m == pytest.approx(2 * np.pi * 50.0, rel=2e-3)
    assert np.allclose(lane.curvature, 1 / 50.0, rtol=0.02)  # counter-clockwise: turning left


def test_straight_runs_stay_straight_and_corners_are_rounded():
    lane = Lane.from_polyline("l", np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]))
    straight = lane.points[(lane.points[:, 0] < 100.0 - CORNER_SMOOTHING_M / 2)]
    assert np.abs(straight[:, 1]).max() < 1e-9
    assert lane.curvature.max() > 0.05  # the corner is a tight left turn
    dpsi = np.diff(lane.heading)
    assert np.abs(dpsi).max() < 0.15  # the 90 degree turn is spread over many samples, no jump in heading
    assert np.abs(np.diff(dpsi)).max() < 0.03  # and the turn rate itself changes gradually


def test_projection_gives_arc_length_and_signed_offset():
    net = LaneNetwork(
        [
            Lane.from_polyline("l", np.array([[0.0, 0.0], [100.0, 0.0]])),
            Lane.from_polyline("c", circle(20.0), closed=True),
        ]
    )
    p = net.project(np.array([0, 0, 1]), np.array([[30.0, 2.0], [60.0, -1.5], [0.0, 21.0]]))
    assert p.s_m[:2] == pytest.approx([30.0, 60.0], abs=1e-6)
    assert p.lateral_m[:2] == pytest.approx([2.0, -1.5], abs=1e-6)  # left of the lane is positive
    assert p.s_m[2] == pytest.approx(np.pi / 2 * 20.0, rel=1e-2)
    assert p.lateral_m[2] == pytest.approx(-1.0, abs=0.04)  # outside a left-turning loop is its right side


def test_position_inverts_projection():
    net = LaneNetwork([Lane.from_polyline("c", circle(30.0), closed=True)])
    s = np.array([0.0, 10.0, 100.0, 250.0])
    xy, _ = net.position(np.zeros(4, dtype=int), s)
    back = net.project(np.zeros(4, dtype=int), xy)
    assert back.s_m == pytest.approx(np.mod(s, net.length_m[0]), abs=0.05)
    assert np.abs(back.lateral_m).max() < 0.02


@settings(max_examples=60, deadline=None)
@given(radius=st.floats(20.0, 200.0), s_frac=st.floats(0.0, 0.999), offset=st.floats(-3.0, 3.0))
def test_projection_recovers_arc_length_and_offset_on_any_circle(radius, s_frac, offset):
    net = LaneNetwork([Lane.from_polyline("c", circle(radius, n=180), closed=True)])
    s = s_frac * net.length_m[0]
    xy, heading = net.position(np.zeros(1, dtype=int), np.array([s]))
    normal = np.array([-np.sin(heading[0]), np.cos(heading[0])])
    p = net.project(np.zeros(1, dtype=int), xy + offset * normal)
    ds = (p.s_m[0] - s + net.length_m[0] / 2) % net.length_m[0] - net.length_m[0] / 2
    assert abs(ds) < 0.05 + 0.01 * abs(offset)
    assert p.lateral_m[0] == pytest.approx(offset, abs=0.02)
