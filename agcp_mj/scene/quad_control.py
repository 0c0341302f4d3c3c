"""Cascaded quadrotor control: position PD -> thrust vector -> geometric attitude control on SO(3)
(Lee, Leok & McClamroch 2010) -> rotor thrusts by inverting the allocation matrix read from the model."""

from __future__ import annotations

import mujoco
import numpy as np

from agcp_mj.scene.config import QuadControlCfg
from agcp_mj.scene.trajectory import Reference

GRAVITY = np.array([0.0, 0.0, 9.81])


def _vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross costs ~20x more for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def allocation_matrix(model: mujoco.MjModel, body: int, actuators: list[int]) -> np.ndarray:
    """Maps rotor thrusts [4] to (collective thrust, body torque x, y, z) [4] for site-attached motors.

    Each motor's gear ``(0 0 1 0 0 c)`` acts along its site's z axis (assumed parallel to the body z axis)
    and adds the yaw reaction torque ``c * thrust``; the lever arm comes from the site position.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body_rot = data.xmat[body].reshape(3, 3)
    alloc = np.zeros((4, len(actuators)))
    for k, a in enumerate(actuators):
        site = model.actuator_trnid[a, 0]
        r = body_rot.T @ (data.site_xpos[site] - data.xpos[body])
        gear = model.actuator_gear[a]
        alloc[:, k] = [gear[2], r[1] * gear[2], -r[0] * gear[2], gear[5]]
    return alloc


class QuadController:
    """Controls one quadrotor body with four thrust actuators."""

    def __init__(self, model: mujoco.MjModel, body: int, actuators: list[int], cfg: QuadControlCfg):
        self.body = body
        self.actuators = np.array(actuators)
        self.cfg = cfg
        self.mass = float(model.body_subtreemass[body])
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[body])
        rot = rot.reshape(3, 3)
        self.inertia = rot @ np.diag(model.body_inertia[body]) @ rot.T
        self.mix = np.linalg.inv(allocation_matrix(model, body, actuators))
        self.ctrl_low = model.actuator_ctrlrange[self.actuators, 0]
        self.ctrl_high = model.actuator_ctrlrange[self.actuators, 1]
        self.kp = np.array(cfg.pos_gain_per_s2)
        self.kd = np.array(cfg.vel_gain_per_s)
        w = cfg.att_natural_freq_radps
        self.k_att = w * w
        self.k_rate = 2.0 * cfg.att_damping_ratio * w

    def thrust_vector(self, pos: np.ndarray, vel: np.ndarray, ref: Reference) -> np.ndarray:
        """Desired force [3] (N, world frame) with the tilt limited to ``max_tilt_rad``."""
        acc = self.kp * (ref.pos - pos) + self.kd * (ref.vel - vel) + ref.acc
        force = self.mass * (acc + GRAVITY)
        force[2] = max(force[2], 0.2 * self.mass * GRAVITY[2])
        horizontal = np.linalg.norm(force[:2])
        limit = force[2] * np.tan(self.cfg.max_tilt_rad)
        if horizontal > limit:
            force[:2] *= limit / horizontal
        return force

    def __call__(self, qpos: np.ndarray, qvel: np.ndarray, ref: Reference) -> np.ndarray:
        """Rotor thrusts [4] for the free-joint state ``qpos`` [7] (pos, wxyz) and ``qvel`` [6] (linear
        velocity in the world frame, angular velocity in the body frame) and the reference."""
        pos, vel, omega = qpos[:3], qvel[:3], qvel[3:]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, qpos[3:])
        rot = rot.reshape(3, 3)
        force = self.thrust_vector(pos, vel, ref)
        z_des = force / np.linalg.norm(force)
        x_c = np.array([np.cos(ref.yaw), np.sin(ref.yaw), 0.0])
        y_des = _cross(z_des, x_c)
        y_des /= np.linalg.norm(y_des)
        rot_des = np.stack([_cross(y_des, z_des), y_des, z_des], axis=1)
        e_rot = 0.5 * _vee(rot_des.T @ rot - rot.T @ rot_des)
        torque = self.inertia @ (-self.k_att * e_rot - self.k_rate * omega) + _cross(omega, self.inertia @ omega)
        collective = float(force @ rot[:, 2])
        thrusts = self.mix @ np.concatenate([[collective], torque])
        return np.clip(thrusts, self.ctrl_low, self.ctrl_high)
