"""Ground vehicles driving in MuJoCo: lane keeping, car following, staying upright and on the road."""

import mujoco
import numpy as np
import pytest

from agcp_mj import World
from agcp_mj.scene.config import VehicleControlCfg
from agcp_mj.scene.scenefile import RoadPatch
from agcp_mj.scene.vehicle_control import ackermann, idm_acceleration
from tests.scene.factory import circle, scene_xml, world_cfg, write_scene


def ring_road(radius_m: float, half_width_m: float = 3.5, n: int = 96) -> str:
    """Road boxes around a circle (a polygon of ``n`` segments, each a bit longer than its chord)."""
    pts = circle(radius_m, n)
    geoms = []
    for k in range(n):
        a, b = pts[k], pts[(k + 1) % n]
        mid, d = (a + b) / 2, b - a
        yaw = np.degrees(np.arctan2(d[1], d[0]))
        geoms.append(
            f'<geom name="road:{k}" type="box" size="{np.linalg.norm(d) / 2 + 0.6} {half_width_m} 0.01" '
            f'pos="{mid[0]} {mid[1]} 0.01" euler="0 0 {yaw}" contype="0" conaffinity="0" group="2"/>'
        )
    return "".join(geoms)


def drive(world: World, slots: int):
    """Steps and records lateral offsets [T, V], chassis up-z [T, V] and vehicle footprint corners."""
    lateral, up, corners = [], [], []
    for _ in range(slots):
        world.step_slot()
        lateral.append(world.lateral_errors_m())
        up.append(world.data.xmat[world.vehicle_body, 8].copy())
        b = world.boxes()
        for x, y, _, length, width, _, yaw in b:
            c, s = np.cos(yaw), np.sin(yaw)
            local = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * [length / 2, width / 2]
            corners.append(np.array([x, y]) + local @ np.array([[c, s], [-s, c]]))
    return np.array(lateral), np.array(up), np.concatenate(corners)


def on_road(world: World, pts: np.ndarray) -> np.ndarray:
    inside = np.zeros(len(pts), dtype=bool)
    for road in world.info.roads:
        inside |= RoadPatch.contains(road, pts, tol=0.0)
    return inside


@pytest.mark.parametrize("shape", ["straight", "curved"])
def test_car_tracks_lane_at_15_mps_for_60_s(tmp_path, shape):
    if shape == "straight":
        lane = (np.array([[0.0, 0.0], [1200.0, 0.0]]), "speed_limit_mps=15")
        road = '<geom name="road:0" type="box" size="605 3.5 0.01" pos="600 0 0.01" contype="0" conaffinity="0"/>'
    else:  # radius 50 m: 0.46 g of lateral acceleration at 15 m/s
        lane = (circle(50.0), "speed_limit_mps=15 closed=1")
        road = ring_road(50.0)
    path = write_scene(tmp_path, scene_xml({"main": lane}, road=road))
    world = World.from_mjcf(path, world_cfg(path, traffic={"cav_speed_mps": (15.0, 15.0)}))
    lateral, up, corners = drive(world, 300)
    assert np.abs(lateral).max() < 0.3
    assert up.min() > 0.98  # never tips over (chassis z axis within 11 degrees of vertical)
    assert on_road(world, corners).all()
    speed = world._vehicle_state()[2]
    assert speed[0] == pytest.approx(15.0, abs=0.3)
    assert world.odometer_m[0] == pytest.approx(15.0 * 60.0, rel=0.02)


def test_dense_car_following_for_60_s_has_no_collision(tmp_path):
    """20 cars with desired speeds 8-20 m/s on a 503 m ring: the fast ones must queue behind the slow."""
    path = write_scene(
        tmp_path, scene_xml({"main": (circle(80.0), "speed_limit_mps=20 closed=1")}, road=ring_road(80.0))
    )
    cfg = world_cfg(
        path,
        seed=3,
        traffic={
            "num_cavs": 1,
            "num_background": 19,
            "truck_fraction": 0.2,
            "car_speed_mps": (8.0, 20.0),
            "truck_speed_mps": (8.0, 14.0),
            "cav_speed_mps": (20.0, 20.0),
            "min_spawn_gap_m": 8.0,
        },
    )
    world = World.from_mjcf(path, cfg)
    m = world.model
    planes = m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    min_gap = np.inf
    for _ in range(300):
        world.step_slot()
        d = world.data
        for c in d.contact[: d.ncon]:
            assert planes[c.geom[0]] or planes[c.geom[1]], (
                f"collision between {m.geom(c.geom[0]).name} and {m.geom(c.geom[1]).name} at t={d.time:.1f}"
            )
        _, gap, _ = world.controller.leaders(world._vehicle_state()[2])
        min_gap = min(min_gap, gap.min())
    speeds = world._vehicle_state()[2]
    assert min_gap > 2.0  # bumper to bumper
    assert speeds.max() - speeds.min() < 3.0  # everyone ends up at the pace of the slowest


def test_idm_free_road_and_equilibrium():
    cfg = VehicleControlCfg()
    v0 = np.array([20.0])
    assert idm_acceleration(np.array([0.0]), v0, np.array([np.inf]), np.array([0.0]), cfg)[0] == pytest.approx(
        cfg.idm_accel_mps2
    )
    assert idm_acceleration(v0, v0, np.array([np.inf]), np.array([0.0]), cfg)[0] == pytest.approx(0.0)
    # Closing in fast on a near leader brakes harder than the comfortable deceleration.
    assert idm_acceleration(np.array([20.0]), v0, np.array([10.0]), np.array([10.0]), cfg)[0] < -cfg.idm_brake_mps2


def test_ackermann_inner_wheel_turns_more():
    left, right = ackermann(np.array([0.2, -0.2]), np.array([2.76, 2.76]), np.array([1.6, 1.6]))
    assert left[0] > 0.2 > right[0] > 0  # left turn: the left wheel is inside
    assert right[1] < -0.2 < left[1] < 0
    assert ackermann(np.zeros(1), np.ones(1), np.ones(1))[0][0] == 0.0


def test_merge_from_ramp_without_collision(default_world_100):
    world = default_world_100
    assert all(not pairs for pairs in world.history["contacts"]), "a vehicle touched another body"
    merged = [
        v.name
        for i, v in enumerate(world.plan.vehicles)
        if v.lane == "ramp_0" and world.network.lanes[world.controller.lane_idx[i]].name != "ramp_0"
    ]
    assert merged, "no vehicle completed the merge from the on-ramp in 20 s"
