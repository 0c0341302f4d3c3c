"""Dataset episodes as detector inputs: every agent's points in its level frame, level poses, boxes and the
targets of single-agent and cooperative detection.

An agent's *level frame* has its origin at the agent's LiDAR, x along the sensor's heading projected on the
ground and z up (``agcp_mj.perception.model.level_frame``). Its pose in the world is ``(x, y, z, yaw)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from agcp_mj.agents import AGENT_NAMES
from agcp_mj.lidar import WorldLidar
from agcp_mj.paths import episode_files
from agcp_mj.perception.config import HEIGHTS, BevGridCfg, PerceptionCfg
from agcp_mj.perception.dataset import Episode, agent_points, load_episode, stack_frames
from agcp_mj.perception.model import level_frame, to_model_heights
from agcp_mj.scene import World
from agcp_mj.scene.world import quat_to_mat


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to [-pi, pi)."""
    return torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi


def level_poses(poses: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """Sensor rotations [N, 3, 3] and level poses [N, 4] (x, y, z, yaw) of sensor poses [N, 7] (position,
    quaternion wxyz), as float64 tensors."""
    rot = torch.from_numpy(quat_to_mat(poses[:, 3:]))
    yaw = torch.atan2(rot[:, 1, 0], rot[:, 0, 0])
    return rot, torch.cat([torch.from_numpy(poses[:, :3]), yaw[:, None]], 1)


def relative_poses(ego: torch.Tensor, others: torch.Tensor) -> torch.Tensor:
    """SE(2) poses [K, 3] (x, y, yaw) in the level frame ``ego`` [4] of poses ``others`` [K, 3+] (x, y first,
    yaw last: level poses or (x, y, yaw))."""
    d = others[:, :2] - ego[:2]
    c, s = torch.cos(ego[3]), torch.sin(ego[3])
    return torch.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], wrap_angle(others[:, -1] - ego[3])], 1)


