"""Ground-vehicle controllers, batched over all vehicles of a world.

Lateral: Stanley steering at the front axle with curvature feed-forward, a small integral on the
cross-track error and yaw-rate damping, split into left/right wheel angles by Ackermann geometry.
Longitudinal: the Intelligent Driver Model (Treiber, Hennecke & Helbing 2000) gives the acceleration that
keeps a safe gap to the leader; a reference speed integrates it and a PI loop turns reference speed and
acceleration into wheel torques. Leaders are found along each vehicle's path: its own lane, the two lanes
its route takes next (``agcp_mj.scene.routing``), sibling connectors where they still overlap, and across a
merge (zipper) near merge points. Closed stop lines and the ends of lanes leading nowhere are obstacles; a
vehicle slows ahead of a lane with a lower limit (a turn) so that it enters at that limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agcp_mj.scene.config import SignalCfg, VehicleControlCfg
from agcp_mj.scene.junctions import Signals, Topology
from agcp_mj.scene.lanes import LaneNetwork
from agcp_mj.scene.routing import Router, StopLines

GRAVITY_MPS2 = 9.81


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class VehicleParams:
    """Per-vehicle constants, each field shaped [V]."""

    wheelbase_m: np.ndarray
    track_m: np.ndarray
    """Distance between the left and right front wheels."""
    front_axle_m: np.ndarray
    """x of the front axle in the body frame."""
    wheel_radius_m: np.ndarray
    half_length_m: np.ndarray
    mass_kg: np.ndarray
    max_torque_nm: np.ndarray
    """Torque limit of one wheel motor."""
    max_steer_rad: np.ndarray
    desired_speed_mps: np.ndarray


def idm_acceleration(
    v: np.ndarray, v0: np.ndarray, gap: np.ndarray, dv: np.ndarray, cfg: VehicleControlCfg
) -> np.ndarray:
    """Intelligent Driver Model acceleration [V] for speed v, desired speed v0, bumper gap and closing
    speed dv = v - v_leader (gap = inf for a free road)."""
    s_star = cfg.idm_min_gap_m + np.maximum(
        0.0, v * cfg.idm_headway_s + v * dv / (2.0 * np.sqrt(cfg.idm_accel_mps2 * cfg.idm_brake_mps2))
    )
    free = 1.0 - (np.maximum(v, 0.0) / np.maximum(v0, 0.1)) ** 4
    interaction = (s_star / np.maximum(gap, 0.1)) ** 2
    return cfg.idm_accel_mps2 * (free - interaction)


def ackermann(delta: np.ndarray, wheelbase: np.ndarray, track: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right front-wheel angles [V] for a bicycle-model steering angle ``delta`` [V]."""
    t = np.tan(delta)
    left = np.arctan(wheelbase * t / (wheelbase - 0.5 * track * t))
    right = np.arctan(wheelbase * t / (wheelbase + 0.5 * track * t))
    return left, right


