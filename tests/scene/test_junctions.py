"""Junctions: connector geometry, the lane graph, signal timing, stop lines, giving way, routes."""

import mujoco
import numpy as np
import pytest

from agcp_mj import World
from agcp_mj.scene.config import SignalCfg
from agcp_mj.scene.junctions import GREEN, RED, YELLOW, Signals, Topology
from agcp_mj.scene.lanes import Lane, LaneNetwork, connector_polyline
from agcp_mj.scene.routing import Router
from tests.scene.factory import PLUS_ROADS, plus_junction_lanes, scene_xml, world_cfg, write_scene

EW_NS = {"e": 0, "w": 0, "n": 1, "s": 1}
SIGNALS = SignalCfg(green_s=10.0, yellow_s=3.0, all_red_s=2.0)


def plus_world(tmp_path, *, lanes=None, junction="", **cfg) -> World:
    """A world on one signalled four-way junction (east-west phase 0, north-south phase 1), ego on ``in_e``."""
    lanes = plus_junction_lanes(phases=EW_NS) if lanes is None else lanes
    path = write_scene(tmp_path, scene_xml(lanes, road=PLUS_ROADS, custom=junction))
    defaults = {"traffic": {"ego_lane": "in_e", "ego_start_s_m": (40.0, 40.0), "cav_speed_mps": (12.0, 12.0)}}
    return World.from_mjcf(path, world_cfg(path, **({"signals": SIGNALS} | defaults | cfg)))


def only(lanes: dict, lane: str, successor: str) -> dict:
    """``lanes`` with ``lane`` continuing into ``successor`` alone (a fixed route)."""
    pts, meta = lanes[lane]
    words = [w for w in meta.split() if not w.startswith("next=")]
    return lanes | {lane: (pts, " ".join([*words, f"next={successor}"]))}


def test_connector_turns_keep_curvature_continuous_and_meet_their_ends():
    pts, peak = connector_polyline(np.array([-20.0, -1.75]), np.array([1.75, 20.0]), 0.0)
    assert np.allclose(pts[0], [-20.0, -1.75]) and np.allclose(pts[-1], [1.75, 20.0])
    lane = Lane.from_polyline("turn", pts)
    assert lane.heading[0] == pytest.approx(0.0, abs=0.02) and lane.heading[-1] == pytest.approx(np.pi / 2, abs=0.02)
    assert abs(lane.curvature[0]) < 0.2 * peak and abs(lane.curvature[-1]) < 0.2 * peak  # starts and ends straight
    assert np.abs(lane.curvature).max() == pytest.approx(peak, rel=0.05)
    assert 1 / peak > 0.8 * 21.75  # radius at the tightest point: 0.83 x the 21.75 m offset
    straight, zero = connector_polyline(np.array([0.0, 0.0]), np.array([40.0, 0.0]), 0.0)
    assert zero == 0.0 and len(straight) == 2
    with pytest.raises(ValueError, match="as far ahead as to the side"):
        connector_polyline(np.array([0.0, 0.0]), np.array([10.0, 5.0]), 0.0)


def test_signal_phases_follow_each_other_with_yellow_and_all_red():
    signals = Signals(["j"], np.array([0.0]), np.array([2]), SIGNALS)
    assert signals.cycle_s[0] == 30.0
    times = np.array([0.0, 9.9, 10.0, 12.9, 13.0, 14.9, 15.0, 24.9, 25.0, 28.0, 29.9, 30.0])
    phase0 = [int(signals.state(t, np.array([0]), np.array([0]))[0]) for t in times]
    phase1 = [int(signals.state(t, np.array([0]), np.array([1]))[0]) for t in times]
    G, Y, R = GREEN, YELLOW, RED
    assert phase0 == [G, G, Y, Y, R, R, R, R, R, R, R, G]
    assert phase1 == [R, R, R, R, R, R, G, G, Y, R, R, R]  # never green while phase 0 is green or yellow
    shifted = Signals(["j"], np.array([15.0]), np.array([2]), SIGNALS)
    assert shifted.state(0.0, np.array([0]), np.array([0]))[0] == RED
    priority = Signals(["j"], np.array([0.0]), np.array([2]), SignalCfg(green_s=10.0, turn_priority_s=4.0))
    assert [bool(priority.turn_priority(t, np.array([0]), np.array([0]))[0]) for t in (5.9, 6.0, 9.9, 10.0)] == [
        False, True, True, False]  # fmt: skip
    assert not SIGNALS.turn_priority_s and not signals.turn_priority(8.0, np.array([0]), np.array([0]))[0]
    with pytest.raises(ValueError, match="turn_priority_s: must be at most green_s"):
        SignalCfg(green_s=10.0, turn_priority_s=11.0)


