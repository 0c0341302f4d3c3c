"""The simulated world: a composed MuJoCo model, its data, and the controllers that drive its agents."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from agcp_mj.scene.builder import LANE_END_MARGIN_M, ScenePlan, agent_assets, compose, plan_agents, safe_start_speed
from agcp_mj.scene.config import WorldCfg
from agcp_mj.scene.junctions import Signals, Topology
from agcp_mj.scene.lanes import LaneNetwork
from agcp_mj.scene.quad_control import QuadController
from agcp_mj.scene.scenefile import SceneError, SceneInfo, load_scene_spec, read_scene
from agcp_mj.scene.trajectory import Reference, WaypointTrajectory, escort, patrol
from agcp_mj.scene.vehicle_control import VehicleController, VehicleParams

WHEELS = ("fl", "fr", "rl", "rr")
RECYCLE_ZONE_M = 15.0
RECYCLE_SLOTS_M = np.arange(5.0, 105.0, 5.0)
STILL_MPS = 0.5
"""A vehicle slower than this is standing (for ``standing_s``)."""
PENETRATION_M = 1e-3
PHYSICS_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
"""Everything mj_step reads: time, qpos, qvel, act, warm start, controls, applied forces, mocap."""


class SimulationError(RuntimeError):
    """The physics diverged (NaN state); the message names the slot and the bodies."""


@dataclass(frozen=True)
class Agent:
    """A cooperating agent and the current pose of its LiDAR site (world frame)."""

    name: str
    type: str
    """``cav``, ``uav`` or ``rsu``."""
    is_ego: bool
    body_id: int
    """Root body of the agent (the body a LiDAR must exclude); for a static RSU, its own body."""
    site_id: int
    pos: np.ndarray
    """[3] metres."""
    quat: np.ndarray
    """[4] wxyz."""

    @property
    def pose(self) -> np.ndarray:
        """[7] position and quaternion wxyz, the layout of ``LidarCaster.scan``'s poses."""
        return np.concatenate([self.pos, self.quat])


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices [N, 3, 3] of unit quaternions [N, 4] (wxyz)."""
    w, x, y, z = quat.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


class World:
    """MJCF scene + agents + controllers; ``step_slot()`` advances one 200 ms decision slot.

    Build it with ``World.build(cfg)`` (the scene named in ``cfg``) or ``World.from_mjcf(path, cfg)``.
    """

    def __init__(self, info: SceneInfo, spec: mujoco.MjSpec, cfg: WorldCfg):
        self.cfg = cfg
        self.info = info
        self.network = LaneNetwork(info.lanes)
        self.parking = LaneNetwork(info.parking) if info.parking else None
        self.topology = Topology(self.network)
        self.signals = self._make_signals()
        rng = np.random.default_rng(cfg.seed)
        self.plan: ScenePlan = plan_agents(info, self.network, cfg, rng, self.topology)
        self._init_uav_trajectories()
        start = {u.name: self._uav_reference(i, 0.0).pos for i, u in enumerate(self.plan.uavs)}
        self.spec = compose(spec, self.network, self.plan, cfg, start, self.parking)
        try:
            self.model = self.spec.compile()
        except ValueError as exc:
            raise SceneError(f"{info.path}: MuJoCo cannot compile the composed world: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self._bind_vehicles()
        self._bind_uavs()
        self.reset()
        self._check_spawn_overlaps()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mjcf(cls, path: str | Path, cfg: WorldCfg | None = None) -> World:
        """A world on the scene file ``path`` (overrides ``cfg.scene``)."""
        cfg = WorldCfg(scene=Path(path)) if cfg is None else cfg.replace(scene=Path(path))
        spec = load_scene_spec(cfg.scene)
        return cls(read_scene(cfg.scene, spec), spec, cfg)

    @classmethod
    def build(cls, cfg: WorldCfg | None = None) -> World:
        """A world on the scene named in ``cfg`` (the default expressway when omitted)."""
        cfg = WorldCfg() if cfg is None else cfg
        return cls.from_mjcf(cfg.scene, cfg)

    def _make_signals(self) -> Signals:
        names = list(self.info.junctions)
        phases = np.ones(len(names), dtype=int)
        for lane in self.info.lanes:
            if lane.signal is not None:
                k = names.index(lane.signal[0])
                phases[k] = max(phases[k], lane.signal[1] + 1)
        self.topology.bind_signals(self.network, names)
        cfg = self.cfg.signals
        offsets = np.array([self.info.junctions[n] for n in names], dtype=float)
        rng = np.random.default_rng((self.cfg.seed, 1))  # a stream of its own: the agents' draws stay the seed's
        if cfg.offsets == "random":
            offsets = rng.uniform(0.0, phases * cfg.phase_s)
        elif cfg.offsets == "shifted" and len(names):
            offsets = offsets + rng.uniform(0.0, phases.max() * cfg.phase_s)
        return Signals(names, offsets, phases, cfg)

    def _bind_vehicles(self) -> None:
        m = self.model
        assets = agent_assets()
        self.vehicle_names = [v.name for v in self.plan.vehicles]
        self.vehicle_body = np.array([m.body(f"{v.name}/{v.kind}").id for v in self.plan.vehicles], dtype=int)
        """Root body of every vehicle [V], moving ones first, then parked ones."""
        vs = [v for v in self.plan.vehicles if v.role != "parked"]
        self.num_moving = len(vs)
        self.box_center = np.array([assets[v.kind].box_center_m for v in self.plan.vehicles]).reshape(-1, 3)
        self.box_half = np.array([assets[v.kind].half_size_m for v in self.plan.vehicles]).reshape(-1, 3)
        moving_body = self.vehicle_body[: self.num_moving]
        jnt = m.body_jntadr[moving_body]
        self.vehicle_qpos = m.jnt_qposadr[jnt]
        self.vehicle_dof = m.jnt_dofadr[jnt]
        act = lambda v, n: m.actuator(f"{v.name}/{n}").id  # noqa: E731
        self.steer_act = np.array([[act(v, "steer_fl"), act(v, "steer_fr")] for v in vs], dtype=int).reshape(-1, 2)
        self.drive_act = np.array([[act(v, f"drive_{w}") for w in WHEELS] for v in vs], dtype=int).reshape(-1, 4)
        self.wheel_dof = np.array(
            [[m.jnt_dofadr[m.joint(f"{v.name}/wheel_{w}").id] for w in WHEELS] for v in vs], dtype=int
        ).reshape(-1, 4)
        body_x = lambda v, n: m.body_pos[m.body(f"{v.name}/{n}").id]  # noqa: E731
        params = VehicleParams(
            wheelbase_m=np.array([body_x(v, "steer_fl")[0] - body_x(v, "wheel_rl")[0] for v in vs]),
            track_m=np.array([body_x(v, "steer_fl")[1] - body_x(v, "steer_fr")[1] for v in vs]),
            front_axle_m=np.array([body_x(v, "steer_fl")[0] for v in vs]),
            wheel_radius_m=np.array([m.geom_size[m.geom(f"{v.name}/wheel_fl").id, 0] for v in vs]),
            half_length_m=self.box_half[: self.num_moving, 0].copy(),
            mass_kg=m.body_subtreemass[moving_body].copy(),
            max_torque_nm=m.actuator_ctrlrange[self.drive_act[:, 0], 1].copy() if vs else np.zeros(0),
            max_steer_rad=m.actuator_ctrlrange[self.steer_act[:, 0], 1].copy() if vs else np.zeros(0),
            desired_speed_mps=np.array([v.speed_mps for v in vs]),
        )
        self.vehicle_params = params
        self.vehicle_lane0 = np.array([self.network.index[v.lane] for v in vs], dtype=int)
        self.is_background = np.array([v.role == "background" for v in vs], dtype=bool)
        """[M] over the moving vehicles."""
        self.start_speed_mps = np.array([v.speed_mps if v.start_speed_mps is None else v.start_speed_mps for v in vs])

    def _bind_uavs(self) -> None:
        m = self.model
        self.uav_body = np.array([m.body(f"{u.name}/quadrotor").id for u in self.plan.uavs], dtype=int)
        self.uav_dof = m.jnt_dofadr[m.body_jntadr[self.uav_body]] if len(self.uav_body) else np.zeros(0, int)
        self.uav_qpos = m.jnt_qposadr[m.body_jntadr[self.uav_body]] if len(self.uav_body) else np.zeros(0, int)
        self.uav_controllers = [
            QuadController(
                m, int(b), [m.actuator(f"{u.name}/thrust_{k}").id for k in range(1, 5)], self.cfg.quad_control
            )
            for u, b in zip(self.plan.uavs, self.uav_body, strict=True)
        ]

    def _init_uav_trajectories(self) -> None:
        self._patrols: dict[int, WaypointTrajectory] = {}
        for i, u in enumerate(self.plan.uavs):
            if u.mode == "patrol":
                traj = patrol(self.info.routes[self.cfg.uav.patrol_route], u.altitude_m, self.cfg.uav.patrol_speed_mps)
                self._patrols[i] = traj

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Back to the spawn state: every vehicle rolling at its desired speed, UAVs on their references."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.time_s = 0.0
        self.slot = 0
        self._steps = 0
        self.controller = VehicleController(
            self.network,
            self.vehicle_params,
            self.vehicle_lane0,
            self.cfg.vehicle_control,
            stop_at_lane_end=~self.is_background | (not self.cfg.traffic.recycle_background),
            topology=self.topology,
            signals=self.signals,
            avoid_dead=~self.is_background,
            route_seed=self.cfg.seed,
            turn_weights=self.cfg.traffic.turn_weights,
        )
        speed = self.start_speed_mps
        yaw = self._vehicle_state()[1]  # at the spawn state (qpos0)
        for i in range(self.num_moving):
            dof = self.vehicle_dof[i]
            d.qvel[dof : dof + 2] = speed[i] * np.array([np.cos(yaw[i]), np.sin(yaw[i])])
            d.qvel[self.wheel_dof[i]] = speed[i] / self.vehicle_params.wheel_radius_m[i]
        self.controller.v_ref[:] = speed
        for i, dof in enumerate(self.uav_dof):
            d.qvel[dof : dof + 3] = self._uav_reference(i, 0.0).vel
        mujoco.mj_forward(m, d)
        self.odometer_m = np.zeros(len(self.vehicle_body))
        self.recycled = np.zeros(len(self.vehicle_body), dtype=int)
        self.standing_s = np.zeros(self.num_moving)
        """How long each moving vehicle has been standing (slower than ``STILL_MPS``) without a break [M]."""
        self.max_standing_s = np.zeros(self.num_moving)
        """The longest such stand of each moving vehicle since the reset [M]."""
        self._uav_sq_error = np.zeros(len(self.uav_body))
        self._uav_samples = 0

    def _check_spawn_overlaps(self) -> None:
        """Rejects a world in which an agent starts inside another body or inside static structure."""
        m, d = self.model, self.data
        root = m.body_rootid
        planes = m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        for c in d.contact[: d.ncon]:
            if c.dist > -PENETRATION_M:
                continue
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if planes[g1] or planes[g2]:
                continue  # wheels on the ground
            b1, b2 = root[m.geom_bodyid[g1]], root[m.geom_bodyid[g2]]
            if b1 == 0:  # name the agent first
                (g1, b1), (g2, b2) = (g2, b2), (g1, b1)
            n1 = m.body(b1).name if b1 else m.geom(g1).name
            n2 = m.body(b2).name if b2 else m.geom(g2).name
            raise SceneError(
                f"{self.info.path}: spawn overlap: '{n1}' starts inside '{n2}' "
                f"(penetration {-c.dist:.2f} m); move the lane, mount or building"
            )
        for r in self.plan.rsus:
            foot = r.place.pos[:2]
            for g in range(m.ngeom):
                if m.geom_bodyid[g] != 0 or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or m.geom_contype[g] == 0:
                    continue
                local = (foot - d.geom_xpos[g, :2]) @ d.geom_xmat[g].reshape(3, 3)[:2, :2]
                if np.all(np.abs(local) < m.geom_size[g, :2]):
                    raise SceneError(
                        f"{self.info.path}: spawn overlap: RSU on '{r.place.name}' stands inside '{m.geom(g).name}'"
                    )

    # ------------------------------------------------------------------ stepping
    def _vehicle_state(self) -> tuple[np.ndarray, ...]:
        """Position [V, 2], yaw, forward speed and yaw rate [V], read from qpos/qvel (the current state:
        ``xpos`` after ``mj_step`` still describes the state before the step's integration)."""
        d = self.data
        q = d.qpos[self.vehicle_qpos[:, None] + np.arange(7)].reshape(-1, 7)
        rot = quat_to_mat(q[:, 3:])
        yaw = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])
        lin = d.qvel[self.vehicle_dof[:, None] + np.arange(3)]
        speed = lin[:, 0] * np.cos(yaw) + lin[:, 1] * np.sin(yaw)
        omega_body = d.qvel[self.vehicle_dof[:, None] + np.arange(3, 6)]
        yaw_rate = np.einsum("nj,nj->n", rot[:, 2, :], omega_body)
        return q[:, :2], yaw, speed, yaw_rate

    def _uav_reference(self, i: int, t: float) -> Reference:
        u = self.plan.uavs[i]
        if u.mode == "patrol":
            traj = self._patrols[i]
            return traj(t + u.phase_s * traj.period_s)
        ego, yaw_rate = 0, 0.0
        if hasattr(self, "data"):
            d = self.data
            q = d.qpos[self.vehicle_qpos[ego] : self.vehicle_qpos[ego] + 7]
            pos, vel = q[:3], d.qvel[self.vehicle_dof[ego] : self.vehicle_dof[ego] + 3]
            rot = quat_to_mat(q[None, 3:])[0]
            yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
            if self.cfg.uav.escort_turn_rate:
                yaw_rate = float(rot[:, 2] @ d.qvel[self.vehicle_dof[ego] + 3 : self.vehicle_dof[ego] + 6])
        else:  # before the model exists: the ego's spawn point on its lane
            v = self.plan.vehicles[ego]
            xy, heading = self.network.position(np.array([self.network.index[v.lane]]), np.array([v.s_m]))
            pos, yaw = np.array([xy[0, 0], xy[0, 1], 0.0]), float(heading[0])
            vel = v.speed_mps * np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return escort(pos, vel, yaw, u.altitude_m, self.cfg.uav.escort_lead_m, yaw_rate)

    def _physics_step(self) -> None:
        m, d, dt = self.model, self.data, self.cfg.physics.timestep_s
        every = self.cfg.physics.vehicle_control_every
        if self.num_moving and self._steps % every == 0:
            pos, yaw, speed, yaw_rate = self._vehicle_state()
            left, right, torque = self.controller.update(pos, yaw, speed, yaw_rate, dt * every, d.time)
            d.ctrl[self.steer_act[:, 0]] = left
            d.ctrl[self.steer_act[:, 1]] = right
            d.ctrl[self.drive_act] = torque[:, None]
            self.odometer_m[: self.num_moving] += np.abs(speed) * dt * every
        self._steps += 1
        for i, ctrl in enumerate(self.uav_controllers):
            ref = self._uav_reference(i, d.time)
            q = d.qpos[self.uav_qpos[i] : self.uav_qpos[i] + 7]
            d.ctrl[ctrl.actuators] = ctrl(q, d.qvel[self.uav_dof[i] : self.uav_dof[i] + 6], ref)
            self._uav_sq_error[i] += float(np.sum((q[:3] - ref.pos) ** 2))
        self._uav_samples += 1 if self.uav_controllers else 0
        mujoco.mj_step(m, d)

    def step_slot(self) -> None:
        """Advances one decision slot (``cfg.physics.slot_s``, 200 ms by default)."""
        for _ in range(self.cfg.physics.steps_per_slot):
            self._physics_step()
        mujoco.mj_kinematics(self.model, self.data)  # poses of bodies, geoms and sites at the slot's end
        if not np.all(np.isfinite(self.data.qpos)):
            bad = sorted(
                {
                    self.model.body(self.model.body_rootid[b]).name
                    for b in range(1, self.model.nbody)
                    if not np.all(np.isfinite(self.data.xpos[b]))
                }
            )
            raise SimulationError(f"slot {self.slot}: non-finite state in bodies {bad}")
        if self.num_moving:
            still = np.abs(self._vehicle_state()[2]) < STILL_MPS
            self.standing_s = np.where(still, self.standing_s + self.cfg.physics.slot_s, 0.0)
            self.max_standing_s = np.maximum(self.max_standing_s, self.standing_s)
        if self.cfg.traffic.recycle_background:
            self._recycle()
        self.slot += 1
        self.time_s = self.slot * self.cfg.physics.slot_s

    def _recycle(self) -> None:
        """Background vehicles at the end of a lane leading nowhere re-enter where the network begins: near
        the start of their own lane when nothing leads into it, else of a lane nothing leads into (drawn
        from the seed), where there is room."""
        ctrl, net, topo = self.controller, self.network, self.topology
        lane = ctrl.lane_idx
        at_end = self.is_background & topo.is_exit[lane] & (ctrl.s_m > net.length_m[lane] - RECYCLE_ZONE_M)
        if not at_end.any():
            return
        _, _, speed, _ = self._vehicle_state()
        entries = np.flatnonzero(topo.is_entry & ~net.closed)
        for i in np.flatnonzero(at_end):
            if topo.is_entry[lane[i]]:
                candidates = [int(lane[i])]
            else:
                order = np.random.default_rng((self.cfg.seed, i, int(self.recycled[i]), 2)).permutation(len(entries))
                candidates = [int(entries[k]) for k in order]
            for target in candidates:
                s_new = self._free_slot(i, target, max(speed[i], 0.0))
                if s_new is not None:
                    v = safe_start_speed(
                        net, topo, target, s_new, max(speed[i], 0.0), self.cfg.vehicle_control.stop_decision_mps2
                    )
                    self._teleport(i, target, s_new, v)
                    break

    def _free_slot(self, i: int, lane: int, speed: float) -> float | None:
        """The first of ``RECYCLE_SLOTS_M`` on ``lane`` with room for vehicle ``i`` at ``speed``, or ``None``."""
        ctrl = self.controller
        same = np.flatnonzero((ctrl.lane_idx == lane) & (np.arange(self.num_moving) != i))
        need = self.box_half[same, 0] + self.box_half[i, 0] + self.cfg.traffic.min_spawn_gap_m + speed
        for s_new in RECYCLE_SLOTS_M:
            if s_new > self.network.length_m[lane] - LANE_END_MARGIN_M and not self.network.closed[lane]:
                break
            if np.all(np.abs(ctrl.s_m[same] - s_new) >= need):
                return float(s_new)
        return None

    def _teleport(self, i: int, lane: int, s_m: float, speed: float) -> None:
        d = self.data
        xy, yaw = self.network.position(np.array([lane]), np.array([s_m]))
        q = self.vehicle_qpos[i]
        d.qpos[q : q + 3] = [xy[0, 0], xy[0, 1], d.qpos[q + 2]]
        d.qpos[q + 3 : q + 7] = [np.cos(yaw[0] / 2), 0.0, 0.0, np.sin(yaw[0] / 2)]
        dof = self.vehicle_dof[i]
        d.qvel[dof : dof + 6] = [speed * np.cos(yaw[0]), speed * np.sin(yaw[0]), 0, 0, 0, 0]
        d.qvel[self.wheel_dof[i]] = speed / self.vehicle_params.wheel_radius_m[i]
        self.controller.s_m[i] = s_m
        self.controller.set_lane(np.array([i]), np.array([lane]))
        self.controller.reset_vehicles(np.array([i]), np.array([speed]))
        self.recycled[i] += 1
        mujoco.mj_forward(self.model, d)

    # ------------------------------------------------------------------ queries
    def agents(self) -> list[Agent]:
        """Every cooperating agent (ego first, then CAVs, UAVs, RSUs) with its LiDAR site pose."""
        m, d = self.model, self.data
        out = []

        def add(name: str, kind: str, body: int, site_name: str, is_ego: bool = False) -> None:
            site = m.site(site_name).id
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, d.site_xmat[site])
            out.append(Agent(name, kind, is_ego, body, site, d.site_xpos[site].copy(), quat))

        for i, v in enumerate(self.plan.vehicles):
            if v.role in ("ego", "cav"):
                add(v.name, "cav", int(self.vehicle_body[i]), f"{v.name}/lidar", v.role == "ego")
        for u, b in zip(self.plan.uavs, self.uav_body, strict=True):
            add(u.name, "uav", int(b), f"{u.name}/lidar")
        for r in self.plan.rsus:
            if r.place.body is None:
                add(r.name, "rsu", m.body(f"{r.name}/rsu").id, f"{r.name}/lidar")
            else:
                add(r.name, "rsu", m.body(r.place.body).id, f"{r.place.body}/lidar")
        return out

    def boxes(self) -> np.ndarray:
        """Ground-truth boxes [V, 7] ``(x, y, z, l, w, h, yaw)`` of all vehicles (order of ``vehicle_names``),
        world frame, from the extents of each vehicle's geoms."""
        d = self.data
        xmat = d.xmat[self.vehicle_body].reshape(-1, 3, 3)
        center = d.xpos[self.vehicle_body] + np.einsum("nij,nj->ni", xmat, self.box_center)
        yaw = np.arctan2(xmat[:, 1, 0], xmat[:, 0, 0])
        return np.concatenate([center, 2 * self.box_half, yaw[:, None]], axis=1)

    def future_boxes(self, delays_s: tuple[float, ...]) -> np.ndarray:
        """Ground-truth boxes [D, V, 7] (``boxes``) at ``delays_s`` (ascending, whole physics steps) after the
        current time: the world is stepped ahead (vehicle and UAV controllers included, no recycling) and put
        back exactly where it was (``state_dict``), so what follows does not change."""
        dt = self.cfg.physics.timestep_s
        steps = [round(d / dt) for d in delays_s]
        if any(abs(n * dt - d) > 1e-9 for n, d in zip(steps, delays_s, strict=True)) or steps != sorted(steps):
            raise ValueError(f"delays {delays_s} must be ascending whole multiples of the {dt} s physics step")
        if min(steps, default=0) < 0:
            raise ValueError(f"delays {delays_s} must be >= 0")
        state, out, done = (self.state_dict() if max(steps, default=0) else None), [], 0
        for n in steps:
            for _ in range(n - done):
                self._physics_step()
            if n > done:
                mujoco.mj_kinematics(self.model, self.data)
            done = n
            out.append(self.boxes())
        if state is not None:
            self.load_state_dict(state)
        return np.stack(out) if out else np.zeros((0, len(self.vehicle_body), 7))

    def uav_tracking_rms_m(self) -> np.ndarray:
        """RMS distance [U] between each UAV and its reference since the last reset."""
        return np.sqrt(self._uav_sq_error / max(self._uav_samples, 1))

    def lateral_errors_m(self) -> np.ndarray:
        """Cross-track offset [V] of each vehicle's front axle from its lane centre line."""
        return self.controller.lateral_m.copy()

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when none)."""
        return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(self.data.warning) if w.number}

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything needed to continue this world bit-identically (with ``load_state_dict``)."""
        d = self.data
        physics = np.zeros(mujoco.mj_stateSize(self.model, PHYSICS_STATE))
        mujoco.mj_getState(self.model, d, physics, PHYSICS_STATE)
        state = {
            "time_s": np.array(self.time_s),
            "slot": np.array(self.slot),
            "steps": np.array(self._steps),
            "physics": physics,
            "qpos": d.qpos.copy(),
            "odometer_m": self.odometer_m.copy(),
            "recycled": self.recycled.copy(),
            "standing_s": self.standing_s.copy(),
            "max_standing_s": self.max_standing_s.copy(),
            "uav_sq_error": self._uav_sq_error.copy(),
            "uav_samples": np.array(self._uav_samples),
            "boxes": self.boxes(),
        }
        state.update({f"controller/{k}": v for k, v in self.controller.state_dict().items()})
        return state

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        d = self.data
        self.time_s, self.slot, self._steps = float(state["time_s"]), int(state["slot"]), int(state["steps"])
        mujoco.mj_setState(self.model, d, state["physics"], PHYSICS_STATE)
        self.odometer_m, self.recycled = state["odometer_m"].copy(), state["recycled"].copy()
        self.standing_s, self.max_standing_s = state["standing_s"].copy(), state["max_standing_s"].copy()
        self._uav_sq_error, self._uav_samples = state["uav_sq_error"].copy(), int(state["uav_samples"])
        self.controller.load_state_dict({k[11:]: v for k, v in state.items() if k.startswith("controller/")})
        mujoco.mj_forward(self.model, d)