class VehicleController:
    """Lane keeping and car following for V vehicles, one call per physics step.

    Args:
        network: the lanes.
        params: per-vehicle constants.
        lane_idx: each vehicle's lane at the start [V].
        cfg: controller gains and rules.
        stop_at_lane_end: vehicles [V] that stop at the end of a lane leading nowhere (the others are
            recycled by the world).
        topology: the lane graph (built from ``network`` when omitted).
        signals: the junctions' signals (none when omitted: the network has no signalled stop line).
        avoid_dead: vehicles [V] whose routes avoid map exits (default: ``stop_at_lane_end``).
        route_seed: seed of the route draws.
        turn_weights: relative chance of a left, straight and right successor (default: uniform).
    """

    def __init__(
        self,
        network: LaneNetwork,
        params: VehicleParams,
        lane_idx: np.ndarray,
        cfg: VehicleControlCfg,
        stop_at_lane_end: np.ndarray,
        topology: Topology | None = None,
        signals: Signals | None = None,
        avoid_dead: np.ndarray | None = None,
        route_seed: int = 0,
        turn_weights: tuple[float, float, float] | None = None,
    ):
        self.network = network
        self.params = params
        self.cfg = cfg
        self.stop_at_lane_end = stop_at_lane_end
        self.lane_idx = np.asarray(lane_idx).copy()
        self.topology = Topology(network) if topology is None else topology
        self.routed = bool(self.topology.num_successors.any())
        """Whether any lane continues into another (otherwise the route terms are skipped)."""
        avoid = stop_at_lane_end if avoid_dead is None else avoid_dead
        self.router = Router(self.topology, self.lane_idx, avoid, route_seed, turn_weights)
        if signals is None:
            signals = Signals([], np.zeros(0), np.zeros(0, dtype=int), SignalCfg())
        self.stop_lines = StopLines(network, self.topology, signals, cfg, len(self.lane_idx))
        self.signalled = bool((self.topology.signal_junction >= 0).any())
        self.hint: np.ndarray | None = None
        n = len(self.lane_idx)
        self.v_ref = np.zeros(n)
        self.speed_integral = np.zeros(n)
        self.lateral_integral = np.zeros(n)
        self.s_m = np.zeros(n)
        self.lateral_m = np.zeros(n)
        # For a lane that merges: the arc length on the target lane where it ends.
        self.merge_target = np.full(len(network.lanes), -1)
        self.merge_s_m = np.zeros(len(network.lanes))
        for i, lane in enumerate(network.lanes):
            if lane.merge_into is not None:
                j = network.index[lane.merge_into]
                self.merge_target[i] = j
                self.merge_s_m[i] = network.project(np.array([j]), lane.points[-1:]).s_m[0]

    def state_dict(self) -> dict[str, np.ndarray]:
        state = {
            k: getattr(self, k).copy()
            for k in ("lane_idx", "v_ref", "speed_integral", "lateral_integral", "s_m", "lateral_m")
        } | {"hint": np.full(len(self.lane_idx), -1) if self.hint is None else self.hint.copy()}
        state.update({f"route/{k}": v for k, v in self.router.state_dict().items()})
        state.update({f"stop/{k}": v for k, v in self.stop_lines.state_dict().items()})
        return state

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        for k in ("lane_idx", "v_ref", "speed_integral", "lateral_integral", "s_m", "lateral_m"):
            setattr(self, k, np.array(state[k]))
        hint = np.array(state["hint"])
        self.hint = None if np.any(hint < 0) else hint
        self.router.load_state_dict({k[6:]: v for k, v in state.items() if k.startswith("route/")})
        self.stop_lines.load_state_dict({k[5:]: v for k, v in state.items() if k.startswith("stop/")})

    def reset_vehicles(self, which: np.ndarray, speed_mps: np.ndarray) -> None:
        """Clears the controller state of vehicles ``which`` (e.g. after a respawn) at the given speeds."""
        self.v_ref[which] = speed_mps
        self.speed_integral[which] = 0.0
        self.lateral_integral[which] = 0.0
        if self.hint is not None:
            self.hint[which] = -1  # searched along the whole lane at the next update

    def set_lane(self, which: np.ndarray, lane_idx: np.ndarray) -> None:
        """Moves vehicles ``which`` onto other lanes (their next projection searches the whole lane); their
        routes are drawn anew from there."""
        self.lane_idx[which] = lane_idx
        if self.hint is not None:
            self.hint[which] = -1
        for i, lane in zip(np.atleast_1d(which), np.atleast_1d(lane_idx), strict=True):
            self.router.plan(int(i), int(lane))
        self.stop_lines.committed[which] = False
        self.stop_lines.saw_green[which] = False

    def path_gaps(self) -> tuple[np.ndarray, np.ndarray]:
        """Distance along each vehicle's path to every other vehicle: ``d[i, j]`` [V, V] (NaN where j is not
        on i's path), and the bumper-to-bumper gap to the lane end (inf where not stopping there)."""
        net, lane, s = self.network, self.lane_idx, self.s_m
        length = net.length_m[lane]
        same = lane[:, None] == lane[None, :]
        d = s[None, :] - s[:, None]
        closed = net.closed[lane][:, None]
        d = np.where(same & closed, wrap_angle(d / length[:, None] * 2 * np.pi) * length[:, None] / (2 * np.pi), d)
        d = np.where(same, d, np.nan)
        target = self.merge_target[lane]
        to_merge = np.where(target >= 0, length - s, np.inf)
        merge_s = self.merge_s_m[lane]
        horizon = self.cfg.merge_horizon_m
        near = to_merge < horizon
        # i on a merging lane, j on its target: j at (s_j - merge_s_i) beyond i's merge point.
        i_merges = (target[:, None] == lane[None, :]) & near[:, None]
        d_i = to_merge[:, None] + (s[None, :] - merge_s[:, None])
        i_merges &= np.abs(s[None, :] - merge_s[:, None]) < horizon
        d = np.where(i_merges, d_i, d)
        # j on a lane merging into i's lane: j's merge point is at merge_s_j on i's lane.
        j_merges = (target[None, :] == lane[:, None]) & near[None, :]
        d_j = (merge_s[None, :] - to_merge[None, :]) - s[:, None]
        j_merges &= np.abs(merge_s[None, :] - s[:, None]) < horizon
        d = np.where(j_merges, d_j, d)
        # i and j on different lanes merging into the same target.
        both = (target[:, None] == target[None, :]) & (target[:, None] >= 0) & ~same & near[:, None] & near[None, :]
        finite_merge = np.where(near, to_merge, 0.0)
        d = np.where(both, finite_merge[:, None] - finite_merge[None, :], d)
        if self.routed:
            d = self._route_gaps(d)
        np.fill_diagonal(d, np.nan)
        ends = self.stop_at_lane_end & self.topology.is_exit[lane]
        end_gap = np.where(ends, length - s - self.params.half_length_m, np.inf)
        return d, end_gap

    def _route_gaps(self, d: np.ndarray) -> np.ndarray:
        """Adds to ``d`` [V, V] the vehicles on the next two lanes of each vehicle's route and on sibling
        connectors (leaving the same lane) where those still overlap."""
        net, topo, lane, s = self.network, self.topology, self.lane_idx, self.s_m
        nxt, nxt2 = self.router.next, self.router.next2
        rem = net.length_m[lane] - s
        free = np.isnan(d)
        on_next = (lane[None, :] == nxt[:, None]) & free
        d = np.where(on_next, rem[:, None] + s[None, :], d)
        len_next = np.where(nxt >= 0, net.length_m[np.maximum(nxt, 0)], 0.0)
        on_next2 = (lane[None, :] == nxt2[:, None]) & np.isnan(d)
        d = np.where(on_next2, (rem + len_next)[:, None] + s[None, :], d)
        pred = topo.connector_pred
        conn = topo.is_connector[lane]
        near_start = conn & (s < topo.diverge_m[lane])
        # j has just turned onto a sibling of i's next connector
        pred_next = np.where(nxt >= 0, pred[np.maximum(nxt, 0)], -1)
        sib = (pred[lane][None, :] == pred_next[:, None]) & (pred_next[:, None] >= 0) & near_start[None, :]
        d = np.where(sib & (lane[None, :] != nxt[:, None]) & np.isnan(d), rem[:, None] + s[None, :], d)
        # i and j on sibling connectors, i still where they overlap
        both = (pred[lane][:, None] == pred[lane][None, :]) & conn[:, None] & conn[None, :] & near_start[:, None]
        return np.where(both & (lane[:, None] != lane[None, :]) & np.isnan(d), s[None, :] - s[:, None], d)

    def leaders(self, speed: np.ndarray, time_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Leader index (-1 for none), bumper gap and leader speed for every vehicle [V]; a closed stop line
        or the end of a lane leading nowhere is a leader standing still (index -1)."""
        d, end_gap = self.path_gaps()
        if self.signalled:
            line = self.stop_lines.gaps(time_s, self.lane_idx, self.s_m, self.params.half_length_m, self.router)
            end_gap = np.minimum(end_gap, line)
        half = self.params.half_length_m
        ahead = np.where((d > 0) & (d < self.cfg.lookahead_leader_m), d, np.inf)
        leader = np.argmin(ahead, axis=1)
        has = np.isfinite(ahead[np.arange(len(leader)), leader])
        gap = np.where(has, ahead[np.arange(len(leader)), leader] - half - half[leader], np.inf)
        v_lead = np.where(has, speed[leader], 0.0)
        use_end = end_gap < gap
        gap = np.where(use_end, end_gap, gap)
        v_lead = np.where(use_end, 0.0, v_lead)
        leader = np.where(has & ~use_end, leader, -1)
        return leader, gap, v_lead

    def approach_speed_mps(self) -> np.ndarray:
        """The highest speed [V] from which a vehicle still slows to its next lane's limit with
        ``curve_decel_mps2`` by the time its front axle gets there (inf without a next lane)."""
        net, nxt = self.network, self.router.next
        to_end = net.length_m[self.lane_idx] - self.s_m - self.params.front_axle_m
        limit = net.speed_limit_mps[np.maximum(nxt, 0)]
        cap = np.sqrt(limit**2 + 2.0 * self.cfg.curve_decel_mps2 * np.maximum(to_end, 0.0))
        return np.where(nxt >= 0, cap, np.inf)

    def update(
        self,
        pos: np.ndarray,
        yaw: np.ndarray,
        speed: np.ndarray,
        yaw_rate: np.ndarray,
        dt: float,
        time_s: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Controls for one physics step.

        Args:
            pos: body origins [V, 2] (x, y) in the world frame.
            yaw: headings [V]; speed: forward speeds [V]; yaw_rate: [V] rad/s.
            dt: physics step.
            time_s: simulation time (for the signals).

        Returns:
            steer_left, steer_right [V] (rad) and the torque of each of the four wheel motors [V].
        """
        p, cfg, net = self.params, self.cfg, self.network
        fwd = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
        front = pos + fwd * p.front_axle_m[:, None]
        hint = self.hint
        if hint is not None and np.any(hint < 0):
            lost = hint < 0
            hint = hint.copy()
            hint[lost] = net.project(self.lane_idx[lost], front[lost]).index
        proj = net.project(self.lane_idx, front, hint)
        # A vehicle at the end of a merging lane continues on the target lane, one on a routed lane on the
        # next lane of its route.
        target = self.merge_target[self.lane_idx]
        cont = np.where(target >= 0, target, self.router.next)
        done = (cont >= 0) & (proj.s_m >= net.length_m[self.lane_idx] - 0.5)
        if np.any(done):
            which = np.flatnonzero(done)
            if self.signalled:
                self.stop_lines.entered(which, self.lane_idx[which], time_s)
            for i in which[target[which] < 0]:
                self.router.advance(int(i))
            self.lane_idx = np.where(done, cont, self.lane_idx)
            full = net.project(self.lane_idx[done], front[done])
            index = proj.index.copy()
            index[done] = full.index
            proj = net.project(self.lane_idx, front, index)
        self.hint = proj.index
        # The body origin's arc length: used for gaps between vehicles.
        self.s_m = proj.s_m - p.front_axle_m
        self.lateral_m = proj.lateral_m

        heading_error = wrap_angle(proj.heading - yaw)
        self.lateral_integral = np.clip(self.lateral_integral + proj.lateral_m * dt, -5.0, 5.0)
        delta = (
            cfg.curvature_feedforward * np.arctan(p.wheelbase_m * proj.curvature)
            + heading_error
            - np.arctan(cfg.stanley_gain * proj.lateral_m / (np.abs(speed) + cfg.stanley_soft_mps))
            - cfg.lateral_integral_gain * self.lateral_integral
            - cfg.yaw_rate_damping_s * (yaw_rate - speed * proj.curvature)
        )
        delta = np.clip(delta, -p.max_steer_rad, p.max_steer_rad)
        left, right = ackermann(delta, p.wheelbase_m, p.track_m)

        if self.signalled:
            self.stop_lines.update(time_s, self.lane_idx, self.s_m, speed, p.half_length_m, self.router)
        _, gap, v_lead = self.leaders(speed, time_s)
        v0 = np.minimum(p.desired_speed_mps, net.speed_limit_mps[self.lane_idx])
        if self.routed:
            v0 = np.minimum(v0, self.approach_speed_mps())
        accel = np.clip(idm_acceleration(speed, v0, gap, speed - v_lead, cfg), -cfg.max_brake_mps2, cfg.idm_accel_mps2)
        self.v_ref = np.clip(self.v_ref + accel * dt, 0.0, np.maximum(speed + 2.0, 0.0))
        error = self.v_ref - speed
        self.speed_integral = np.clip(self.speed_integral + error * dt, -2.0, 2.0)
        accel_cmd = accel + cfg.speed_gain_per_s * error + cfg.speed_integral_gain_per_s2 * self.speed_integral
        # Standing still with a stop ahead: hold with a brake torque instead of rolling back and forth.
        hold = (self.v_ref < 0.05) & (np.abs(speed) < 0.3)
        accel_cmd = np.where(hold, -3.0 * speed, accel_cmd)
        torque = np.clip(p.mass_kg * accel_cmd * p.wheel_radius_m / 4.0, -p.max_torque_nm, p.max_torque_nm)
        return left, right, torque
