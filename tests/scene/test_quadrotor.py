"""Quadrotors in MuJoCo: the allocation read from the model, hover, waypoint tracking, escort."""

import mujoco
import numpy as np
import pytest

from agcp_mj import World
from agcp_mj.paths import asset_path
from agcp_mj.scene.quad_control import allocation_matrix
from agcp_mj.scene.trajectory import MIN_JERK_PEAK, WaypointTrajectory
from tests.scene.factory import scene_xml, world_cfg, write_scene

STRAIGHT = {"main": (np.array([[0.0, 0.0], [1500.0, 0.0]]), "")}
ROAD = '<geom name="road:0" type="box" size="800 4 0.01" pos="700 0 0.01" contype="0" conaffinity="0"/>'


def test_allocation_matrix_from_the_quadrotor_asset():
    model = mujoco.MjModel.from_xml_path(str(asset_path("mjcf", "quadrotor.xml")))
    body = model.body("quadrotor").id
    alloc = allocation_matrix(model, body, list(range(4)))
    assert alloc[0] == pytest.approx([1, 1, 1, 1])  # collective thrust
    # Equal thrust: no net torque about any axis (rotor pairs spin in opposite directions).
    assert alloc[1:] @ np.ones(4) == pytest.approx(np.zeros(3), abs=1e-9)
    assert np.linalg.matrix_rank(alloc) == 4


def test_hover_thrust_equals_weight_and_yaw_reaction_is_applied():
    model = mujoco.MjModel.from_xml_path(str(asset_path("mjcf", "quadrotor.xml")))
    data = mujoco.MjData(model)
    mass = model.body_subtreemass[1]
    data.ctrl[:] = mass * 9.81 / 4
    mujoco.mj_forward(model, data)
    assert data.qacc[2] == pytest.approx(0.0, abs=1e-6)  # hovering: vertical acceleration zero
    data.ctrl[:] = [5.0, 4.0, 5.0, 4.0]  # CCW rotors (1, 3) faster: reaction torque yaws the body clockwise
    mujoco.mj_forward(model, data)
    assert data.qacc[5] < 0


def test_min_jerk_trajectory_rests_at_waypoints_with_the_given_peak_speed():
    traj = WaypointTrajectory(np.array([[0, 0, 10], [100, 0, 10], [100, 50, 20]]), speed_mps=10.0)
    assert traj.durations[0] == pytest.approx(MIN_JERK_PEAK * 100 / 10)
    for k, t in enumerate(traj.starts):
        ref = traj(t)
        assert ref.pos == pytest.approx(traj.points[k])
        assert np.linalg.norm(ref.vel) == pytest.approx(0.0, abs=1e-9)
    mid = traj(traj.durations[0] / 2)
    assert np.linalg.norm(mid.vel) == pytest.approx(10.0)


def test_quadrotor_tracks_a_waypoint_patrol_within_1_m_rms(tmp_path):
    route = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 80.0], [0.0, 80.0]])
    path = write_scene(tmp_path, scene_xml(STRAIGHT, road=ROAD, routes={"square": route}))
    cfg = world_cfg(
        path,
        uav={
            "num_uavs": 1,
            "modes": ("patrol",),
            "patrol_route": "square",
            "patrol_altitude_m": (50.0, 50.0),
            "patrol_speed_mps": 12.0,
        },
    )
    world = World.from_mjcf(path, cfg)
    heights = []
    for _ in range(300):  # 60 s: several waypoints
        world.step_slot()
        heights.append(world.data.xpos[world.uav_body[0], 2])
    assert world.uav_tracking_rms_m()[0] < 1.0
    assert np.min(heights) > 45.0
    assert world.warnings() == {}


def test_escort_uav_stays_above_the_ego(tmp_path):
    path = write_scene(tmp_path, scene_xml(STRAIGHT, road=ROAD))
    cfg = world_cfg(
        path,
        traffic={"cav_speed_mps": (22.0, 22.0)},
        uav={"num_uavs": 1, "modes": ("escort",), "escort_altitude_m": (40.0, 40.0)},
    )
    world = World.from_mjcf(path, cfg)
    for _ in range(100):
        world.step_slot()
    ego = world.data.xpos[world.vehicle_body[0]]
    uav = world.data.xpos[world.uav_body[0]]
    assert uav[2] == pytest.approx(40.0, abs=1.0)
    assert uav[0] - ego[0] == pytest.approx(cfg.uav.escort_lead_m, abs=2.0)
    assert world.uav_tracking_rms_m()[0] < 1.0
