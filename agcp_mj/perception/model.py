"""The cooperative detector: per-agent-type pillar encoders, a shared BEV backbone and head, confidence
messages, warping into the ego frame and attention (or max) fusion (paper Sec. II-B).

Frames: every agent encodes its own points in its *level frame* (origin at its LiDAR, x along its heading
projected on the ground, z up), on a grid centred on itself; the ego then warps what partners send into its
own level frame with the partners' SE(2) poses (x, y, yaw) relative to the ego.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from agcp_mj.agents import AGENT_TYPES
from agcp_mj.perception.config import PerceptionCfg
from agcp_mj.perception.detector import BevBackbone, CenterHead, Detections, Neck, decode
from agcp_mj.perception.fusion import AttentionFusion, MaxFusion, sampling_grid, warp_dtype, warp_to_ego
from agcp_mj.perception.message import Message, confidence_map, make_message
from agcp_mj.perception.pillars import PillarEncoder, crop

AGENT_Z_RANGES_M = {t.name: t.z_range_m for t in AGENT_TYPES}
"""Height band of each agent type's encoder in its level frame (``AgentType.z_range_m``): a roof LiDAR at
~1.6 m, a pole at 5-8 m, a UAV at 30-80 m above the road (vehicles are at most ~4 m tall)."""

GROUND_Z_RANGE_M = (-1.0, 5.0)
"""Height band of every encoder when heights are measured from the ground (``PerceptionCfg.heights``):
the road and everything up to a 4 m truck, whatever the agent's own height."""


def to_model_heights(points: torch.Tensor, lidar_z: torch.Tensor, heights: str) -> None:
    """Level-frame points [N, 3+] of an agent whose LiDAR is ``lidar_z`` above the world's z = 0, moved in
    place to the heights the model measures (``PerceptionCfg.heights``): ``ground`` adds ``lidar_z``,
    ``sensor`` keeps them. ``model_heights_to_world`` is the inverse."""
    if heights == "ground":
        points[:, 2] += lidar_z


def model_heights_to_world(z: np.ndarray, ego_lidar_z: float, heights: str) -> np.ndarray:
    """Heights ``z`` of boxes in the ego's model frame (``to_model_heights``) as world z."""
    return z + (ego_lidar_z if heights == "sensor" else 0.0)


def level_frame(points: torch.Tensor, sensor_rotation: torch.Tensor) -> torch.Tensor:
    """Points [N, 3+] from the sensor frame to the agent's level frame (yaw kept, roll and pitch removed)."""
    world = points[:, :3] @ sensor_rotation.T
    yaw = torch.atan2(sensor_rotation[1, 0], sensor_rotation[0, 0])
    # a downward sensor (z axis pointing down) has its yaw from the x axis too: atan2(R10, R00) holds
    c, s = torch.cos(yaw), torch.sin(yaw)
    level = torch.stack([c * world[:, 0] + s * world[:, 1], -s * world[:, 0] + c * world[:, 1], world[:, 2]], 1)
    return torch.cat([level, points[:, 3:]], dim=1)


@dataclass
class AgentFeatures:
    features: torch.Tensor
    """F [N, D, ny, nx] at the pillar resolution."""
    head: torch.Tensor
    """Single-agent head output [N, 9, H, W]."""
    confidence: torch.Tensor
    """C [N, H, W]."""


