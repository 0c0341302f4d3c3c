"""UAV reference trajectories: smooth (minimum-jerk) waypoint paths, patrols, and escort offsets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_JERK_PEAK = 1.875
"""Peak speed of a rest-to-rest minimum-jerk move is 1.875 * distance / duration."""


@dataclass(frozen=True)
class Reference:
    """Desired position, velocity and acceleration [..., 3] and yaw [...]."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray


class WaypointTrajectory:
    """Rest-to-rest minimum-jerk segments between waypoints, optionally looping back to the first.

    Each segment's duration is chosen so that its peak speed equals ``speed_mps``.
    """

    def __init__(self, waypoints: np.ndarray, speed_mps: float, loop: bool = False, yaw: float = 0.0):
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ValueError(f"waypoints must be [W >= 2, 3], got shape {pts.shape}")
        if speed_mps <= 0:
            raise ValueError(f"speed_mps must be > 0, got {speed_mps}")
        self.points = np.concatenate([pts, pts[:1]]) if loop else pts
        dist = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        if np.any(dist < 1e-6):
            raise ValueError("consecutive waypoints coincide")
        self.durations = MIN_JERK_PEAK * dist / speed_mps
        self.starts = np.concatenate([[0.0], np.cumsum(self.durations)])
        self.loop = loop
        self.yaw = yaw

    @property
    def period_s(self) -> float:
        return float(self.starts[-1])

    def __call__(self, t: float) -> Reference:
        if self.loop:
            t = t % self.period_s
        t = min(max(t, 0.0), self.period_s)
        k = min(int(np.searchsorted(self.starts, t, side="right")) - 1, len(self.durations) - 1)
        T = self.durations[k]
        tau = (t - self.starts[k]) / T
        a, b = self.points[k], self.points[k + 1]
        pos_s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        vel_s = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
        acc_s = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
        d = b - a
        return Reference(a + pos_s * d, vel_s * d, acc_s * d, np.asarray(self.yaw))


def patrol(route_xy: np.ndarray, altitude_m: float, speed_mps: float) -> WaypointTrajectory:
    """Back and forth along a route [P, 2] at a fixed altitude above the ground, looping."""
    route = np.asarray(route_xy, dtype=float)
    there = np.concatenate([route, np.full((len(route), 1), altitude_m)], axis=1)
    back = there[-2:0:-1] if len(there) > 2 else there[:0]
    return WaypointTrajectory(np.concatenate([there, back]), speed_mps, loop=True)


def escort(
    ego_pos: np.ndarray,
    ego_vel: np.ndarray,
    ego_yaw: float,
    altitude_m: float,
    lead_m: float,
    ego_yaw_rate: float = 0.0,
) -> Reference:
    """Holds ``lead_m`` ahead of the ego (along its heading) at ``altitude_m`` above the ground. The reference
    velocity is the ego's, plus, when ``ego_yaw_rate`` is given, the sideways swing of the point ahead of a
    turning ego (yaw rate x lead)."""
    fwd = np.array([np.cos(ego_yaw), np.sin(ego_yaw), 0.0])
    pos = np.array([ego_pos[0], ego_pos[1], altitude_m]) + lead_m * fwd
    vel = np.array([ego_vel[0], ego_vel[1], 0.0])
    if ego_yaw_rate:
        vel = vel + ego_yaw_rate * lead_m * np.array([-fwd[1], fwd[0], 0.0])
    return Reference(pos, vel, np.zeros(3), np.asarray(ego_yaw))
