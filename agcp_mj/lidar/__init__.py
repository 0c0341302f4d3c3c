"""Batched LiDAR ray casting with Warp against MuJoCo geometry (CPU and CUDA)."""

from agcp_mj.lidar.caster import (
    BLOCKER_DYNAMIC,
    BLOCKER_NONE,
    BLOCKER_STATIC,
    LidarCaster,
    Scan,
    SegmentHits,
    WorldLidar,
)
from agcp_mj.lidar.patterns import PATTERNS, ScanPattern, get_pattern

__all__ = [
    "BLOCKER_DYNAMIC",
    "BLOCKER_NONE",
    "BLOCKER_STATIC",
    "PATTERNS",
    "LidarCaster",
    "Scan",
    "ScanPattern",
    "SegmentHits",
    "WorldLidar",
    "get_pattern",
]
