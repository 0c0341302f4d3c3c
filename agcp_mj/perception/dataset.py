"""Perception datasets from the live simulator: every agent's LiDAR points and pose, ground-truth boxes,
per-agent hit counts and the cooperative ground truth, one compressed ``.npz`` per episode.

Seeded (episode e uses seed ``cfg.seed + e`` for its world and its LiDAR noise), resumable (finished
episodes are skipped; an episode is written to a temporary file and renamed when complete), with a progress
bar. Format (version ``DATASET_VERSION``), per episode with F frames, S agents, V vehicles:

- ``points_cm`` int16 [P, 3]: every agent's valid returns in its sensor frame, in centimetres;
  ``intensity`` uint8 [P] (x 255); ``offsets`` int64 [F * S + 1]: points of frame f, agent s are
  ``offsets[f * S + s] : offsets[f * S + s + 1]``.
- ``poses`` float64 [F, S, 7]: sensor poses in the world frame (position, quaternion wxyz).
- ``boxes`` float32 [F, V, 7]: vehicle boxes (x, y, z, l, w, h, yaw), world frame.
- ``hits`` int32 [F, S, V]: how many returns of agent s fell on vehicle v.
- ``coop_gt`` bool [F, V]: the cooperative ground truth: vehicles other than the ego whose centre lies in
  the ego's BEV grid (``DatasetCfg.grid``, in the ego's sensor frame) and that at least one agent's LiDAR
  hit.
- ``agent_types`` int8 [S] (0 CAV, 1 RSU, 2 UAV), ``agent_names``, ``vehicle_names``, ``time_s`` [F],
  ``version``, ``seed``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agcp_mj.agents import type_code
from agcp_mj.lidar import Scan, WorldLidar
from agcp_mj.paths import read_npz
from agcp_mj.perception.config import BevGridCfg, DatasetCfg
from agcp_mj.recording import compile_lidar, record_episodes, recording_meta
from agcp_mj.scene import World
from agcp_mj.scene.world import quat_to_mat

DATASET_VERSION = 1


def vehicle_hits(world: World, scan: Scan) -> np.ndarray:
    """Returns [S, V]: how many valid returns of each sensor of a one-world scan fell on each vehicle."""
    vehicle_index = np.full(world.model.nbody, -1)
    vehicle_index[world.vehicle_body] = np.arange(len(world.vehicle_body))
    valid, body = scan.valid[0].cpu().numpy(), scan.body[0].cpu().numpy()
    hits = np.zeros((valid.shape[0], len(world.vehicle_body)), dtype=np.int32)
    for s in range(valid.shape[0]):
        veh = vehicle_index[world.model.body_rootid[body[s][valid[s]]]]
        hits[s] = np.bincount(veh[veh >= 0], minlength=len(world.vehicle_body))
    return hits


def in_ego_grid(boxes: np.ndarray, ego_pose: np.ndarray, grid: BevGridCfg) -> np.ndarray:
    """Whether each box centre [V, 7] lies in the ego's BEV grid, taken in the ego's sensor frame (pose [7],
    position and quaternion wxyz): [V] bool."""
    local = (boxes[:, :3] - ego_pose[:3]) @ quat_to_mat(ego_pose[None, 3:])[0]
    return (
        (local[:, 0] >= grid.x_range_m[0])
        & (local[:, 0] < grid.x_range_m[1])
        & (local[:, 1] >= grid.y_range_m[0])
        & (local[:, 1] < grid.y_range_m[1])
    )


def record_frame(world: World, lidar: WorldLidar, grid: BevGridCfg) -> dict:
    """Scans every agent of the world's current state: the arrays of one dataset frame."""
    scan = lidar.scan()
    agents = lidar.agents
    points, intensity, counts = [], [], []
    valid_all, pts_all = scan.valid[0].cpu().numpy(), scan.points[0].cpu().numpy()
    for s in range(len(agents)):
        p = pts_all[s][valid_all[s]]
        points.append(np.round(p[:, :3] * 100.0).astype(np.int16))
        intensity.append(np.round(np.clip(p[:, 3], 0, 1) * 255).astype(np.uint8))
        counts.append(len(p))
    hits = vehicle_hits(world, scan)
    poses = np.array([a.pose for a in agents])
    boxes = world.boxes().astype(np.float32)
    in_grid = in_ego_grid(boxes, poses[0], grid)  # cooperative ground truth, in the ego sensor frame
    is_ego = np.array([v.role == "ego" for v in world.plan.vehicles])
    coop = in_grid & (hits.sum(0) > 0) & ~is_ego
    return {
        "points": points,
        "intensity": intensity,
        "counts": counts,
        "poses": poses,
        "boxes": boxes,
        "hits": hits,
        "coop_gt": coop,
        "time_s": world.time_s,
    }


