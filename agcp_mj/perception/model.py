"""The cooperative detector: per-agent-type pillar encoders, a shared BEV backbone and head, confidence
messages, warping into the ego frame and attention (or max) fusion (paper Sec. II-B).

Frames: every agent encodes its own points in its *level frame* (origin at its LiDAR, x along its heading
projected on the ground, z up), on a grid centred on itself; the ego then warps what partners send into its
own level frame with the partners' SE(2) poses (x, y, yaw) relative to the ego.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch
from torch import nn

from agcp_mj.config import BevGridCfg
from agcp_mj.perception.detector import BevBackbone, CenterHead, Neck
from agcp_mj.perception.fusion import AttentionFusion, MaxFusion, warp_to_ego
from agcp_mj.perception.message import Message, confidence_map, make_message
from agcp_mj.perception.pillars import PillarEncoder, crop

AGENT_Z_RANGES_M = {"cav": (-3.0, 1.0), "rsu": (-9.0, 1.0), "uav": (-90.0, -20.0)}
"""Height band of each agent type's encoder in its level frame: a roof LiDAR at ~1.6 m, a pole at 5-8 m, a
UAV at 30-80 m above the road (vehicles are at most ~4 m tall)."""

GROUND_Z_RANGE_M = (-1.0, 5.0)
"""Height band of every encoder when heights are measured from the ground (``PerceptionCfg.heights``):
the road and everything up to a 4 m truck, whatever the agent's own height."""
HEIGHTS = ("sensor", "ground")


@dataclass(frozen=True, kw_only=True)
class PerceptionCfg:
    """Detector architecture (defaults: the paper's grid and D = 64 channels)."""

    grid: BevGridCfg = field(default_factory=BevGridCfg)
    channels: int = 64
    """Pillar feature width."""
    widths: tuple[int, ...] = (64, 128, 256)
    """Backbone stage widths."""
    depth: int = 2
    """Convolutions per backbone stage."""
    up_channels: int = 64
    """Channels of each stage upsampled to stride 2 (concatenated before the neck)."""
    features: int = 64
    """D: channels of the BEV feature map F (pillar resolution) that senders mask and transmit."""
    fusion: str = "attention"
    """``attention`` (Eq. 3) or ``max`` (the NoFusionAT ablation)."""
    heads: int = 4
    """Attention heads."""
    heights: str = "ground"
    """Where point and box heights are measured from: ``ground`` (the ground below the agent, z = 0 of the
    world, so every agent type sees the road at 0 and vehicles in ``GROUND_Z_RANGE_M``; scenes must have their
    road at z = 0, as the shipped one does) or ``sensor`` (the agent's LiDAR: the road lies 1.6 m below a CAV
    and 30-80 m below a UAV, which the UAV's detector cannot learn, docs/perception.md; the shipped
    checkpoints, trained before this setting). Frames are made to match by
    ``agcp_mj.perception.samples.episode_frames``."""

    def __post_init__(self) -> None:
        if self.fusion not in ("attention", "max"):
            raise ValueError(f"PerceptionCfg.fusion: must be 'attention' or 'max', got {self.fusion!r}")
        if min(self.channels, self.up_channels, self.features, self.depth, *self.widths, 1) < 1:
            raise ValueError("PerceptionCfg: channels, up_channels, features, depth and widths must be >= 1")
        if self.heights not in HEIGHTS:
            raise ValueError(f"PerceptionCfg.heights: must be one of {HEIGHTS}, got {self.heights!r}")
        if self.features % self.heads:
            raise ValueError(f"PerceptionCfg.heads: {self.heads} heads do not divide {self.features} features")
        stride = 2 ** len(self.widths)
        if self.grid.nx % stride or self.grid.ny % stride:
            raise ValueError(f"PerceptionCfg.grid: {self.grid.nx} x {self.grid.ny} cells must divide by {stride}")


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
            warped = warp_to_ego(partners, poses_in_ego, self.cfg.grid)
            sent = warp_to_ego(masks[:, None].to(partners.dtype), poses_in_ego, self.cfg.grid)[:, 0] > 0.5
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