class CoopDetector(nn.Module):
    """Encode per agent, fuse at the ego, detect."""

    def __init__(self, cfg: PerceptionCfg):
        super().__init__()
        self.cfg = cfg
        bands = AGENT_Z_RANGES_M if cfg.heights == "sensor" else dict.fromkeys(AGENT_Z_RANGES_M, GROUND_Z_RANGE_M)
        self.grids = {t: dataclasses.replace(cfg.grid, z_range_m=z) for t, z in bands.items()}
        self.encoders = nn.ModuleDict({t: PillarEncoder(g, cfg.channels) for t, g in self.grids.items()})
        self.backbone = BevBackbone(cfg.channels, cfg.widths, cfg.depth, cfg.up_channels)
        self.neck = Neck(self.backbone.out_channels, cfg.features)
        self.head = CenterHead(cfg.features)
        self.fusion = AttentionFusion(cfg.features, cfg.heads) if cfg.fusion == "attention" else MaxFusion()

    stride = 1
    """The head's cells per pillar: F and the head are at the pillar resolution."""

    def decode(self, head_out: torch.Tensor) -> list[Detections]:
        """``detector.decode`` of this model's head output [B, 9, H, W]: its grid, stride and yaw encoding."""
        return decode(head_out, self.cfg.grid, self.stride, yaw=self.cfg.yaw)

    def encode(self, points: list[torch.Tensor], types: list[str]) -> AgentFeatures:
        """Per-agent features from level-frame points [N_i, 4] of agents of ``types``."""
        canvases: list[torch.Tensor | None] = [None] * len(points)
        for t in dict.fromkeys(types):  # one pillar-encoder call per agent type
            idx = [i for i, ti in enumerate(types) if ti == t]
            clouds = [points[i][crop(points[i], self.grids[t])] for i in idx]
            batch = torch.cat(
                [torch.full((len(c),), j, dtype=torch.long, device=c.device) for j, c in enumerate(clouds)]
            )
            for i, canvas in zip(idx, self.encoders[t](torch.cat(clouds), batch, len(idx)), strict=True):
                canvases[i] = canvas
        stack = torch.stack(canvases)
        # CPU inference runs the convolutions one agent at a time: oneDNN's batched convolutions on maps that
        # leave the cache are slower than the same work per agent (406-629 vs 365 ms for 8 agents of the
        # shipped model); equal up to float rounding (tested). Eval mode only: training's batch norm needs
        # the whole batch.
        step = 1 if stack.device.type == "cpu" and not self.training else len(stack)
        features = torch.cat([self.neck(self.backbone(stack[i : i + step])) for i in range(0, len(stack), step)])
        head = torch.cat([self.head(features[i : i + step]) for i in range(0, len(features), step)])
        return AgentFeatures(features, head, confidence_map(head[:, :1]))

    def fuse(
        self, ego: torch.Tensor, partners: torch.Tensor, masks: torch.Tensor, poses_in_ego: torch.Tensor
    ) -> torch.Tensor:
        """Head output [1, 9, H, W] for the ego features [1, D, H, W] fused with partners' sparse features
        [K, D, H, W], their masks [K, H, W] and poses [K, 3] (x, y, yaw in the ego's level frame)."""
        if len(partners) == 0:
            stack = ego[:, None]
            present = torch.ones(1, 1, *ego.shape[-2:], dtype=torch.bool, device=ego.device)
        else:
            sample = sampling_grid(poses_in_ego, self.cfg.grid, partners.shape, warp_dtype(partners))
            warped = warp_to_ego(partners, poses_in_ego, self.cfg.grid, sample)
            sent = warp_to_ego(masks[:, None].to(partners.dtype), poses_in_ego, self.cfg.grid, sample)[:, 0] > 0.5
            stack = torch.cat([ego, warped])[None]
            present = torch.cat([torch.ones_like(sent[:1]), sent])[None]
        return self.head(self.fusion(stack, present))

    def fuse_agents(
        self, enc: AgentFeatures, ego: int, partners: list[int], taus: list[float], poses_in_ego: torch.Tensor
    ) -> tuple[torch.Tensor, list[Message]]:
        """Head output [1, 9, H, W] of agent ``ego`` of ``enc`` fused with the messages of agents ``partners``,
        each masked at its threshold of ``taus`` (Eqs. 1-3), given their poses [K, 3] in the ego's level frame;
        and those messages."""
        msgs = [
            make_message(enc.features[s : s + 1], enc.confidence[s : s + 1], t)
            for s, t in zip(partners, taus, strict=True)
        ]
        feats = torch.cat([m.features for m in msgs]) if msgs else enc.features[:0]
        masks = torch.cat([m.mask for m in msgs]) if msgs else enc.confidence[:0].bool()
        return self.fuse(enc.features[ego : ego + 1], feats, masks, poses_in_ego.float()), msgs