def test_lane_graph_of_a_four_way_junction(tmp_path):
    world = plus_world(tmp_path)
    topo, idx = world.topology, world.network.index
    assert topo.conflict[idx["j_e_s"], idx["j_n_s"]]  # crossing straights
    assert not topo.conflict[idx["j_e_s"], idx["j_w_s"]]  # opposing straights, 3.5 m apart
    assert not topo.conflict[idx["j_e_s"], idx["j_e_l"]]  # siblings diverge ...
    assert 2.0 < topo.diverge_m[idx["j_e_l"]] < 15.0  # ... after a few metres
    left, oncoming = idx["j_e_l"], idx["j_w_s"]
    assert topo.yields[left, oncoming] and not topo.yields[oncoming, left]  # the left turn gives way
    assert 0.0 < topo.yield_m[left] < topo.conflict_from_m[left, oncoming]
    assert not topo.yields[left, idx["j_n_s"]]  # other phase: kept apart by the signal, not by giving way
    assert np.isinf(topo.yield_m[idx["j_e_s"]])
    assert topo.is_exit[idx["out_n"]] and topo.dead[idx["out_n"]]
    assert topo.dead[idx["in_e"]]  # every path from it leaves the map (the urban grid has lanes that do not)
    assert topo.is_entry[idx["in_e"]] and not topo.is_entry[idx["j_e_s"]]
    assert world.signals.names == ["j"] and world.signals.num_phases.tolist() == [2]


def test_a_car_stops_at_red_and_drives_on_at_green(tmp_path):
    """Phase 0 (the ego's) turns green at t = 15 s; the ego starts 60 m before the line at 12 m/s."""
    world = plus_world(tmp_path, junction='<text name="junction:j" data="offset_s=15"/>')
    line = world.network["in_e"].length_m
    bumper = world.box_half[0, 0]
    stood_at, crossed_at = [], None
    for _ in range(150):
        world.step_slot()
        lane = world.network.lanes[world.controller.lane_idx[0]].name
        speed = world._vehicle_state()[2][0]
        if lane == "in_e" and speed < 0.1:
            stood_at.append(line - world.controller.s_m[0] - bumper)  # bumper to line
        if lane != "in_e" and crossed_at is None:
            crossed_at = world.time_s
    assert stood_at, "the ego never stopped at the red light"
    assert min(stood_at) > 0.5 and max(stood_at) < 3.0  # standing just before the line
    assert crossed_at is not None and 15.0 <= crossed_at < 22.0  # went when it turned green
    assert world.controller.stop_lines.red_crossings == []


def test_a_left_turn_gives_way_to_oncoming_traffic(tmp_path):
    """Both approaches green: the ego, turning left, reaches the junction first and lets the oncoming car
    (going straight, 70 m out) pass before it crosses its path."""
    lanes = only(only(plus_junction_lanes(phases=EW_NS), "in_e", "j_e_l"), "in_w", "j_w_s")
    world = plus_world(tmp_path, lanes=lanes, traffic={"ego_lane": "in_e", "ego_start_s_m": (70.0, 70.0),
                       "num_cavs": 2, "cav_window_m": 30.0, "cav_speed_mps": (12.0, 12.0)})  # fmt: skip
    world._teleport(1, world.network.index["in_w"], 30.0, 12.0)
    idx = world.network.index
    conflict = world.topology.conflict_from_m[idx["j_e_l"], idx["j_w_s"]]
    m, planes = world.model, world.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    ego_at_conflict = other_past = None
    waited = False
    for _ in range(150):
        world.step_slot()
        lanes_now = [world.network.lanes[k].name for k in world.controller.lane_idx[:2]]
        s = world.controller.s_m
        if lanes_now[0] == "j_e_l" and world._vehicle_state()[2][0] < 0.5:
            waited = True
        if ego_at_conflict is None and lanes_now[0] == "j_e_l" and s[0] + world.box_half[0, 0] >= conflict:
            ego_at_conflict = world.time_s
        if other_past is None and lanes_now[1] == "out_w":
            other_past = world.time_s
        d = world.data
        assert all(planes[c.geom[0]] or planes[c.geom[1]] for c in d.contact[: d.ncon]), "vehicles touched"
    assert waited, "the ego did not wait at its yield point"
    assert other_past is not None and ego_at_conflict is not None and other_past <= ego_at_conflict
    assert m.nbody > 0


