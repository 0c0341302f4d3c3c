"""Subset-fusion benchmark: the AP of all 2^C partner subsets of one live slot (what a trace stores per slot
and operating point), through ``SubsetFuser`` against the anchor, the detector's own fusion and head run on
each subset in turn, on the same slot and in the same process; the APs of the two are compared."""

from __future__ import annotations

import time

import torch

from agcp_mj.bench.config import SubsetBenchCfg
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.live import LiveSource
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.output import machine, print_table, write_json
from agcp_mj.perception.ap import frame_ap
from agcp_mj.perception.runtime import load_detector, resolve_device
from agcp_mj.perception.subsets import PartnerMessages, SubsetFuser, all_subsets, subset_aps
from agcp_mj.plain import to_plain


@torch.no_grad()
def reference_aps(model, msgs: PartnerMessages, include: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """The anchor: ``model.fusion`` and ``model.head`` on each subset's own stack of messages."""
    stack, gt, out = torch.cat([msgs.ego[None], msgs.warped])[None], gt.cpu(), []
    for row in include:
        present = torch.cat([torch.ones_like(msgs.sent[:1]), msgs.sent & row.to(msgs.sent.device)[:, None, None]])
        head = model.head(model.fusion(stack, present[None])).float().cpu()
        det = model.decode(head)[0]
        out.append(frame_ap(det.boxes, det.scores, gt))
    return torch.tensor(out, dtype=torch.float64)


def _timed(fn, device: torch.device):
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    sync()
    t = time.perf_counter()
    result = fn()
    sync()
    return result, time.perf_counter() - t


def run_subset_bench(cfg: SubsetBenchCfg) -> dict:
    torch.set_num_threads(max(1, cfg.threads))
    device = resolve_device(cfg.device)
    detector = load_detector(cfg.model, device)
    model, taus = detector.model, detector.points.select(cfg.mask_ratios)
    source = LiveSource(
        EnvCfg(mask_ratio=cfg.mask_ratios[0]),
        model,
        taus,
        seed=cfg.world_seed,
        world=cfg.world,
        lidar=LidarCfg(device=cfg.lidar_device),
    )
    for _ in range(cfg.slots):
        source.advance(torch.ones(1, dtype=torch.bool))
    slot = source.slots[0]
    include = all_subsets(source.num_candidates).to(source.model_device)
    results, rows = [], []
    for ratio, msgs in zip(source.mask_ratios, slot.messages, strict=True):
        aps, seconds = _timed(lambda m=msgs: subset_aps(SubsetFuser(model, m), include, slot.gt[0], cfg.chunk), device)
        r = {"mask_ratio": ratio, "tau": taus[ratio], "subsets": len(include), "fuser_s": seconds,
             "sent_fraction": float(msgs.sent.float().mean())}  # fmt: skip
        if cfg.anchor:
            ref, r["anchor_s"] = _timed(lambda m=msgs: reference_aps(model, m, include, slot.gt[0]), device)
            r["speedup"] = r["anchor_s"] / seconds
            r["ap_max_abs_diff"] = float((aps - ref).abs().max())
            r["ap_differ"] = int(((aps - ref).abs() > 0).sum())
        results.append(r)
        rows.append({
            "mask ratio": f"{ratio:.2f}", "subsets": len(include), "SubsetFuser": f"{seconds:.2f} s",
            "anchor": f"{r['anchor_s']:.2f} s" if cfg.anchor else "-",
            "speedup": f"{r['speedup']:.1f}x" if cfg.anchor else "-",
            "APs differing": f"{r['ap_differ']} (max {r['ap_max_abs_diff']:.1e})" if cfg.anchor else "-",
        })  # fmt: skip
    print_table(rows, ["mask ratio", "subsets", "SubsetFuser", "anchor", "speedup", "APs differing"])
    payload = {"machine": machine(), "torch": torch.__version__, "device": str(device),
               "config": to_plain(cfg, portable=True), "results": results}  # fmt: skip
    if device.type == "cuda":
        payload["machine"]["gpu"] = torch.cuda.get_device_name()
    write_json(cfg.out, payload)
    return payload
