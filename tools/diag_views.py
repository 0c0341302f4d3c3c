"""Why a view adds little: per agent type, how far its own detections are from the vehicles they match
(position and heading), and per partner, how many of the vehicles only it hit the ego finds by fusing its
features against by moving the partner's own detections into its frame ("late"), split by whether the
partner's frame is turned by 45-135 degrees from the ego's; with ``--turns``, every type's single-agent AP
with every agent's frame turned by each angle (``samples.turn_frames``: the same world seen at another
heading). The experiment behind "Why the RSU and the crossing partners add little" in
docs/experiments/2026-12-18-decision-benchmark.md.

    python tools/diag_views.py --model outputs/pipeline_mixed_cpu/coop_attention/model.pt \
        --data outputs/pipeline_mixed_cpu/dataset_test/urban --every 4 --out diag.json
    python tools/diag_views.py --model assets/models/perception_full_attention.pt \
        --data outputs/pipeline_mixed_cpu/dataset_test/expressway --every 16 --turns 0 45 90 --no-views
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch

from agcp_mj.perception.boxes import bev_iou
from agcp_mj.perception.boxmerge import boxes_to_ego
from agcp_mj.perception.evaluate import fused_detections, single_agent_ap
from agcp_mj.perception.runtime import load_model
from agcp_mj.perception.samples import (
    boxes_in_level_frame,
    episode_paths,
    load_frames,
    relative_poses,
    turn_frames,
    wrap_angle,
)

SCORE = 0.3
"""Detections at or above this score count."""
NEAR_M = 2.0
"""A detection within this distance of a vehicle's centre is its match (for the offsets)."""


def own_errors(dets, gt: torch.Tensor, axis: bool = False) -> torch.Tensor:
    """[M, 3] (dx, dy, dyaw) of the nearest detection to each vehicle of ``gt`` with one within NEAR_M;
    ``axis``: dyaw between the boxes' long axes (within 90 degrees: a model of ``PerceptionCfg.yaw`` ``axis``
    tells no front from back)."""
    b = dets.boxes[dets.scores >= SCORE].float()
    if not len(b) or not len(gt):
        return torch.zeros(0, 3)
    d = torch.cdist(gt[:, :2], b[:, :2])
    near = d.min(1).values < NEAR_M
    m = b[d.argmin(1)][near]
    dyaw = m[:, 6] - gt[near, 6]
    dyaw = wrap_angle(2 * dyaw) / 2 if axis else wrap_angle(dyaw)
    return torch.stack([m[:, 0] - gt[near, 0], m[:, 1] - gt[near, 1], dyaw], 1)


def found(gt: torch.Tensor, boxes: torch.Tensor, iou: float | None) -> int:
    """How many of ``gt`` a box of ``boxes`` matches: BEV IoU >= ``iou``, or (None) a centre within 1.5 m."""
    if not len(gt) or not len(boxes):
        return 0
    hit = (bev_iou(gt, boxes) >= iou) if iou is not None else (torch.cdist(gt[:, :2], boxes[:, :2]) < 1.5)
    return int(hit.any(1).sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", type=Path, required=True)
    ap.add_argument("--data", type=Path, nargs="+", required=True)
    ap.add_argument("--every", type=int, default=1, help="use every n-th frame")
    ap.add_argument("--turns", type=float, nargs="*", default=[], help="angles (degrees) for the turned-view AP")
    ap.add_argument("--no-views", action="store_true", help="only the turned-view AP")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(args.model, torch.device("cpu"))
    grid = model.cfg.grid
    frames = load_frames(episode_paths(tuple(args.data)), torch.device("cpu"), model.cfg.heights)[:: args.every]
    errors: dict[str, list[torch.Tensor]] = {}
    partners: dict[str, dict[str, int]] = {}
    for f in [] if args.no_views else frames:
        with torch.no_grad():
            enc = model.encode(f.points, f.types)
        dets = model.decode(enc.head)
        for s, kind in enumerate(f.types):
            errors.setdefault(kind, []).append(
                own_errors(dets[s], f.single_targets(s, grid).float(), model.cfg.yaw == "axis")
            )
        keep = f.coop_mask(0, list(range(len(f.types))), grid)
        gt = boxes_in_level_frame(f.boxes, f.poses[0])[keep].float()
        rel = relative_poses(f.poses[0], f.poses[1:]).float()
        for s in range(1, len(f.types)):
            only = (f.hits[s][keep] >= 1) & (f.hits[0][keep] < 1)  # the partner hit it, the ego did not
            if not only.any():
                continue
            turned = math.pi / 4 < abs(float(rel[s - 1, 2])) < 3 * math.pi / 4
            row = partners.setdefault(f"{f.types[s]}, {'turned' if turned else 'aligned'}", {})
            late = boxes_to_ego(dets[s].boxes[dets[s].scores >= SCORE].float(), rel[s - 1])
            with torch.no_grad():
                boxes, scores, _ = fused_detections(model, f, enc, [s], 0.0)
            fused = boxes[scores >= SCORE].float()
            for key, value in (("vehicles only it hit", int(only.sum())),
                               ("late, IoU 0.5", found(gt[only], late, 0.5)),
                               ("fused, IoU 0.5", found(gt[only], fused, 0.5)),
                               ("fused, centre within 1.5 m", found(gt[only], fused, None))):  # fmt: skip
                row[key] = row.get(key, 0) + value
    views = {}
    for kind, errs in errors.items():
        e = torch.cat(errs)
        views[kind] = {
            "matched": len(e),
            "median |dx|, |dy| (m)": [round(float(v), 3) for v in e[:, :2].abs().median(0).values] if len(e) else None,
            "median |dyaw| (deg)": round(math.degrees(float(e[:, 2].abs().median())), 1) if len(e) else None,
            "share |dyaw| > 17 deg": round(float((e[:, 2].abs() > 0.3).float().mean()), 3) if len(e) else None,
        }
    turned = {}
    for deg in args.turns:
        seen = [turn_frames(f, torch.full((len(f.types),), math.radians(deg))) for f in frames]
        with torch.no_grad():
            aps = single_agent_ap(model, seen)
        turned[f"{deg:g}"] = {t: {k: round(v, 3) for k, v in r.items()} for t, r in aps.items()}
    result = {"model": str(args.model), "data": [str(d) for d in args.data], "frames": len(frames),
              "own_detections": views, "partner_only_vehicles": partners,
              "single_agent_turned_deg": turned}  # fmt: skip
    print(json.dumps(result, indent=2))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
