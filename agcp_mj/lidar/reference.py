"""MuJoCo's own ray casting (``mj_multiRay``) over a scan pattern: the reference the Warp caster is tested
and benchmarked against."""

from __future__ import annotations

import mujoco
import numpy as np

from agcp_mj.lidar.patterns import ScanPattern


def geomgroup_mask(groups: tuple[int, ...]) -> np.ndarray:
    """``mj_ray``'s geomgroup argument [6] (uint8) enabling ``groups``."""
    mask = np.zeros(6, dtype=np.uint8)
    mask[list(groups)] = 1
    return mask


def multiray_scan(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    pattern: ScanPattern,
    pos: np.ndarray,
    quat_wxyz: np.ndarray,
    groups: tuple[int, ...],
    bodyexclude: int = -1,
) -> tuple[np.ndarray, np.ndarray]:
    """One sensor's scan with ``mj_multiRay``: (distance [R] with -1 for no return, geom id [R]).

    The same conventions as ``LidarCaster``: returns beyond ``max_range_m`` or closer than ``min_range_m``
    are dropped. ``bodyexclude`` is a single body, as in MuJoCo.
    """
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat_wxyz, dtype=float))
    vec = pattern.directions() @ rot.reshape(3, 3).T
    n = len(vec)
    geomid = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n)
    mujoco.mj_multiRay(
        model,
        data,
        np.asarray(pos, dtype=float),
        vec.ravel(),
        geomgroup_mask(groups),
        1,
        bodyexclude,
        geomid,
        dist,
        None,
        n,
        pattern.max_range_m,
    )
    ok = (geomid >= 0) & (dist >= pattern.min_range_m) & (dist <= pattern.max_range_m)
    return np.where(ok, dist, -1.0), np.where(ok, geomid, -1)
