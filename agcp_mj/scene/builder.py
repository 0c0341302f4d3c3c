"""Composing a world with ``mujoco.MjSpec``: the scene file plus, from config, CAVs (one the ego), UAVs,
RSUs, background cars and trucks spawned on the scene's lanes and parked ones on its parking rows, all from
the run's seed."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from agcp_mj.paths import asset_path
from agcp_mj.scene.config import WorldCfg
from agcp_mj.scene.junctions import Topology
from agcp_mj.scene.lanes import LaneNetwork
from agcp_mj.scene.scenefile import Place, SceneError, SceneInfo

EGO_RGBA = (0.12, 0.35, 0.92, 1.0)
CAV_RGBA = (0.10, 0.68, 0.32, 1.0)
BACKGROUND_RGBA = (
    (0.75, 0.75, 0.77, 1.0),
    (0.08, 0.08, 0.09, 1.0),
    (0.92, 0.92, 0.9, 1.0),
    (0.55, 0.08, 0.08, 1.0),
    (0.35, 0.36, 0.4, 1.0),
    (0.6, 0.5, 0.35, 1.0),
)
SPAWN_LIFT_M = 0.01
LANE_END_MARGIN_M = 40.0
SAME_DIRECTION_RAD = np.pi / 4
NEARBY_LANE_M = 15.0
STREET_HALF_WIDTH_M = 10.0
"""Lanes whose every point lies within this of the ego lane's line (and parallel to it) are the ego's street."""
SPAWN_TRIES = 400


@dataclass(frozen=True)
class AgentAsset:
    """An agent MJCF asset and the dimensions the builder and controllers read from it."""

    path: Path
    spec: mujoco.MjSpec
    root: str
    """Name of the asset's root body."""
    half_size_m: np.ndarray
    """Half extents [3] of the box around all geoms (body frame), for ground truth and spawn gaps."""
    box_center_m: np.ndarray
    """Centre [3] of that box in the body frame."""


def _asset_box(model: mujoco.MjModel, data: mujoco.MjData, root: int) -> tuple[np.ndarray, np.ndarray]:
    """Box [centre, half] around the geoms of a subtree, in the root body's frame (visible groups 0-2)."""
    rot = data.xmat[root].reshape(3, 3)
    corners = []
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    for g in range(model.ngeom):
        if model.body_rootid[model.geom_bodyid[g]] != root or model.geom_group[g] > 2:
            continue
        center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        local = center + signs * half
        world = data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
        corners.append((world - data.xpos[root]) @ rot)
    pts = np.concatenate(corners)
    low, high = pts.min(axis=0), pts.max(axis=0)
    return 0.5 * (low + high), 0.5 * (high - low)


