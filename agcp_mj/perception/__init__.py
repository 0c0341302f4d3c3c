"""Perception: boxes and rotated BEV IoU, NMS, average precision; the detector, messages and fusion live in
the submodules (docs/perception.md)."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.perception.ap": (
            "IOU_THRESHOLDS",
            "APAccumulator",
            "frame_ap",
            "frame_aps",
            "match_frame",
            "voc_ap",
        ),
        "agcp_mj.perception.boxes": (
            "bev_corners",
            "bev_iou",
            "rotated_nms",
        ),
    },
)
