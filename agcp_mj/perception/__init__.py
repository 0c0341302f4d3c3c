"""Perception: boxes and rotated BEV IoU, NMS, average precision (the detector lands with issue 5)."""

from agcp_mj.perception.ap import IOU_THRESHOLDS, APAccumulator, frame_ap, match_frame, voc_ap
from agcp_mj.perception.boxes import bev_corners, bev_iou, rotated_nms

__all__ = [
    "IOU_THRESHOLDS",
    "APAccumulator",
    "bev_corners",
    "bev_iou",
    "frame_ap",
    "match_frame",
    "rotated_nms",
    "voc_ap",
]