def _strip_dynamics(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """The asset without joints and actuators: its bodies are welded to whatever it is attached to."""
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for joint in list(spec.joints):
        spec.delete(joint)
    return spec


@lru_cache(maxsize=16)
def load_agent_asset(path: str | Path, root: str, static: bool = False) -> AgentAsset:
    """Loads an agent asset and checks its conventions (root body ``root`` with a site named ``lidar``);
    ``static`` strips its joints and actuators (a parked vehicle)."""
    path = Path(path)
    spec = mujoco.MjSpec.from_file(str(path))
    if spec.body(root) is None:
        raise SceneError(f"{path}: agent asset has no body '{root}'")
    if spec.site("lidar") is None:
        raise SceneError(f"{path}: agent asset has no LiDAR site 'lidar'")
    if static:
        spec = _strip_dynamics(spec)
    model = spec.copy().compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    center, half = _asset_box(model, data, model.body(root).id)
    return AgentAsset(path, spec, root, half, center)


def agent_assets() -> dict[str, AgentAsset]:
    """The shipped agent assets by kind: car, truck, quadrotor, rsu, and the parked (static) car and
    truck, ``parked_car`` and ``parked_truck``."""
    assets = {
        kind: load_agent_asset(str(asset_path("mjcf", f"{kind}.xml")), kind)
        for kind in ("car", "truck", "quadrotor", "rsu")
    }
    for kind in ("car", "truck"):
        assets[f"parked_{kind}"] = load_agent_asset(str(asset_path("mjcf", f"{kind}.xml")), kind, static=True)
    return assets


@dataclass(frozen=True)
class VehiclePlan:
    name: str
    kind: str
    """``car`` or ``truck``."""
    role: str
    """``ego``, ``cav``, ``background`` or ``parked``."""
    lane: str
    """Lane (or, for a parked vehicle, parking row) it starts on."""
    s_m: float
    speed_mps: float
    """Desired speed (0 for a parked vehicle)."""
    rgba: tuple[float, float, float, float]
    start_speed_mps: float | None = None
    """Speed at spawn when lower than the desired one (in front of a stop line), else ``None``."""


@dataclass(frozen=True)
class UavPlan:
    name: str
    mode: str
    altitude_m: float
    phase_s: float
    """Start time on a patrol trajectory (spreads patrolling UAVs along their route)."""


@dataclass(frozen=True)
class RsuPlan:
    name: str
    place: Place


@dataclass(frozen=True)
class ScenePlan:
    vehicles: list[VehiclePlan]
    """Moving vehicles first (the ego, the other CAVs, background traffic), then parked ones."""
    uavs: list[UavPlan]
    rsus: list[RsuPlan]


def _footprint(xy: np.ndarray, yaw: float, half: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * half[:2]
    return xy + local @ np.array([[c, s], [-s, c]])


def _rects_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals [4, 2]."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for e in edges:
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


class _Spawner:
    """Rejection sampling of vehicle positions with a minimum gap in each lane and no overlap across lanes."""

    def __init__(self, network: LaneNetwork, min_gap_m: float):
        self.network = network
        self.min_gap_m = min_gap_m
        self.placed: list[tuple[int, float, float, np.ndarray]] = []  # lane, s, half length, footprint

    def fits(self, lane: int, s: float, half: np.ndarray) -> bool:
        net = self.network
        xy, yaw = net.position(np.array([lane]), np.array([s]))
        foot = _footprint(xy[0], float(yaw[0]), half + 0.5)
        for other_lane, other_s, other_half, other_foot in self.placed:
            if other_lane == lane:
                d = abs(s - other_s)
                if net.closed[lane]:
                    d = min(d, net.length_m[lane] - d)
                if d < half[0] + other_half + self.min_gap_m:
                    return False
            elif _rects_overlap(foot, other_foot):
                return False
        return True

    def place(self, lane: int, s: float, half: np.ndarray) -> None:
        xy, yaw = self.network.position(np.array([lane]), np.array([s]))
        self.placed.append((lane, s, float(half[0]), _footprint(xy[0], float(yaw[0]), half + 0.5)))

    def sample(
        self, rng: np.random.Generator, lanes: list[int], s_range: list[tuple[float, float]], half: np.ndarray
    ) -> tuple[int, float] | None:
        weights = np.array([hi - lo for lo, hi in s_range], dtype=float)
        if weights.sum() <= 0:
            return None
        for _ in range(SPAWN_TRIES):
            k = int(rng.choice(len(lanes), p=weights / weights.sum()))
            s = float(rng.uniform(*s_range[k]))
            if self.fits(lanes[k], s, half):
                self.place(lanes[k], s, half)
                return lanes[k], s
        return None


def _spawn_range(network: LaneNetwork, lane: int) -> tuple[float, float]:
    length = float(network.length_m[lane])
    if network.closed[lane]:
        return 0.0, length
    return 5.0, max(5.0, length - LANE_END_MARGIN_M)


def safe_start_speed(
    network: LaneNetwork, topology: Topology, lane: int, s_m: float, speed_mps: float, decel_mps2: float
) -> float:
    """The speed at which a vehicle placed at ``s_m`` on ``lane`` can still stop with ``decel_mps2`` in front
    of the lane's stop line (``speed_mps`` where the lane has none)."""
    if topology.signal_junction[lane] < 0:
        return speed_mps
    room = float(network.length_m[lane]) - s_m - LANE_END_MARGIN_M / 4
    return min(speed_mps, float(np.sqrt(2.0 * decel_mps2 * max(room, 0.0))))


def _ego_lane_names(network: LaneNetwork, topology: Topology) -> str:
    names = [n for i, n in enumerate(network.index) if not topology.is_connector[i]]
    return ", ".join(names[:12]) + (f", ... ({len(names)} lanes)" if len(names) > 12 else "")


def _cav_spots_network(
    network: LaneNetwork, topology: Topology, ego_xy: np.ndarray, distance_m: tuple[float, float]
) -> tuple[list[int], list[tuple[float, float]]]:
    """Lanes outside the junctions, not leading only to map exits (where a CAV would end up standing), and,
    for each, the arc-length range whose points lie at a straight-line distance in ``distance_m`` from the
    ego."""
    lanes, ranges = [], []
    avoid = topology.dead if not topology.dead.all() else np.zeros(len(network.lanes), dtype=bool)
    for i, lane in enumerate(network.lanes):
        if topology.is_connector[i] or avoid[i]:
            continue
        lo, hi = _spawn_range(network, i)
        s = np.arange(len(lane.points)) * lane.spacing_m
        d = np.linalg.norm(lane.points - ego_xy, axis=1)
        ok = (d >= distance_m[0]) & (d <= distance_m[1]) & (s >= lo) & (s <= hi)
        if ok.sum() < 2:
            continue
        lanes.append(i)
        ranges.append((float(s[ok].min()), float(s[ok].max())))
    return lanes, ranges


def _on_street(
    network: LaneNetwork, lanes: list[int], ranges: list[tuple[float, float]], ego_xy: np.ndarray, ego_yaw: float
) -> tuple[list[int], list[tuple[float, float]]]:
    """The subset of ``lanes`` (with their ``ranges``) that run along the ego's street: parallel to the ego's
    heading, either direction, every point within ``STREET_HALF_WIDTH_M`` of the line through the ego."""
    along = np.array([np.cos(ego_yaw), np.sin(ego_yaw)])
    keep = []
    for k, i in enumerate(lanes):
        rel = network.lanes[i].points - ego_xy
        lateral = np.abs(rel[:, 0] * along[1] - rel[:, 1] * along[0])
        heading = network.lanes[i].points[-1] - network.lanes[i].points[0]
        cos = abs(float(heading @ along)) / max(float(np.linalg.norm(heading)), 1e-9)
        if lateral.max() < STREET_HALF_WIDTH_M and cos > np.cos(SAME_DIRECTION_RAD / 4):
            keep.append(k)
    return [lanes[k] for k in keep], [ranges[k] for k in keep]


def plan_agents(
    info: SceneInfo,
    network: LaneNetwork,
    cfg: WorldCfg,
    rng: np.random.Generator,
    topology: Topology | None = None,
) -> ScenePlan:
    """Where every agent starts and how it moves, drawn from ``rng`` (``topology``: the network's lane graph,
    built when omitted)."""
    traffic, assets = cfg.traffic, agent_assets()
    topology = Topology(network) if topology is None else topology
    if traffic.ego_lane not in network.index or topology.is_connector[network.index[traffic.ego_lane]]:
        raise ValueError(
            f"TrafficCfg.ego_lane: scene {info.path.name} has no lane '{traffic.ego_lane}' outside its junctions "
            f"(lanes: {_ego_lane_names(network, topology)})"
        )
    spawner = _Spawner(network, traffic.min_spawn_gap_m)
    parked = _plan_parked(info, traffic, rng, spawner) if traffic.num_parked else []
    vehicles: list[VehiclePlan] = []
    car_half = assets["car"].half_size_m

    ego_lane = network.index[traffic.ego_lane]
    lo, hi = _spawn_range(network, ego_lane)
    ego_s = float(np.clip(rng.uniform(*traffic.ego_start_s_m), lo, hi))
    spawner.place(ego_lane, ego_s, car_half)
    vehicles.append(
        VehiclePlan("ego", "car", "ego", traffic.ego_lane, ego_s, float(rng.uniform(*traffic.cav_speed_mps)), EGO_RGBA)
    )
    ego_xy, ego_yaw = network.position(np.array([ego_lane]), np.array([ego_s]))
    if traffic.cav_placement == "network":
        near_lanes, near_ranges = _cav_spots_network(network, topology, ego_xy[0], traffic.cav_distance_m)
        where = f"cav_distance_m={traffic.cav_distance_m} from the ego"
        street_lanes, street_ranges = _on_street(network, near_lanes, near_ranges, ego_xy[0], float(ego_yaw[0]))
    else:  # other CAVs: lanes of the ego's direction near the ego, within the CAV window
        near_lanes, near_ranges = [], []
        for i, _lane in enumerate(network.lanes):
            proj = network.project(np.array([i]), ego_xy)
            heading_ok = abs((proj.heading[0] - ego_yaw[0] + np.pi) % (2 * np.pi) - np.pi) < SAME_DIRECTION_RAD
            if heading_ok and abs(proj.lateral_m[0]) < NEARBY_LANE_M and not topology.is_connector[i]:
                lo, hi = _spawn_range(network, i)
                s_lo = max(lo, proj.s_m[0] - traffic.cav_window_m)
                s_hi = min(hi, proj.s_m[0] + traffic.cav_window_m)
                if s_hi > s_lo:
                    near_lanes.append(i)
                    near_ranges.append((s_lo, s_hi))
        where = f"cav_window_m={traffic.cav_window_m} of the ego"
    for k in range(1, traffic.num_cavs):
        if k <= traffic.cavs_on_ego_street:  # only with cav_placement="network" (TrafficCfg checks)
            spot = spawner.sample(rng, street_lanes, street_ranges, car_half)
            within = f"the ego's street ({traffic.ego_lane}) at {where}"
            field, count = "cavs_on_ego_street", traffic.cavs_on_ego_street
        else:
            spot = spawner.sample(rng, near_lanes, near_ranges, car_half)
            field, count, within = "num_cavs", traffic.num_cavs, where
        if spot is None:
            raise ValueError(
                f"TrafficCfg.{field}: could not place {count} CAVs within {within} "
                f"with min_spawn_gap_m={traffic.min_spawn_gap_m}"
            )
        vehicles.append(
            VehiclePlan(
                f"cav_{k}",
                "car",
                "cav",
                network.lanes[spot[0]].name,
                spot[1],
                float(rng.uniform(*traffic.cav_speed_mps)),
                CAV_RGBA,
            )
        )
    all_lanes = [i for i in range(len(network.lanes)) if not topology.is_connector[i]]
    all_ranges = [_spawn_range(network, i) for i in all_lanes]
    for k in range(traffic.num_background):
        kind = "truck" if rng.random() < traffic.truck_fraction else "car"
        spot = spawner.sample(rng, all_lanes, all_ranges, assets[kind].half_size_m)
        if spot is None:
            raise ValueError(
                f"TrafficCfg.num_background: could not place {traffic.num_background} background "
                f"vehicles on the lanes of {info.path.name} with min_spawn_gap_m={traffic.min_spawn_gap_m}"
            )
        speed_range = traffic.truck_speed_mps if kind == "truck" else traffic.car_speed_mps
        rgba = BACKGROUND_RGBA[int(rng.integers(len(BACKGROUND_RGBA)))]
        vehicles.append(
            VehiclePlan(
                f"bg_{k:02d}",
                kind,
                "background",
                network.lanes[spot[0]].name,
                spot[1],
                float(rng.uniform(*speed_range)),
                rgba,
            )
        )
    vehicles = [_start_speed(v, network, topology, cfg) for v in vehicles] + parked

    uav_cfg = cfg.uav
    uavs = []
    for k in range(uav_cfg.num_uavs):
        mode = uav_cfg.modes[k % len(uav_cfg.modes)]
        if mode == "patrol" and uav_cfg.patrol_route not in info.routes:
            raise ValueError(
                f"UavCfg.patrol_route: scene {info.path.name} has no route '{uav_cfg.patrol_route}'"
                f" (routes: {', '.join(info.routes) or 'none'})"
            )
        altitude = rng.uniform(*(uav_cfg.escort_altitude_m if mode == "escort" else uav_cfg.patrol_altitude_m))
        uavs.append(UavPlan(f"uav_{k}", mode, float(altitude), float(rng.uniform(0.0, 1.0))))

    if cfg.rsu.num_rsus > len(info.rsu_places):
        raise ValueError(
            f"RsuCfg.num_rsus: scene {info.path.name} has {len(info.rsu_places)} RSU places, "
            f"asked for {cfg.rsu.num_rsus}"
        )
    rsus = [RsuPlan(f"rsu_{k}", place) for k, place in enumerate(info.rsu_places[: cfg.rsu.num_rsus])]
    return ScenePlan(vehicles, uavs, rsus)


def _start_speed(v: VehiclePlan, network: LaneNetwork, topology: Topology, cfg: WorldCfg) -> VehiclePlan:
    lane = network.index[v.lane]
    start = safe_start_speed(network, topology, lane, v.s_m, v.speed_mps, cfg.vehicle_control.stop_decision_mps2)
    if start >= v.speed_mps:
        return v
    return dataclasses.replace(v, start_speed_mps=start)


def _plan_parked(info: SceneInfo, traffic, rng: np.random.Generator, lanes_spawner: _Spawner) -> list[VehiclePlan]:
    """Parked vehicles on the parking rows, ``parked_gap_m`` apart; their footprints are added to the lanes'
    spawner so that no moving vehicle starts on top of one."""
    if not info.parking:
        raise ValueError(
            f"TrafficCfg.num_parked: scene {info.path.name} has no parking row "
            f'(<numeric name="parking:<id>" .../>); set num_parked=0'
        )
    rows = LaneNetwork(info.parking)
    spawner = _Spawner(rows, traffic.parked_gap_m)
    assets = agent_assets()
    order = list(range(len(rows.lanes)))
    ranges = [(0.0, float(rows.length_m[i])) for i in order]
    out = []
    for k in range(traffic.num_parked):
        kind = "truck" if rng.random() < traffic.parked_truck_fraction else "car"
        half = assets[kind].half_size_m
        inner = [(lo + half[0], hi - half[0]) if hi - lo > 2 * half[0] else (lo, lo) for lo, hi in ranges]
        spot = spawner.sample(rng, order, inner, half)
        if spot is None:
            raise ValueError(
                f"TrafficCfg.num_parked: could not park {traffic.num_parked} vehicles on the "
                f"{len(rows.lanes)} parking rows of {info.path.name} with parked_gap_m={traffic.parked_gap_m}"
            )
        xy, yaw = rows.position(np.array([spot[0]]), np.array([spot[1]]))
        lanes_spawner.placed.append((-1, 0.0, float(half[0]), _footprint(xy[0], float(yaw[0]), half + 0.5)))
        rgba = BACKGROUND_RGBA[int(rng.integers(len(BACKGROUND_RGBA)))]
        out.append(VehiclePlan(f"parked_{k:03d}", kind, "parked", rows.lanes[spot[0]].name, spot[1], 0.0, rgba))
    return out


def _attach(spec: mujoco.MjSpec, asset: AgentAsset, prefix: str, pos, quat) -> None:
    frame = spec.worldbody.add_frame(pos=list(pos), quat=list(quat))
    spec.attach(asset.spec.copy(), prefix=prefix, frame=frame)


def _yaw_quat(yaw: float) -> list[float]:
    return [float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))]


