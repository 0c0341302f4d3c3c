"""Batched LiDAR ray casting with Warp against MuJoCo geometry (CPU and CUDA)."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.lidar.caster": (
            "BLOCKER_DYNAMIC",
            "BLOCKER_NONE",
            "BLOCKER_STATIC",
            "LidarCaster",
            "Scan",
            "SegmentHits",
            "WorldLidar",
        ),
        "agcp_mj.lidar.patterns": (
            "PATTERNS",
            "ScanPattern",
            "get_pattern",
        ),
    },
)