def episode_arrays(frames: list[dict], agents, world: World, seed: int) -> dict[str, np.ndarray]:
    """The episode file's arrays (module docstring) of recorded ``frames`` (``record_frame``)."""
    return {"version": np.array(DATASET_VERSION), "seed": np.array(seed), **stack_frames(frames, agents, world)}


def stack_frames(frames: list[dict], agents, world: World) -> dict[str, np.ndarray]:
    """Recorded ``frames`` (``record_frame``) stacked in the dataset layout (module docstring)."""
    counts = np.array([c for f in frames for c in f["counts"]], dtype=np.int64)
    return {
        "points_cm": np.concatenate([p for f in frames for p in f["points"]]).reshape(-1, 3),
        "intensity": np.concatenate([i for f in frames for i in f["intensity"]]),
        "offsets": np.concatenate([[0], np.cumsum(counts)]),
        "poses": np.stack([f["poses"] for f in frames]),
        "boxes": np.stack([f["boxes"] for f in frames]),
        "hits": np.stack([f["hits"] for f in frames]),
        "coop_gt": np.stack([f["coop_gt"] for f in frames]),
        "time_s": np.array([f["time_s"] for f in frames]),
        "agent_types": np.array([type_code(a.type) for a in agents], dtype=np.int8),
        "agent_names": np.array([a.name for a in agents]),
        "vehicle_names": np.array(world.vehicle_names),
    }


def _write_episode(path: Path, frames: list[dict], agents, world: World, seed: int) -> None:
    payload = episode_arrays(frames, agents, world, seed)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **payload)
    os.replace(tmp, path)


def generate_dataset(cfg: DatasetCfg) -> list[Path]:
    """Records (or completes) the dataset in ``cfg.out``; returns the episode files."""
    meta = recording_meta(cfg, format="agcp-dataset", version=DATASET_VERSION)
    return record_episodes(cfg, meta, _record_episode, compile_lidar, "dataset")


def _record_episode(job: tuple[DatasetCfg, int, Path]) -> int:
    cfg, seed, path = job
    world = World.build(cfg.world.replace(seed=seed))
    lidar = WorldLidar(world, cfg.lidar, seed=seed)
    frames = []
    for slot in range(cfg.slots_per_episode):
        world.step_slot()
        if (slot + 1) % cfg.frame_every == 0:
            frames.append(record_frame(world, lidar, cfg.grid))
    _write_episode(path, frames, lidar.agents, world, seed)
    return 1


@dataclass(frozen=True)
class Episode:
    """One recorded episode (see the module docstring for the fields)."""

    data: dict[str, np.ndarray]

    @property
    def num_frames(self) -> int:
        return len(self.data["time_s"])

    @property
    def num_agents(self) -> int:
        return len(self.data["agent_types"])

    def points(self, frame: int, agent: int) -> np.ndarray:
        """Returns [N, 4] (x, y, z in metres, sensor frame; intensity in [0, 1]) of one agent in one frame."""
        return agent_points(self.data, frame * self.num_agents + agent)


def agent_points(data: dict[str, np.ndarray], k: int) -> np.ndarray:
    """Points [N, 4] (x, y, z in metres, sensor frame; intensity in [0, 1]) of the ``k``-th (frame, agent) of
    arrays in the dataset layout (frame-major)."""
    a, b = data["offsets"][k], data["offsets"][k + 1]
    xyz = data["points_cm"][a:b].astype(np.float32) / 100.0
    return np.concatenate([xyz, data["intensity"][a:b, None].astype(np.float32) / 255.0], axis=1)


REQUIRED = (
    "version",
    "points_cm",
    "intensity",
    "offsets",
    "poses",
    "boxes",
    "hits",
    "coop_gt",
    "time_s",
    "agent_types",
    "agent_names",
    "vehicle_names",
)


def load_episode(path: str | Path) -> Episode:
    """Loads and checks an episode file; a wrong version or a missing field raises ``ValueError``."""
    data = read_npz(path, "a dataset episode")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise ValueError(f"{path}: not an agcp-mj dataset episode (missing {', '.join(missing)})")
    if int(data["version"]) != DATASET_VERSION:
        raise ValueError(f"{path}: dataset version {int(data['version'])}, this agcp-mj reads {DATASET_VERSION}")
    return Episode(data)