def compose(
    spec: mujoco.MjSpec,
    network: LaneNetwork,
    plan: ScenePlan,
    cfg: WorldCfg,
    uav_start: dict[str, np.ndarray],
    parking: LaneNetwork | None = None,
) -> mujoco.MjSpec:
    """Attaches the planned agents to the scene ``spec`` (in place) and returns it; parked vehicles stand on
    the rows of ``parking``, without joints (welded to the world).

    Agent elements are prefixed with the agent's name: ``ego/car``, ``bg_03/wheel_fl``, ``uav_0/lidar``.
    """
    assets = agent_assets()
    spec.option.timestep = cfg.physics.timestep_s
    for v in plan.vehicles:
        rows, kind, lift = (parking, f"parked_{v.kind}", 0.0) if v.role == "parked" else (network, v.kind, SPAWN_LIFT_M)
        xy, yaw = rows.position(np.array([rows.index[v.lane]]), np.array([v.s_m]))
        _attach(spec, assets[kind], f"{v.name}/", [xy[0, 0], xy[0, 1], lift], _yaw_quat(float(yaw[0])))
        spec.material(f"{v.name}/vehicle_paint").rgba = list(v.rgba)
    for u in plan.uavs:
        _attach(spec, assets["quadrotor"], f"{u.name}/", uav_start[u.name], [1.0, 0.0, 0.0, 0.0])
    height = cfg.rsu.pole_height_m
    for r in plan.rsus:
        if r.place.body is not None:  # hand-built RSU: already in the scene
            continue
        _attach(spec, assets["rsu"], f"{r.name}/", r.place.pos, r.place.quat)
        p = f"{r.name}/"
        spec.geom(p + "pole").size = [0.14, height / 2, 0]
        spec.geom(p + "pole").pos = [0, 0, height / 2]
        spec.geom(p + "arm").pos = [1.0, 0, height - 0.15]
        spec.geom(p + "lidar_housing").pos = [1.9, 0, height - 0.27]
        spec.site(p + "lidar").pos = [1.9, 0, height - 0.35]
    return spec
