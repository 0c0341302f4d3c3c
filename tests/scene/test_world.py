"""The default world: composition, stepping, ground truth, agents, determinism, state round trip."""

import numpy as np
import pytest

from agcp_mj import World, WorldCfg
from agcp_mj.scene.builder import agent_assets
from agcp_mj.scene.config import RsuCfg, TrafficCfg, UavCfg


def test_default_world_has_the_papers_agents_and_background_traffic():
    world = World.build()
    agents = world.agents()
    types = [a.type for a in agents]
    assert types.count("cav") == 5 and types.count("uav") == 2 and types.count("rsu") == 1  # Table I
    assert [a.is_ego for a in agents].count(True) == 1 and agents[0].is_ego
    background = [v for v in world.plan.vehicles if v.role == "background"]
    assert len(background) >= 20
    assert any(v.kind == "truck" for v in background)
    assert world.model.opt.timestep <= 0.005
    assert world.cfg.physics.steps_per_slot * world.model.opt.timestep == pytest.approx(0.2)


def test_default_scene_steps_100_slots_without_nan_warning_or_crash(default_world_100):
    world = default_world_100
    assert world.slot == 100 and world.time_s == pytest.approx(20.0)
    assert np.all(np.isfinite(world.data.qpos))
    assert world.warnings() == {}
    assert np.abs(world.history["lateral"]).max() < 1.0
    assert world.history["up_z"].min() > 0.98
    roles = np.array([v.role for v in world.plan.vehicles])
    assert world.odometer_m[roles == "ego"][0] > 250.0  # about 20 m/s for 20 s
    assert np.all(world.uav_tracking_rms_m() < 1.0)


def test_ground_truth_boxes_follow_the_vehicles():
    world = World.build(WorldCfg(seed=1))
    car = agent_assets()["car"]
    boxes = world.boxes()
    ego = boxes[0]
    assert ego[3:6] == pytest.approx(2 * car.half_size_m)
    assert 4.0 < ego[3] < 5.0 and 1.7 < ego[4] < 2.0 and 1.4 < ego[5] < 1.8  # a passenger car
    assert ego[2] == pytest.approx(ego[5] / 2, abs=0.05)  # standing on the ground
    trucks = [i for i, v in enumerate(world.plan.vehicles) if v.kind == "truck"]
    assert boxes[trucks, 5].min() > 3.5  # trucks are the tall occluders
    start = boxes[:, :2].copy()
    for _ in range(10):
        world.step_slot()
    moved = world.boxes()
    heading = np.stack([np.cos(moved[:, 6]), np.sin(moved[:, 6])], axis=1)
    travelled = np.sum((moved[:, :2] - start) * heading, axis=1)
    assert np.all(travelled > 10.0)  # every vehicle drove forward along its own heading over 2 s


def test_agent_sensor_sites():
    world = World.build(WorldCfg(rsu=RsuCfg(pole_height_m=7.0)))
    agents = {a.name: a for a in world.agents()}
    rsu = agents["rsu_0"]
    assert rsu.pos[2] == pytest.approx(7.0 - 0.35)
    assert agents["ego"].pos[2] == pytest.approx(1.63, abs=0.05)  # roof of the car
    uav = agents["uav_0"]
    rot = world.data.site_xmat[uav.site_id].reshape(3, 3)
    assert rot[:, 2] @ np.array([0.0, 0.0, -1.0]) > 0.99  # the UAV's LiDAR looks down
    assert all(world.model.site_bodyid[a.site_id] == a.body_id or a.type == "rsu" for a in agents.values())


def test_same_seed_gives_bit_identical_states_and_other_seeds_differ():
    def run(seed: int) -> np.ndarray:
        world = World.build(WorldCfg(seed=seed))
        for _ in range(15):
            world.step_slot()
        return world.data.qpos.copy()

    a, b, c = run(4), run(4), run(5)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_state_dict_round_trip_continues_bit_identically():
    world = World.build(WorldCfg(seed=2))
    for _ in range(5):
        world.step_slot()
    state = world.state_dict()
    for _ in range(5):
        world.step_slot()
    reference = world.data.qpos.copy()
    world.load_state_dict(state)
    assert world.slot == 5
    for _ in range(5):
        world.step_slot()
    assert np.array_equal(world.data.qpos, reference)


def test_smaller_worlds_from_config():
    cfg = WorldCfg(
        traffic=TrafficCfg(num_cavs=2, num_background=3),
        uav=UavCfg(num_uavs=1, modes=("patrol",)),
        rsu=RsuCfg(num_rsus=3),
    )
    world = World.build(cfg)
    types = [a.type for a in world.agents()]
    assert types == ["cav", "cav", "uav", "rsu", "rsu", "rsu"]
    assert len(world.plan.vehicles) == 5


def test_demo_summary_with_lidar(tmp_path):
    from agcp_mj.demo import run_demo
    from agcp_mj.env.config import DemoCfg

    summary = run_demo(DemoCfg(slots=10, lidar_every=5, progress=False, out=tmp_path, decisions=False))
    assert summary["decisions"] is None
    lidar = summary["lidar"]
    assert lidar["scans"] == 2 and lidar["rays_per_scan"] == 8 * 32 * 1024
    assert lidar["returns_per_sensor"]["uav"] > 0.99 * 32 * 1024  # looking down at the ground
    assert 0 < lidar["seen_by_ego"] <= lidar["seen_by_any_agent"] <= lidar["vehicles_near_ego"]
    assert (tmp_path / "summary.json").exists() and (tmp_path / "config.json").exists()


def test_demo_runs_the_live_decision_env(capsys):
    from agcp_mj.demo import run_demo
    from agcp_mj.env.config import DemoCfg

    summary = run_demo(DemoCfg(slots=3, lidar_every=0, progress=False, report_every=2, policy="no-coop"))
    d = summary["decisions"]
    assert [r["slots"] for r in d["per_report"]] == ["1-2", "3-3"]
    assert d["mean"]["partners"] == 0.0  # no-coop fuses nobody
    assert 0.0 <= d["mean"]["ap"] <= 1.0 and 0.0 < d["mean"]["latency_ms"] < 100.0
    assert "Tchebycheff" in capsys.readouterr().out


def test_future_boxes_are_where_the_vehicles_drive_to_and_leave_the_world_as_it_was():
    world = World.build(WorldCfg(seed=4))
    for _ in range(3):
        world.step_slot()
    state = world.state_dict()
    now = world.boxes()
    future = world.future_boxes((0.0, 0.1, 0.2))
    assert np.array_equal(future[0], now)
    moved = np.linalg.norm(future[2, :, :2] - now[:, :2], axis=1)
    moving = np.arange(len(moved)) < world.num_moving
    speeds = world._vehicle_state()[2]  # along the heading, m/s
    # expressway traffic: 0.2 s at its speed, within the acceleration of one slot
    assert np.allclose(moved[moving], np.abs(speeds[moving]) * 0.2, atol=0.15)
    assert np.allclose(moved[~moving], 0.0, atol=1e-3)  # parked vehicles stay
    # the world was put back: stepping on gives what it gives without the look ahead
    world.step_slot()
    after = world.data.qpos.copy()
    world.load_state_dict(state)
    world.step_slot()
    assert np.array_equal(world.data.qpos, after)
    with pytest.raises(ValueError, match="whole multiples"):
        world.future_boxes((0.0, 0.0012))
