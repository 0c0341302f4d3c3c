"""Held-out evaluation of a trained detector (``agcp perception eval``): AP by partner set, mask ratio,
payload and AP against the threshold tau, and encode / fuse time.

Every AP by partner set and tau is given twice: with the partners' messages fused into the ego's map (the
detector's fusion, ``partner_sets``) and merged at box level (``agcp_mj.perception.boxmerge``,
``partner_sets_boxes``; the ``ap@..._boxes`` columns of the sweep): the two ways ``EnvCfg.merge`` offers.

Per test frame the dataset's ego (agent 0) is the ego; the ground truth is its cooperative ground truth
(vehicles other than itself centred in its grid that any agent of the frame hit, ``Frame.coop_targets`` over
all agents), the same for every partner set, so that AP shows what each set recovers. AP uses the global
sort over all frames (``APAccumulator``).

The tau values that give a wanted mask ratio are read off the partners' confidence values (mask ratio(tau)
= share of cells with C <= tau; a strided sample of about ``CONF_SAMPLES`` cells per partner map) in a first
pass, then evaluated in a second. Cells of equal confidence (empty areas far from any return all get the
same head output) make some ratios unreachable; the nearest reachable one is taken.
"""

from __future__ import annotations

import json
import time

import torch
from tqdm import tqdm

from agcp_mj.output import write_text_atomic
from agcp_mj.perception.ap import APAccumulator
from agcp_mj.perception.boxmerge import merge_detections, message_detections
from agcp_mj.perception.config import BevGridCfg, PerceptionEvalCfg
from agcp_mj.perception.message import make_message
from agcp_mj.perception.model import AgentFeatures, CoopDetector
from agcp_mj.perception.runtime import device_name, load_model, resolve_device
from agcp_mj.perception.samples import Frame, episode_paths, load_frames, relative_poses
from agcp_mj.perception.subsets import ego_detections
from agcp_mj.plain import to_plain

PARTNER_SETS: dict[str, tuple[str, ...]] = {
    "ego only": (),
    "+CAVs": ("cav",),
    "+RSU": ("rsu",),
    "+UAVs": ("uav",),
    "all partners": ("cav", "rsu", "uav"),
}
"""Report rows: the agent types whose agents join the ego."""

CONF_SAMPLES = 20_000


def tau_for_mask_ratio(confidence: torch.Tensor, ratio: float) -> float:
    """The threshold whose mask ratio (share of ``confidence`` values <= tau) is nearest to ``ratio``
    (ties between equal values decide which ratios are reachable); 0 for ``ratio`` <= 0."""
    if ratio <= 0:
        return 0.0
    v = torch.sort(confidence.flatten().double()).values
    n = len(v)
    k = min(max(round(ratio * n), 1), n)
    at = v[k - 1]
    above = float((v <= at).sum()) / n  # ratio with tau = at
    below = float((v < at).sum()) / n  # ratio with tau just under at
    if abs(below - ratio) < abs(above - ratio) and below > 0:
        return float(v[(v < at).sum() - 1])  # the largest value under ``at``
    return float(at)


def footprint_fraction(boxes: torch.Tensor, grid: BevGridCfg) -> float:
    """Share of the BEV grid's area that the footprints (l x w) of ``boxes`` [G, 7] cover: how much of a
    partner's map the vehicles need, against which a mask ratio is measured (vehicles do not overlap)."""
    area = (grid.x_range_m[1] - grid.x_range_m[0]) * (grid.y_range_m[1] - grid.y_range_m[0])
    return float((boxes[:, 3] * boxes[:, 4]).sum()) / area


def partners_of(frame: Frame, types: tuple[str, ...], ego: int = 0) -> list[int]:
    """Agents other than ``ego`` whose type is in ``types``."""
    return [s for s, t in enumerate(frame.types) if s != ego and t in types]


def fused_detections(
    model: CoopDetector, frame: Frame, enc: AgentFeatures, partners: list[int], tau: float, ego: int = 0
) -> tuple[torch.Tensor, torch.Tensor, list]:
    """Head output of the ego fused with ``partners`` masked at ``tau``, and the partners' messages."""
    poses = relative_poses(frame.poses[ego], frame.poses[partners])
    head, msgs = model.fuse_agents(enc, ego, partners, [tau] * len(partners), poses)
    det = model.decode(head)[0]
    return det.boxes, det.scores, msgs


