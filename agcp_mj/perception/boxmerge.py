"""Box-level merging of the partners' messages (``EnvCfg.merge`` ``boxes``).

The partners send what the paper's partners send: their confidence-masked feature maps (Eqs. 1-2, the same
payload). The ego does not fuse them into its own map: it runs the shared detection head on each partner's
sparse map in that partner's own frame, decodes its boxes there (peaks only at cells the partner sent),
moves them into its own frame through the partner's pose as it knows it (``EnvCfg.pose_error_m``) and
merges them with its own single-agent detections: all boxes in score order, rotated BEV NMS at the
decoder's IoU (``detector.decode``), boxes centred outside its grid dropped.

Why it exists: this detector's attention (and max) fusion loses most of the vehicles that only a partner
sees. A warped map keeps what its head regression encodes in the sender's frame (the sub-cell offsets and
the yaw), so where a partner's features win the fused cell, the box is placed and turned as the partner
would, off by the two frames' relative yaw; on held-out urban frames the ego fused with every partner
recovered 15 of 107 vehicles only a crossing CAV hit at IoU 0.5, its partner's own boxes moved into the
ego frame 63 (``docs/experiments``). Merging boxes keeps the partners' detection quality, so that the
partner set, the mask ratio (a message's dropped cells take their boxes with them), the pose error and
the delivery delay all show in the AP.
"""

from __future__ import annotations

import numpy as np
import torch

from agcp_mj.perception.boxes import bev_iou, greedy_nms
from agcp_mj.perception.detector import Detections
from agcp_mj.perception.samples import centres_in_grid

NMS_IOU = 0.1
"""Boxes of the merged set overlapping a higher-scored one by more than this BEV IoU are dropped (the
decoder's ``nms_iou``)."""


def boxes_to_ego(boxes: torch.Tensor, pose_in_ego: torch.Tensor) -> torch.Tensor:
    """Boxes [N, 7] (x, y, z, l, w, h, yaw) of a partner's level frame in the ego's, the partner's frame at
    ``pose_in_ego`` (x, y, yaw) there: an SE(2) move of the centres and a turn of the yaws."""
    c, s = torch.cos(pose_in_ego[2]).to(boxes.dtype), torch.sin(pose_in_ego[2]).to(boxes.dtype)
    out = boxes.clone()
    out[:, 0] = pose_in_ego[0] + c * boxes[:, 0] - s * boxes[:, 1]
    out[:, 1] = pose_in_ego[1] + s * boxes[:, 0] + c * boxes[:, 1]
    out[:, 6] = boxes[:, 6] + pose_in_ego[2]
    return out


@torch.no_grad()
def message_detections(
    model: torch.nn.Module, features: torch.Tensor, mask: torch.Tensor, poses_in_ego: torch.Tensor
) -> list[Detections]:
    """The boxes of partners' messages in the ego frame: ``model.head`` on their sparse maps [K, D, H, W]
    (each in its sender's frame), heatmap peaks only where ``mask`` [K, H, W] sent, decoded, moved through
    ``poses_in_ego`` [K, 3] and cropped to the ego's grid. Float32 boxes on the CPU."""
    if len(features) == 0:
        return []
    head = model.head(features).float()
    head[:, 0] = head[:, 0].masked_fill(~mask.to(head.device), -1e4)  # sigmoid 0: no peak where nothing came
    out = []
    poses = poses_in_ego.detach().cpu().float()
    for det, pose in zip(model.decode(head), poses, strict=True):
        boxes = boxes_to_ego(det.boxes.detach().cpu().float(), pose)
        inside = centres_in_grid(boxes, model.cfg.grid)
        out.append(Detections(boxes[inside], det.scores.detach().cpu().float()[inside]))
    return out


def merge_detections(sets: list[Detections], nms_iou: float = NMS_IOU) -> Detections:
    """One detection set of several (the ego's and its partners' in its frame): every box in descending
    score order (ties: the earlier set first), greedy rotated NMS."""
    boxes = torch.cat([d.boxes for d in sets])
    scores = torch.cat([d.scores for d in sets])
    if len(boxes) == 0:
        return Detections(boxes, scores)
    order = torch.argsort(scores, descending=True, stable=True)
    boxes, scores = boxes[order], scores[order]
    keep = torch.as_tensor(greedy_nms((bev_iou(boxes, boxes) > nms_iou).numpy()), dtype=torch.long)
    return Detections(boxes[keep], scores[keep])


class BoxMerger:
    """The detections of the ego merged with many subsets of the same partners' message boxes (one slot, one
    tau): the box-level counterpart of ``subsets.SubsetFuser``, with the same ``num_partners``, ``senders``
    and ``detections``. A subset's detections depend on its own members only."""

    def __init__(self, model: torch.nn.Module, ego: Detections, partners: list[Detections]):
        self.model, self.ego, self.partners = model, ego, partners
        self.num_partners = len(partners)
        self.senders = sum(1 << i for i, d in enumerate(partners) if len(d.boxes))
        """Code of the partners with a box in the ego's grid: the others change no subset's detections."""

    def detections(self, include: torch.Tensor) -> list[Detections]:
        """Merged detections of the subsets ``include`` [B, K] (bool)."""
        rows = include.cpu().numpy().astype(bool)
        return [merge_detections([self.ego] + [d for d, on in zip(self.partners, row, strict=True) if on])
                for row in np.atleast_2d(rows)]  # fmt: skip


__all__ = ["BoxMerger", "boxes_to_ego", "merge_detections", "message_detections"]
