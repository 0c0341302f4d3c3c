"""The simulated world: a composed MuJoCo model, its data, and the controllers that drive its agents."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from agcp_mj.config import WorldCfg
from agcp_mj.scene.builder import ScenePlan, agent_assets, compose, plan_agents
from agcp_mj.scene.lanes import LaneNetwork
from agcp_mj.scene.quad_control import QuadController
from agcp_mj.scene.scenefile import SceneError, SceneInfo, load_scene_spec, read_scene
from agcp_mj.scene.trajectory import Reference, WaypointTrajectory, escort, patrol
from agcp_mj.scene.vehicle_control import VehicleController, VehicleParams

WHEELS = ("fl", "fr", "rl", "rr")
RECYCLE_ZONE_M = 15.0
RECYCLE_SLOTS_M = np.arange(5.0, 105.0, 5.0)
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
        rng = np.random.default_rng(cfg.seed)
        self.plan: ScenePlan = plan_agents(info, self.network, cfg, rng)
        self._init_uav_trajectories()
        start = {u.name: self._uav_reference(i, 0.0).pos for i, u in enumerate(self.plan.uavs)}
        self.spec = compose(spec, self.network, self.plan, cfg, start)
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

    def _bind_vehicles(self) -> None:
        m = self.model
        assets = agent_assets()
        vs = self.plan.vehicles
        self.vehicle_names = [v.name for v in vs]
        self.vehicle_body = np.array([m.body(f"{v.name}/{v.kind}").id for v in vs], dtype=int)
        jnt = m.body_jntadr[self.vehicle_body]
        self.vehicle_qpos = m.jnt_qposadr[jnt]
        self.vehicle_dof = m.jnt_dofadr[jnt]
        act = lambda v, n: m.actuator(f"{v.name}/{n}").id  # noqa: E731
        self.steer_act = np.array([[act(v, "steer_fl"), act(v, "steer_fr")] for v in vs], dtype=int).reshape(-1, 2)
        self.drive_act = np.array([[act(v, f"drive_{w}") for w in WHEELS] for v in vs], dtype=int).reshape(-1, 4)
        self.wheel_dof = np.array(
            [[m.jnt_dofadr[m.joint(f"{v.name}/wheel_{w}").id] for w in WHEELS] for v in vs], dtype=int
        ).reshape(-1, 4)
        body_x = lambda v, n: m.body_pos[m.body(f"{v.name}/{n}").id]  # noqa: E731
        self.box_center = np.array([assets[v.kind].box_center_m for v in vs]).reshape(-1, 3)
        self.box_half = np.array([assets[v.kind].half_size_m for v in vs]).reshape(-1, 3)
        params = VehicleParams(
            wheelbase_m=np.array([body_x(v, "steer_fl")[0] - body_x(v, "wheel_rl")[0] for v in vs]),
            track_m=np.array([body_x(v, "steer_fl")[1] - body_x(v, "steer_fr")[1] for v in vs]),
            front_axle_m=np.array([body_x(v, "steer_fl")[0] for v in vs]),
            wheel_radius_m=np.array([m.geom_size[m.geom(f"{v.name}/wheel_fl").id, 0] for v in vs]),
            half_length_m=self.box_half[:, 0].copy(),
            mass_kg=m.body_subtreemass[self.vehicle_body].copy(),
            max_torque_nm=m.actuator_ctrlrange[self.drive_act[:, 0], 1].copy() if vs else np.zeros(0),
            max_steer_rad=m.actuator_ctrlrange[self.steer_act[:, 0], 1].copy() if vs else np.zeros(0),
            desired_speed_mps=np.array([v.speed_mps for v in vs]),
        )
        self.vehicle_params = params
        self.vehicle_lane0 = np.array([self.network.index[v.lane] for v in vs], dtype=int)
        self.is_background = np.array([v.role == "background" for v in vs], dtype=bool)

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
        )
        speed = self.vehicle_params.desired_speed_mps
        yaw = self._vehicle_state()[1]  # at the spawn state (qpos0)
        for i in range(len(self.vehicle_body)):
            dof = self.vehicle_dof[i]
            d.qvel[dof : dof + 2] = speed[i] * np.array([np.cos(yaw[i]), np.sin(yaw[i])])
            d.qvel[self.wheel_dof[i]] = speed[i] / self.vehicle_params.wheel_radius_m[i]
        self.controller.v_ref[:] = speed
        for i, dof in enumerate(self.uav_dof):
            d.qvel[dof : dof + 3] = self._uav_reference(i, 0.0).vel
        mujoco.mj_forward(m, d)
        self.odometer_m = np.zeros(len(self.vehicle_body))
        self.recycled = np.zeros(len(self.vehicle_body), dtype=int)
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
        q = d.qpos[self.vehicle_qpos[:, None] + np.arange(7)]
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
        ego = 0
        if hasattr(self, "data"):
            d = self.data
            q = d.qpos[self.vehicle_qpos[ego] : self.vehicle_qpos[ego] + 7]
            pos, vel = q[:3], d.qvel[self.vehicle_dof[ego] : self.vehicle_dof[ego] + 3]
            rot = quat_to_mat(q[None, 3:])[0]
            yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
        else:  # before the model exists: the ego's spawn point on its lane
            v = self.plan.vehicles[ego]
            xy, heading = self.network.position(np.array([self.network.index[v.lane]]), np.array([v.s_m]))
            pos, yaw = np.array([xy[0, 0], xy[0, 1], 0.0]), float(heading[0])
            vel = v.speed_mps * np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return escort(pos, vel, yaw, u.altitude_m, self.cfg.uav.escort_lead_m)

    def _physics_step(self) -> None:
        m, d, dt = self.model, self.data, self.cfg.physics.timestep_s
        every = self.cfg.physics.vehicle_control_every
        if len(self.vehicle_body) and self._steps % every == 0:
            pos, yaw, speed, yaw_rate = self._vehicle_state()
            left, right, torque = self.controller.update(pos, yaw, speed, yaw_rate, dt * every)
            d.ctrl[self.steer_act[:, 0]] = left
            d.ctrl[self.steer_act[:, 1]] = right
            d.ctrl[self.drive_act] = torque[:, None]
            self.odometer_m += np.abs(speed) * dt * every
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
        if self.cfg.traffic.recycle_background:
            self._recycle()
        self.slot += 1
        self.time_s = self.slot * self.cfg.physics.slot_s

    def _recycle(self) -> None:
        """Background vehicles at the end of an open lane re-enter near its start where there is room."""
        ctrl, net = self.controller, self.network
        lane = ctrl.lane_idx
        at_end = (
            self.is_background
            & ~net.closed[lane]
            & (ctrl.merge_target[lane] < 0)
            & (ctrl.s_m > net.length_m[lane] - RECYCLE_ZONE_M)
        )
        _, _, speed, _ = self._vehicle_state()
        for i in np.flatnonzero(at_end):
            same = np.flatnonzero((lane == lane[i]) & (np.arange(len(lane)) != i))
            need = self.box_half[same, 0] + self.box_half[i, 0] + self.cfg.traffic.min_spawn_gap_m + max(speed[i], 0)
            for s_new in RECYCLE_SLOTS_M:
                if np.all(np.abs(ctrl.s_m[same] - s_new) >= need):
                    self._teleport(i, lane[i], s_new, max(speed[i], 0.0))
                    break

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
            if v.role != "background":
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
        self._uav_sq_error, self._uav_samples = state["uav_sq_error"].copy(), int(state["uav_samples"])
        self.controller.load_state_dict({k[11:]: v for k, v in state.items() if k.startswith("controller/")})
        mujoco.mj_forward(self.model, d)
