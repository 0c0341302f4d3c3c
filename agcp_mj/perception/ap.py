"""Average precision of vehicle detections with rotated BEV IoU.

Matching, per frame: detections in descending score order each take the unmatched ground-truth box of
highest IoU if that IoU reaches the threshold (a true positive), else they are false positives; a second
detection of a matched box is a false positive. Accumulation: the detections of **all frames are sorted
together by score** (the standard global sort; a per-frame sort concatenated in frame order underestimates
AP, see ../shared/notes/coperception.md), precision and recall are cumulated, and AP is the VOC all-point
interpolated area under the precision-recall curve.

Empty cases (documented, used by the env's per-frame AP): no ground truth and no detection -> AP 1
(nothing to find, nothing wrong); no ground truth but detections -> AP 0; ground truth but no detection
-> AP 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from agcp_mj.perception.boxes import bev_iou

IOU_THRESHOLDS = (0.3, 0.5, 0.7)


def match_frame(
    det_boxes: torch.Tensor,
    det_scores: torch.Tensor,
    gt_boxes: torch.Tensor,
    iou_threshold: float,
    iou: np.ndarray | None = None,
) -> torch.Tensor:
    """True-positive flags [D] of a frame's detections, greedy by descending score, one GT each; ``iou``:
    their BEV IoU [D, G] with the ground truth, if already computed (the greedy loop runs in numpy)."""
    tp = torch.zeros(len(det_boxes), dtype=torch.bool)
    if len(det_boxes) == 0 or len(gt_boxes) == 0:
        return tp
    if iou is None:
        iou = bev_iou(det_boxes.detach().double(), gt_boxes.detach().double()).cpu().numpy()
    free = np.ones(len(gt_boxes), dtype=bool)
    for d in torch.argsort(det_scores.detach().cpu(), descending=True).tolist():
        candidates = np.where(free, iou[d], -1.0)
        best = int(np.argmax(candidates))
        if candidates[best] >= iou_threshold:
            tp[d] = True
            free[best] = False
    return tp


def voc_ap(recall: torch.Tensor, precision: torch.Tensor) -> float:
    """VOC all-point interpolated AP: precision made monotone from the right, summed over recall steps."""
    r = torch.cat([torch.zeros(1, dtype=recall.dtype), recall, torch.ones(1, dtype=recall.dtype)])
    p = torch.cat([torch.zeros(1, dtype=precision.dtype), precision, torch.zeros(1, dtype=precision.dtype)])
    p = torch.flip(torch.cummax(torch.flip(p, [0]), 0).values, [0])
    steps = torch.nonzero(r[1:] != r[:-1]).squeeze(-1)
    return float(torch.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


@dataclass
class APAccumulator:
    """Collects frames and reports AP at several IoU thresholds with the global sort."""

    iou_thresholds: tuple[float, ...] = IOU_THRESHOLDS
    scores: list[torch.Tensor] = field(default_factory=list)
    tps: dict[float, list[torch.Tensor]] = field(default_factory=dict)
    num_gt: int = 0

    def add(
        self, det_boxes: torch.Tensor, det_scores: torch.Tensor, gt_boxes: torch.Tensor, iou: np.ndarray | None = None
    ) -> None:
        """One frame: detections [D, 7] with scores [D], ground truth [G, 7] (same frame); ``iou``: their
        BEV IoU [D, G], if already computed."""
        self.scores.append(det_scores.detach().cpu().double())
        if iou is None and len(det_boxes) > 0 and len(gt_boxes) > 0:  # once for every threshold
            iou = bev_iou(det_boxes.detach().double(), gt_boxes.detach().double()).cpu().numpy()
        for t in self.iou_thresholds:
            self.tps.setdefault(t, []).append(match_frame(det_boxes, det_scores, gt_boxes, t, iou))
        self.num_gt += len(gt_boxes)

    def ap(self) -> dict[float, float]:
        """AP at each threshold over every frame added (empty cases as in the module docstring)."""
        scores = torch.cat(self.scores) if self.scores else torch.zeros(0, dtype=torch.float64)
        out = {}
        for t in self.iou_thresholds:
            if self.num_gt == 0:
                out[t] = 1.0 if len(scores) == 0 else 0.0
                continue
            if len(scores) == 0:
                out[t] = 0.0
                continue
            order = torch.argsort(scores, descending=True, stable=True)
            tp = torch.cat(self.tps[t])[order].double()
            tp_cum, fp_cum = torch.cumsum(tp, 0), torch.cumsum(1 - tp, 0)
            out[t] = voc_ap(tp_cum / self.num_gt, tp_cum / (tp_cum + fp_cum))
        return out


def frame_ap(
    det_boxes: torch.Tensor, det_scores: torch.Tensor, gt_boxes: torch.Tensor, iou_threshold: float = 0.5
) -> float:
    """AP of a single frame (the env's per-step reward term)."""
    acc = APAccumulator(iou_thresholds=(iou_threshold,))
    acc.add(det_boxes, det_scores, gt_boxes)
    return acc.ap()[iou_threshold]


def frame_aps(
    detections: list[tuple[torch.Tensor, torch.Tensor]],
    gt_boxes: torch.Tensor | list[torch.Tensor],
    iou_threshold: float = 0.5,
) -> list[float]:
    """``frame_ap`` of several detection sets ``(boxes [D_i, 7], scores [D_i])`` against the ground truth
    [G, 7] of their frame (the subsets of one slot), or against one ground truth each (a list), with the
    IoUs of all of them in one call."""
    if not detections:
        return []
    gts = [gt_boxes] * len(detections) if isinstance(gt_boxes, torch.Tensor) else list(gt_boxes)
    if len(gts) != len(detections):
        raise ValueError(f"frame_aps: {len(detections)} detection sets but {len(gts)} ground truths")
    pad_d, pad_g = max(len(b) for b, _ in detections), max(len(g) for g in gts)
    dets = torch.zeros(len(detections), pad_d, 7, dtype=torch.float64)
    gt = torch.zeros(len(detections), pad_g, 7, dtype=torch.float64)
    for i, ((b, _), g) in enumerate(zip(detections, gts, strict=True)):
        dets[i, : len(b)] = b.detach().cpu().double()
        gt[i, : len(g)] = g.detach().cpu().double()
    iou = bev_iou(dets, gt).numpy()  # [N, D, G]
    return [
        one_frame_ap(b, s, g, iou[i, : len(b), : len(g)], iou_threshold)
        for i, ((b, s), g) in enumerate(zip(detections, gts, strict=True))
    ]


def one_frame_ap(
    boxes: torch.Tensor, scores: torch.Tensor, gt_boxes: torch.Tensor, iou: np.ndarray | None, iou_threshold: float
) -> float:
    """``APAccumulator`` of one frame given its ``iou`` [D, G] (None: no ground truth): ``match_frame``, then
    the sort and ``voc_ap`` in numpy, without the accumulator's per-call tensor overhead (a trace scores up to
    2^C subsets x delays per slot this way)."""
    num_gt = len(gt_boxes)
    if num_gt == 0 or len(scores) == 0:
        return 1.0 if num_gt == 0 and len(scores) == 0 else 0.0
    scores = scores.detach().cpu()
    tp = match_frame(boxes, scores, gt_boxes, iou_threshold, iou).numpy()
    hits = tp[torch.argsort(scores.double(), descending=True, stable=True).numpy()].astype(np.float64)
    tp_cum, fp_cum = np.cumsum(hits), np.cumsum(1.0 - hits)
    recall = np.concatenate([[0.0], tp_cum / num_gt, [1.0]])
    precision = np.concatenate([[0.0], tp_cum / (tp_cum + fp_cum), [0.0]])
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    steps = np.nonzero(recall[1:] != recall[:-1])[0]
    return float(torch.sum(torch.from_numpy((recall[steps + 1] - recall[steps]) * precision[steps + 1])))  # as voc_ap
