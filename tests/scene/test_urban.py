"""The urban preset: the generated street grid, traffic through signalled junctions, parked vehicles."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from agcp_mj import World, read_scene
from agcp_mj.lidar import BLOCKER_DYNAMIC, WorldLidar
from agcp_mj.paths import asset_path
from agcp_mj.perception.dataset import vehicle_hits
from agcp_mj.presets import PRESETS, world_preset
from agcp_mj.scene.builder import agent_assets

ROOT = Path(__file__).resolve().parents[2]


def urban(seed: int = 0, **traffic) -> World:
    cfg = world_preset("urban", seed=seed)
    return World.build(dataclasses.replace(cfg, traffic=dataclasses.replace(cfg.traffic, **traffic)))


def test_the_shipped_scene_is_what_the_generator_writes(tmp_path):
    out = tmp_path / "urban.xml"
    subprocess.run([sys.executable, str(ROOT / "tools" / "gen_urban.py"), str(out)], check=True, capture_output=True)
    assert out.read_text() == asset_path("scenes", "urban.xml").read_text()


def test_urban_grid_has_junctions_with_every_movement_buildings_and_parking():
    info = read_scene(asset_path("scenes", "urban.xml"))
    assert len(info.junctions) == 16  # 4 x 4 streets: 3 x 3 blocks
    connectors = [lane for lane in info.lanes if lane.junction is not None]
    assert len(connectors) == 16 * 4 * 4  # per approach: left, right, two straights
    approaches = [lane for lane in info.lanes if lane.signal is not None]
    assert len(approaches) == 16 * 8 and all(len(lane.successors) == 2 for lane in approaches)
    turns = np.array([lane.heading[-1] - lane.heading[0] for lane in connectors])
    turns = np.degrees(np.angle(np.exp(1j * turns)))
    assert {int(np.round(t / 90)) for t in turns} == {-1, 0, 1}  # right, straight, left
    assert all(lane.speed_limit_mps < 7.0 for lane, t in zip(connectors, turns, strict=True) if abs(t) > 45)
    assert len(info.rsu_places) == 16 and {"patrol_0", "patrol_1"} <= set(info.routes)
    assert len(info.parking) > 40
    spec = mujoco.MjSpec.from_file(str(asset_path("scenes", "urban.xml")))
    model = spec.compile()
    heights = np.array(
        [2 * model.geom_size[g, 2] for g in range(model.ngeom) if model.geom(g).name.startswith("building:")]
    )
    assert len(heights) > 100 and heights.min() >= 10.0 and heights.max() <= 60.0 and heights.max() > 40.0


def test_presets_share_table_one_agents_and_the_expressway_is_the_default():
    from agcp_mj import WorldCfg

    assert world_preset("expressway") == WorldCfg()
    for name in PRESETS:
        cfg = world_preset(name)
        assert cfg.preset == name
        assert (cfg.traffic.num_cavs, cfg.uav.num_uavs, cfg.rsu.num_rsus) == (5, 2, 1)
    dense = world_preset("expressway-dense")
    assert dense.traffic.num_background == 4 * WorldCfg().traffic.num_background and dense.traffic.truck_fraction == 0.4
    with pytest.raises(ValueError, match="unknown preset 'moon'"):
        world_preset("moon")


def test_urban_cavs_start_on_other_streets_and_parked_vehicles_are_static_targets():
    world = urban(num_background=20, num_parked=80)
    roles = np.array([v.role for v in world.plan.vehicles])
    boxes = world.boxes()
    cav = np.flatnonzero(roles == "cav")
    distance = np.linalg.norm(boxes[cav, :2] - boxes[0, :2], axis=1)
    assert np.all((distance >= 49.0) & (distance <= 251.0))
    lanes = {world.plan.vehicles[i].lane for i in cav}
    assert world.cfg.traffic.ego_lane not in lanes or len(lanes) > 1
    # cavs_on_ego_street=1: the first CAV starts on the ego's street (within 10 m of its line), the others
    # spread over the network
    rel, ego_yaw = boxes[cav[0], :2] - boxes[0, :2], boxes[0, 6]
    assert abs(rel[0] * np.sin(ego_yaw) - rel[1] * np.cos(ego_yaw)) < 10.0
    assert world.plan.vehicles[cav[0]].lane.split("_")[0] == world.cfg.traffic.ego_lane.split("_")[0]
    assert len({lane.split("_")[0] for lane in lanes}) > 1
    assert not any(world.topology.dead[world.network.index[lane]] for lane in lanes)
    parked = np.flatnonzero(roles == "parked")
    assert len(parked) == 80 and len(world.vehicle_body) == world.num_moving + 80
    assert np.all(world.model.body_dofnum[world.vehicle_body[parked]] == 0)  # welded: no joints
    car = agent_assets()["car"]
    cars = [i for i in parked if world.plan.vehicles[i].kind == "car"]
    assert boxes[cars[0], 3:6] == pytest.approx(2 * car.half_size_m)
    assert boxes[parked, 2] == pytest.approx(boxes[parked, 5] / 2, abs=0.05)  # standing on the ground
    for _ in range(10):
        world.step_slot()
    assert np.array_equal(world.boxes()[parked], boxes[parked])
    lidar = WorldLidar(world)
    hits = vehicle_hits(world, lidar.scan())
    assert (hits[:, parked].sum(0) > 0).sum() >= 5  # the agents' LiDARs see parked vehicles
    # a segment through a parked truck is blocked by a vehicle (NLoSv), not by static structure (NLoS)
    truck = next(i for i in parked if world.plan.vehicles[i].kind == "truck")
    x, y, _, _, width, _, yaw = world.boxes()[truck]
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0]) * (width / 2 + 0.5)
    a, b = np.array([x, y, 1.5]) - side, np.array([x, y, 1.5]) + side
    seg = lidar.caster.segment_hits(a[None, None], b[None, None])
    assert int(seg.blocker[0, 0]) == BLOCKER_DYNAMIC


def drive_urban(world: World, slots: int) -> dict:
    """Steps ``world`` and records what the traffic rules forbid."""
    m = world.model
    planes = m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    is_vehicle = np.zeros(m.nbody, dtype=bool)
    is_vehicle[world.vehicle_body] = True
    topo = world.topology
    turning = topo.is_connector & (np.abs(topo.turn_rad) > 1.0)
    out = {"contacts": set(), "turn_lateral": 0.0, "turns": {-1: 0, 1: 0}}
    last_lane = world.controller.lane_idx.copy()
    for _ in range(slots):
        world.step_slot()
        d = world.data
        for c in d.contact[: d.ncon]:
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if planes[g1] or planes[g2]:
                continue
            r1, r2 = m.body_rootid[m.geom_bodyid[g1]], m.body_rootid[m.geom_bodyid[g2]]
            out["contacts"].add((m.body(r1).name, m.body(r2).name, round(d.time, 1)))
        lane = world.controller.lane_idx
        on_turn = turning[lane]
        if on_turn.any():
            out["turn_lateral"] = max(out["turn_lateral"], float(np.abs(world.lateral_errors_m()[on_turn]).max()))
        done = turning[last_lane] & (lane != last_lane)
        for k in last_lane[done]:
            out["turns"][int(np.sign(topo.turn_rad[k]))] += 1
        last_lane = lane.copy()
    return out


def check_traffic_rules(world: World, seen: dict, turns: bool = True) -> None:
    assert seen["contacts"] == set(), f"contacts: {sorted(seen['contacts'])[:5]}"
    assert world.controller.stop_lines.red_crossings == []  # no vehicle entered a junction on red
    assert seen["turn_lateral"] < 0.5
    assert world.max_standing_s.max() < world.signals.max_cycle_s  # nobody stuck for a whole cycle
    assert world.warnings() == {}
    assert np.all(np.isfinite(world.data.qpos))
    if turns:
        assert seen["turns"][1] > 0 and seen["turns"][-1] > 0  # left and right turns completed


def test_urban_traffic_for_16_s_keeps_the_rules():
    world = urban(num_background=50, num_parked=60)
    check_traffic_rules(world, drive_urban(world, 80), turns=False)  # too short for every turn to finish


@pytest.mark.slow
def test_urban_traffic_for_40_s_keeps_the_rules():
    world = urban(num_background=50, num_parked=60)
    seen = drive_urban(world, 200)
    check_traffic_rules(world, seen)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5, 6, 7])
def test_urban_traffic_for_10_minutes_keeps_the_rules(seed):
    world = World.build(world_preset("urban", seed=seed))
    seen = drive_urban(world, 3000)
    check_traffic_rules(world, seen)
    assert world.recycled.sum() > 0  # vehicles left the map and came back
    moving = world.odometer_m[: world.num_moving]
    assert np.all(moving > 100.0)  # every moving vehicle got somewhere