def boxes_in_level_frame(boxes: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
    """World boxes [V, 7] (x, y, z, l, w, h, yaw) expressed in the level frame ``pose`` [4]."""
    rel = relative_poses(pose, torch.cat([boxes[:, :2], boxes[:, 6:7]], 1))
    z = boxes[:, 2:3] - pose[2]
    return torch.cat([rel[:, :2], z, boxes[:, 3:6], rel[:, 2:3]], 1)


def centres_in_grid(boxes: torch.Tensor, grid: BevGridCfg) -> torch.Tensor:
    """Mask [V] of boxes whose centre lies in the grid's x-y extent (upper bounds excluded)."""
    x, y = boxes[:, 0], boxes[:, 1]
    return (x >= grid.x_range_m[0]) & (x < grid.x_range_m[1]) & (y >= grid.y_range_m[0]) & (y < grid.y_range_m[1])


@dataclass
class Frame:
    """One recorded instant: S agents, V vehicles (tensors on the data's device)."""

    points: list[torch.Tensor]
    """Per agent [N_s, 4]: x, y, z in its level frame, intensity."""
    types: list[str]
    """Per agent: ``cav``, ``rsu`` or ``uav``."""
    poses: torch.Tensor
    """[S, 4] level poses (x, y, z, yaw) in the world."""
    boxes: torch.Tensor
    """[V, 7] vehicle boxes in the world."""
    hits: torch.Tensor
    """[S, V] returns of agent s on vehicle v."""
    own_vehicle: torch.Tensor
    """[S] the vehicle index of each CAV agent, -1 for RSUs and UAVs."""

    def single_targets(self, agent: int, grid: BevGridCfg, min_hits: int = 1) -> torch.Tensor:
        """Boxes [G, 7] in ``agent``'s level frame that it hit ``min_hits`` times, centred in ``grid``."""
        boxes = boxes_in_level_frame(self.boxes, self.poses[agent])
        return boxes[(self.hits[agent] >= min_hits) & centres_in_grid(boxes, grid)]

    def coop_targets(self, ego: int, agents: list[int], grid: BevGridCfg, min_hits: int = 1) -> torch.Tensor:
        """Cooperative ground truth of ``ego`` [G, 7] (its level frame): vehicles centred in its grid, other
        than its own, that the agents ``agents`` (ego included or not) hit ``min_hits`` times together."""
        return boxes_in_level_frame(self.boxes, self.poses[ego])[self.coop_mask(ego, agents, grid, min_hits)]

    def coop_mask(self, ego: int, agents: list[int], grid: BevGridCfg, min_hits: int = 1) -> torch.Tensor:
        """[V] bool: the vehicles of ``coop_targets``."""
        boxes = boxes_in_level_frame(self.boxes, self.poses[ego])
        keep = (self.hits[agents].sum(0) >= min_hits) & centres_in_grid(boxes, grid)
        if int(self.own_vehicle[ego]) >= 0:
            keep[self.own_vehicle[ego]] = False
        return keep


def turn_frames(frame: Frame, angles: torch.Tensor) -> Frame:
    """``frame`` with each agent's level frame turned by ``angles`` [S] (radians, about its vertical): its
    points are expressed in the turned frame and its pose's yaw grows by the angle. The world is unchanged
    (every point and box keeps its world place, and so its place in any other agent's frame); the agent sees
    it at another heading (a training augmentation: ``PerceptionTrainCfg.turn_deg``)."""
    a = angles.to(frame.poses)
    points = []
    for pts, ang in zip(frame.points, a, strict=True):
        c, s = torch.cos(ang).to(pts.dtype), torch.sin(ang).to(pts.dtype)
        x, y = pts[:, 0], pts[:, 1]
        points.append(torch.cat([torch.stack([c * x + s * y, -s * x + c * y], 1), pts[:, 2:]], 1))
    poses = frame.poses.clone()
    poses[:, 3] = wrap_angle(poses[:, 3] + a)
    return dataclasses.replace(frame, points=points, poses=poses)


def episode_frames(ep: Episode, device: torch.device, heights: str = "ground") -> list[Frame]:
    """The frames of a recorded episode, preprocessed on ``device`` (``frames_from_arrays``)."""
    return frames_from_arrays(ep.data, device, heights)


def frame_from_record(
    raw: dict, world: World, lidar: WorldLidar, model_cfg: PerceptionCfg, device: torch.device
) -> Frame:
    """The ``Frame`` of a scan of the world's current state (``record_frame(world, lidar, grid)``, the
    arrays a dataset saves), preprocessed for a model of ``model_cfg`` as ``episode_frames`` preprocesses a
    recorded one."""
    return frames_from_arrays(stack_frames([raw], lidar.agents, world), device, model_cfg.heights)[0]


def frames_from_arrays(d: dict[str, np.ndarray], device: torch.device, heights: str = "ground") -> list[Frame]:
    """Frames of the stacked arrays of an episode (``stack_frames``; the dataset layout), preprocessed
    (level-frame points, level poses) on ``device``. ``heights`` (``PerceptionCfg.heights``, whose default
    it shares; pass the model's): ``ground`` moves the level frame's origin down to the ground below each
    LiDAR (world z = 0), so points and boxes carry heights above the ground and the level poses' z is 0;
    ``sensor`` keeps it at the LiDAR (``agcp_mj.perception.model.to_model_heights``)."""
    if heights not in HEIGHTS:
        raise ValueError(f"heights: must be one of {HEIGHTS}, got {heights!r}")
    S = len(d["agent_types"])
    F = len(d["time_s"])
    rot, lev = level_poses(d["poses"].reshape(F * S, 7))
    points = []
    for k in range(F * S):
        p = level_frame(torch.from_numpy(agent_points(d, k)).double(), rot[k])
        to_model_heights(p, lev[k, 2], heights)
        points.append(p.float().to(device))
    if heights == "ground":
        lev[:, 2] = 0.0
    types = [AGENT_NAMES[int(t)] for t in d["agent_types"]]
    vehicles = list(d["vehicle_names"])
    own = torch.tensor(
        [
            vehicles.index(n) if t == "cav" and n in vehicles else -1
            for n, t in zip(d["agent_names"], types, strict=True)
        ],
        device=device,
    )
    lev = lev.reshape(F, S, 4).to(device)
    boxes = torch.from_numpy(d["boxes"]).double().to(device)
    hits = torch.from_numpy(d["hits"]).to(device)
    return [Frame(points[f * S : (f + 1) * S], types, lev[f], boxes[f], hits[f], own) for f in range(F)]


def episode_paths(folders: str | Path | Sequence[str | Path]) -> list[Path]:
    """The episode files of a dataset folder (``agcp perception record --out``), or of several one after the
    other, in order; a folder without any raises."""
    paths = []
    for folder in [folders] if isinstance(folders, (str, Path)) else folders:
        found = episode_files(folder)
        if not found:
            raise FileNotFoundError(
                f"{folder}: no episode_*.npz files (make them with `agcp perception record --out {folder}`)"
            )
        paths += found
    return paths


def load_frames(paths: list[Path], device: str | torch.device = "cpu", heights: str = "ground") -> list[Frame]:
    """Every frame of the episodes ``paths``, preprocessed on ``device`` (``heights``: see ``episode_frames``)."""
    device = torch.device(device)
    return [f for p in paths for f in episode_frames(load_episode(p), device, heights)]