@pytest.mark.parametrize("priority_s", [0.0, 6.0])
def test_the_last_seconds_of_green_belong_to_the_waiting_left_turn(tmp_path, priority_s):
    """Green 10 s. The ego turns left and waits for an oncoming car A; a second oncoming car B reaches its
    line about 8 s into the green. Without turn priority B goes first (the turn waits for it); in the last 6 s
    of green (``turn_priority_s=6``) B stops, the waiting turn crosses within the green and B goes at the
    next one."""
    lanes = only(only(plus_junction_lanes(phases=EW_NS), "in_e", "j_e_l"), "in_w", "j_w_s")
    signals = SignalCfg(green_s=10.0, yellow_s=3.0, all_red_s=2.0, turn_priority_s=priority_s)
    world = plus_world(tmp_path, lanes=lanes, signals=signals, traffic={"ego_lane": "in_e",
                       "ego_start_s_m": (70.0, 70.0), "num_cavs": 3, "cav_window_m": 30.0,
                       "cav_speed_mps": (12.0, 12.0)})  # fmt: skip
    idx = world.network.index
    world._teleport(1, idx["in_w"], 60.0, 12.0)
    world._teleport(2, idx["in_w"], 10.0, 12.0)
    conflict = world.topology.conflict_from_m[idx["j_e_l"], idx["j_w_s"]]
    planes = world.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    ego_at_conflict = b_entered = None
    for _ in range(170):
        world.step_slot()
        lanes_now = [world.network.lanes[k].name for k in world.controller.lane_idx[:3]]
        ego_front = world.controller.s_m[0] + world.box_half[0, 0]
        if ego_at_conflict is None and lanes_now[0] == "j_e_l" and ego_front >= conflict:
            ego_at_conflict = world.time_s
        if b_entered is None and lanes_now[2] == "j_w_s":
            b_entered = world.time_s
        d = world.data
        assert all(planes[c.geom[0]] or planes[c.geom[1]] for c in d.contact[: d.ncon]), "vehicles touched"
    assert ego_at_conflict is not None and b_entered is not None
    assert world.controller.stop_lines.red_crossings == []
    if priority_s:
        assert ego_at_conflict < b_entered and ego_at_conflict < signals.green_s
    else:
        assert b_entered < ego_at_conflict


@pytest.mark.parametrize("may_turn", [False, True])
def test_a_car_turns_away_from_a_jammed_exit(tmp_path, may_turn):
    """The ego is routed straight on, but a car stands at the start of the street beyond the junction: the
    ego stops at the green line and, where its lane also offers turns, takes one of them instead of waiting."""
    lanes = plus_junction_lanes(phases=EW_NS)
    if not may_turn:
        lanes = only(lanes, "in_e", "j_e_s")
    world = plus_world(tmp_path, lanes=lanes, traffic={"ego_lane": "in_e", "ego_start_s_m": (60.0, 60.0),
                       "num_cavs": 2, "cav_window_m": 30.0, "cav_speed_mps": (12.0, 12.0)})  # fmt: skip
    idx, router = world.network.index, world.controller.router
    router.next[0], router.next2[0] = idx["j_e_s"], idx["out_e"]
    planes = world.model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    taken = set()
    for _ in range(60):
        world._teleport(1, idx["out_e"], 3.0, 0.0)  # the jam: held at the start of the exit street
        world.step_slot()
        taken.add(world.network.lanes[world.controller.lane_idx[0]].name)
        d = world.data
        assert all(planes[c.geom[0]] or planes[c.geom[1]] for c in d.contact[: d.ncon]), "vehicles touched"
    if may_turn:
        assert taken & {"j_e_l", "j_e_r"} and "j_e_s" not in taken
    else:
        assert taken == {"in_e"}  # nowhere else to go: it waits at the line
    assert world.controller.stop_lines.red_crossings == []


def test_routes_are_drawn_from_the_seed_and_survive_a_state_round_trip(tmp_path):
    def run(seed: int, slots: int = 60):
        world = plus_world(tmp_path, seed=seed, traffic={"ego_lane": "in_e", "num_background": 6,
                           "min_spawn_gap_m": 8.0}, rsu={"num_rsus": 0})  # fmt: skip
        chosen = []
        for _ in range(slots):
            world.step_slot()
            chosen.append(world.controller.router.next.copy())
        return world, np.array(chosen)

    a, routes_a = run(3)
    b, routes_b = run(3)
    assert np.array_equal(routes_a, routes_b) and np.array_equal(a.data.qpos, b.data.qpos)
    world, _ = run(3, slots=20)
    state = world.state_dict()
    for _ in range(30):
        world.step_slot()
    reference = world.data.qpos.copy()
    world.load_state_dict(state)
    for _ in range(30):
        world.step_slot()
    assert np.array_equal(world.data.qpos, reference)


def test_turn_weights_set_how_many_vehicles_turn(tmp_path):
    world = plus_world(tmp_path)
    topo, idx = world.topology, world.network.index
    start = np.full(3000, idx["in_e"])
    movements = [idx["j_e_l"], idx["j_e_s"], idx["j_e_r"]]
    for weights, expected in ((None, [1 / 3, 1 / 3, 1 / 3]), ((1.0, 3.0, 1.0), [0.2, 0.6, 0.2])):
        router = Router(topo, start, np.zeros(len(start), dtype=bool), seed=0, turn_weights=weights)
        share = [np.mean(router.next == m) for m in movements]
        np.testing.assert_allclose(share, expected, atol=0.03)  # 3,000 draws: 3 sigma is under 0.03


def test_topology_of_lanes_without_junctions_is_plain():
    lanes = [Lane.from_polyline("a", np.array([[0.0, 0.0], [100.0, 0.0]]))]
    topo = Topology(LaneNetwork(lanes))
    assert topo.is_exit.all() and topo.is_entry.all() and not topo.conflict.any()