def merged_detections(
    model: CoopDetector, frame: Frame, enc: AgentFeatures, partners: list[int], tau: float, ego: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    """The ego's own detections merged with the boxes of ``partners``' messages masked at ``tau`` (box-level
    merging, ``agcp_mj.perception.boxmerge``): boxes [K, 7] and scores [K] on the CPU (score them against a
    ground truth there)."""
    sets = ego_detections(model, enc, [ego])
    if partners:
        msg = make_message(enc.features[partners], enc.confidence[partners], tau)
        poses = relative_poses(frame.poses[ego], frame.poses[partners])
        sets += message_detections(model, msg.features, msg.mask, poses, enc.head[partners])
    det = merge_detections(sets)
    return det.boxes, det.scores


def single_agent_ap(model: CoopDetector, frames: list[Frame], min_hits: int = 1, progress: bool = False) -> dict:
    """AP of every agent type's own detections (no fusion) against the vehicles that agent hit, by type."""
    acc: dict[str, APAccumulator] = {}
    counts: dict[str, int] = {}
    for f in tqdm(frames, desc="single-agent AP", disable=not progress):
        enc = model.encode(f.points, f.types)
        for s, (t, det) in enumerate(zip(f.types, model.decode(enc.head), strict=True)):
            gt = f.single_targets(s, model.cfg.grid, min_hits).float()
            acc.setdefault(t, APAccumulator()).add(det.boxes, det.scores, gt)
            counts[t] = counts.get(t, 0) + len(gt)
    return {t: {"gt": counts[t], **{f"ap@{k}": v for k, v in a.ap().items()}} for t, a in acc.items()}


def _time_ms(fn, repeats: int, device: torch.device) -> float:
    fn()  # warm-up
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return (time.perf_counter() - t) / repeats * 1e3


def timing(model: CoopDetector, frame: Frame, repeats: int, device: torch.device) -> dict[str, float]:
    """Milliseconds to encode one agent of each type, and to fuse and decode at the ego with all partners."""
    out = {}
    for t in dict.fromkeys(frame.types):
        s = frame.types.index(t)
        out[f"encode_{t}_ms"] = _time_ms(lambda s=s, t=t: model.encode([frame.points[s]], [t]), repeats, device)
    n = len(frame.types)
    out[f"encode_all_{n}_agents_ms"] = _time_ms(lambda: model.encode(frame.points, frame.types), repeats, device)
    enc = model.encode(frame.points, frame.types)
    partners = partners_of(frame, PARTNER_SETS["all partners"])
    out["fuse_decode_ms"] = _time_ms(lambda: fused_detections(model, frame, enc, partners, 0.0), repeats, device)
    out["fuse_partners"] = len(partners)
    return out


@torch.no_grad()
def evaluate(cfg: PerceptionEvalCfg) -> dict:
    """Runs the evaluation; returns (and optionally writes) the results."""
    device = resolve_device(cfg.device)
    model = load_model(cfg.model, device)
    frames = load_frames(episode_paths(cfg.data), device, model.cfg.heights)
    if cfg.max_frames:
        frames = frames[: cfg.max_frames]
    result = {"model": str(cfg.model), "device": device_name(device)}
    if cfg.timing_only:
        result["timing"] = timing(model, frames[0], cfg.timing_repeats, device)
    elif cfg.single_agent:
        result |= {"frames": len(frames), "single_agent": single_agent_ap(model, frames, cfg.min_hits, cfg.progress)}
    else:
        data = [str(d) for d in cfg.data]
        result |= {"data": data, "frames": len(frames), **_cooperative_results(model, frames, cfg, device)}
    if cfg.out is not None:
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(cfg.out, json.dumps(result, indent=2))
    return result


def _cooperative_results(
    model: CoopDetector, frames: list[Frame], cfg: PerceptionEvalCfg, device: torch.device
) -> dict:
    grid = model.cfg.grid
    sets = {name: APAccumulator() for name in PARTNER_SETS}
    boxed = {name: APAccumulator() for name in PARTNER_SETS}
    samples = []
    gts = [f.coop_targets(0, list(range(len(f.types))), grid, cfg.min_hits).float() for f in frames]
    for f, gt in tqdm(list(zip(frames, gts, strict=True)), desc="eval pass 1", disable=not cfg.progress):
        enc = model.encode(f.points, f.types)
        for name, types in PARTNER_SETS.items():
            boxes, scores, _ = fused_detections(model, f, enc, partners_of(f, types), cfg.tau)
            sets[name].add(boxes, scores, gt)
            boxed[name].add(*merged_detections(model, f, enc, partners_of(f, types), cfg.tau), gt.cpu())
        conf = enc.confidence[1:].float().flatten(1)
        samples.append(conf[:, :: max(1, conf.shape[1] // CONF_SAMPLES)].flatten().cpu())
    values = torch.cat(samples)
    tau_for = {r: tau_for_mask_ratio(values, r) for r in cfg.mask_ratio_targets}
    taus = sorted(set(cfg.taus) | set(tau_for.values()))
    sweep = {t: {"ap": APAccumulator(), "boxes": APAccumulator(), "ratio": [], "bits": []} for t in taus}
    for f, gt in tqdm(list(zip(frames, gts, strict=True)), desc="eval pass 2", disable=not cfg.progress):
        enc = model.encode(f.points, f.types)
        partners = partners_of(f, PARTNER_SETS["all partners"])
        for t in taus:
            boxes, scores, msgs = fused_detections(model, f, enc, partners, t)
            sweep[t]["ap"].add(boxes, scores, gt)
            sweep[t]["boxes"].add(*merged_detections(model, f, enc, partners, t), gt.cpu())
            sweep[t]["ratio"] += [float(m.mask_ratio[0]) for m in msgs]
            sweep[t]["bits"] += [float(m.bits[0]) for m in msgs]
    return {
        "gt_per_frame": sum(len(g) for g in gts) / max(len(gts), 1),
        "gt_footprint_fraction": sum(footprint_fraction(g, grid) for g in gts) / max(len(gts), 1),
        "config": to_plain(cfg, portable=True),
        "partner_sets": {name: {f"ap@{k}": v for k, v in acc.ap().items()} for name, acc in sets.items()},
        "partner_sets_boxes": {name: {f"ap@{k}": v for k, v in acc.ap().items()} for name, acc in boxed.items()},
        "tau_for_mask_ratio": {str(r): t for r, t in tau_for.items()},
        "tau_sweep": [
            {
                "tau": t,
                "mask_ratio": sum(s["ratio"]) / max(len(s["ratio"]), 1),
                "payload_bits": sum(s["bits"]) / max(len(s["bits"]), 1),
                **{f"ap@{k}": v for k, v in s["ap"].ap().items()},
                **{f"ap@{k}_boxes": v for k, v in s["boxes"].ap().items()},
            }
            for t, s in sweep.items()
        ],
        "timing": timing(model, frames[0], cfg.timing_repeats, device),
    }


def report_table(result: dict) -> str:
    """Markdown tables of an ``evaluate`` result."""
    if "single_agent" in result:
        rows = [
            f"| {t} | {r['gt']} | {r['ap@0.3']:.3f} | {r['ap@0.5']:.3f} | {r['ap@0.7']:.3f} |"
            for t, r in result["single_agent"].items()
        ]
        return "\n".join(["| agent type | GT | AP@0.3 | AP@0.5 | AP@0.7 |", "|---|---|---|---|---|", *rows])
    timing_lines = ["| timing | ms |", "|---|---|"]
    timing_lines += [f"| {k} | {v:.2f} |" for k, v in result["timing"].items() if k.endswith("_ms")]
    if "partner_sets" not in result:
        return "\n".join(timing_lines)
    lines = []
    if "gt_footprint_fraction" in result:  # evaluations written before it lack it
        lines += [
            f"{result['frames']} frames, {result['gt_per_frame']:.1f} ground-truth vehicles per frame covering "
            f"{result['gt_footprint_fraction'] * 100:.2f} % of the grid",
            "",
        ]
    boxed = result.get("partner_sets_boxes")  # evaluations written before box merging lack it
    head = " boxes AP@0.3 | boxes AP@0.5 | boxes AP@0.7 |" if boxed else ""
    lines += ["| partners | AP@0.3 | AP@0.5 | AP@0.7 |" + head, "|---|---|---|---|" + ("---|---|---|" if boxed else "")]
    for name, ap in result["partner_sets"].items():
        row = f"| {name} | {ap['ap@0.3']:.3f} | {ap['ap@0.5']:.3f} | {ap['ap@0.7']:.3f} |"
        if boxed:
            b = boxed[name]
            row += f" {b['ap@0.3']:.3f} | {b['ap@0.5']:.3f} | {b['ap@0.7']:.3f} |"
        lines.append(row)
    head = " boxes AP@0.5 |" if boxed else ""
    lines += ["", "| tau | mask ratio | payload (Mbit / partner) | AP@0.5 | AP@0.7 |" + head,
              "|---|---|---|---|---|" + ("---|" if boxed else "")]  # fmt: skip
    for row in result["tau_sweep"]:
        lines.append(
            f"| {row['tau']:.4g} | {row['mask_ratio'] * 100:.1f} % | {row['payload_bits'] / 1e6:.2f} | "
            f"{row['ap@0.5']:.3f} | {row['ap@0.7']:.3f} |" + (f" {row['ap@0.5_boxes']:.3f} |" if boxed else "")
        )
    return "\n".join([*lines, "", *timing_lines])


__all__ = ["PARTNER_SETS", "PerceptionEvalCfg", "evaluate", "report_table"]
