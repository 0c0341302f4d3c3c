"""Training the cooperative detector (``agcp perception train``, ``train/perception.py``).

Two phases on one step counter:

1. **pretrain** (steps ``[0, pretrain_steps)``): every agent of a batch of frames detects, alone, the
   vehicles it hit (``Frame.single_targets``) in its own level frame.
2. **coop** (the next ``coop_steps``): per frame a random CAV is the ego and a random subset of the other
   agents are its partners (the subset size is uniform in 0..S-1, so ego-only and all-partner frames are
   equally common); each partner masks its features with its own tau ~ U(0, ``tau_max``) (Eq. 1); the fused
   head is trained on the cooperative ground truth of the ego and those partners (the vehicles they hit
   together), plus ``aux_weight`` x the single-agent loss of every agent, which keeps the confidence maps
   that drive the masks meaningful.

Learning rate: linear warm-up over 5 % of each phase, then cosine decay to 1 %. A run writes
``config.json``, appends ``metrics.jsonl`` and saves ``last.pt`` (model, optimizer, step, generator state) every
``checkpoint_every`` steps, at the end and when ``time_limit_s`` runs out; started again on the same ``out`` it
resumes from ``last.pt``. ``model.pt`` (weights, config and final metrics) is written when the run completes.
Reruns on the CPU are bit-identical; on CUDA, cuDNN's kernel choice may differ in the last bits.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import torch
from tqdm import tqdm

from agcp_mj.output import keep_rows, write_text_atomic
from agcp_mj.perception.config import PerceptionTrainCfg
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.runtime import device_name, read_checkpoint, resolve_device, save_checkpoint
from agcp_mj.perception.samples import Frame, episode_paths, load_frames, relative_poses, turn_frames
from agcp_mj.perception.targets import head_loss, make_targets
from agcp_mj.plain import to_plain


def learning_rate(cfg: PerceptionTrainCfg, step: int) -> float:
    """Warm-up then cosine decay within the phase that ``step`` belongs to."""
    start, length = (0, cfg.pretrain_steps) if step < cfg.pretrain_steps else (cfg.pretrain_steps, cfg.coop_steps)
    t = (step - start) / max(length, 1)
    warm = 0.05
    if t < warm:
        return cfg.lr * (0.1 + 0.9 * t / warm)
    return cfg.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * (t - warm) / (1 - warm))))


def single_agent_loss(
    model: CoopDetector, head: torch.Tensor, boxes: list[torch.Tensor], types: list[str], balance_types: bool
) -> torch.Tensor:
    """Loss of the agents' own heads ``head`` [B, 9, H, W] against what each hit (``boxes``, one set per
    agent): one loss over all their targets, or with ``balance_types`` the mean over agent types of each
    type's loss (``PerceptionTrainCfg.balance_types``)."""
    grid, stride, yaw = model.cfg.grid, model.stride, model.cfg.yaw
    if not balance_types:
        return head_loss(head.float(), make_targets(boxes, grid, stride, yaw))
    losses = []
    for kind in sorted(set(types)):
        rows = [i for i, t in enumerate(types) if t == kind]
        losses.append(head_loss(head[rows].float(), make_targets([boxes[i] for i in rows], grid, stride, yaw)))
    return torch.stack(losses).mean()


def pretrain_loss(model: CoopDetector, frames: list[Frame], min_hits: int, balance_types: bool = False) -> torch.Tensor:
    """Single-agent loss of every agent of ``frames`` against what it hit."""
    points = [p for f in frames for p in f.points]
    types = [t for f in frames for t in f.types]
    out = model.encode(points, types)
    grid = model.cfg.grid
    boxes = [f.single_targets(s, grid, min_hits) for f in frames for s in range(len(f.types))]
    return single_agent_loss(model, out.head, boxes, types, balance_types)


def coop_loss(
    model: CoopDetector,
    frames: list[Frame],
    gen: torch.Generator,
    tau_max: float,
    aux_weight: float,
    min_hits: int,
    balance_types: bool = False,
) -> torch.Tensor:
    """Fused loss for a random ego and partner subset per frame (module docstring), plus the auxiliary
    single-agent loss."""
    grid = model.cfg.grid
    points, types, fused, single_targets, coop_targets = [], [], [], [], []
    plans = []
    for f in frames:
        cavs = [s for s, t in enumerate(f.types) if t == "cav"]
        ego = cavs[int(torch.randint(len(cavs), (1,), generator=gen))]
        others = [s for s in range(len(f.types)) if s != ego]
        k = int(torch.randint(len(others) + 1, (1,), generator=gen))
        partners = [others[i] for i in torch.randperm(len(others), generator=gen)[:k].tolist()]
        taus = (torch.rand(k, generator=gen) * tau_max).tolist()
        agents = [ego, *partners]
        plans.append((len(points), agents, taus))
        points += [f.points[s] for s in agents]
        types += [f.types[s] for s in agents]
        single_targets += [f.single_targets(s, grid, min_hits) for s in agents]
        coop_targets.append(f.coop_targets(ego, agents, grid, min_hits))
    out = model.encode(points, types)
    for (first, agents, taus), f in zip(plans, frames, strict=True):
        poses = relative_poses(f.poses[agents[0]], f.poses[agents[1:]])
        partners = list(range(first + 1, first + len(agents)))
        fused.append(model.fuse_agents(out, first, partners, taus, poses)[0])
    fused_loss = head_loss(torch.cat(fused).float(), make_targets(coop_targets, grid, model.stride, model.cfg.yaw))
    aux = single_agent_loss(model, out.head, single_targets, types, balance_types)
    return fused_loss + aux_weight * aux


def train(cfg: PerceptionTrainCfg) -> Path:
    """Trains (or resumes) the run in ``cfg.out``; returns the path of ``model.pt`` (or ``last.pt`` when the
    time limit stopped it early)."""
    t0 = time.monotonic()
    device = resolve_device(cfg.device)
    cfg.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(cfg.out / "config.json", json.dumps(to_plain(cfg), indent=2))
    frames = load_frames(episode_paths(cfg.data), device, cfg.model.heights)
    print(f"[train] {cfg.out}: {len(frames)} frames on {device} after {time.monotonic() - t0:.0f} s", flush=True)
    torch.manual_seed(cfg.seed)  # parameter initialization
    model = CoopDetector(cfg.model).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator().manual_seed(cfg.seed)
    step, trained_s, window = 0, 0.0, []
    last = cfg.out / "last.pt"
    if last.exists():
        ckpt = read_checkpoint(last)
        if to_plain(ckpt["model_cfg"]) != to_plain(cfg.model):
            raise ValueError(f"{last}: a run with another model config; use another --out or delete it")
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        gen.set_state(ckpt["generator"])
        step, trained_s = ckpt["step"], ckpt["train_s"]
        window = [float(x) for x in ckpt.get("log_window", [])]  # losses since the last metrics row
    # the rows of the checkpoint's steps; a start from scratch drops those of a run stopped before its first
    keep_rows(cfg.out / "metrics.jsonl", lambda row: row.get("step", 0) <= step)
    if not last.exists() and cfg.init is not None:
        init = read_checkpoint(cfg.init)
        init_heights = init["model_cfg"].heights
        if init_heights != cfg.model.heights:
            raise ValueError(f"{cfg.init}: trained with {init_heights} heights, this run has {cfg.model.heights}")
        missing, unexpected = model.load_state_dict(
            {k: v.float() for k, v in init["model"].items() if not k.startswith("fusion.")}, strict=False
        )
        if unexpected or any(not k.startswith("fusion.") for k in missing):
            raise ValueError(f"{cfg.init}: weights do not fit this model config")
    use_amp = cfg.amp and device.type == "cuda"

    def checkpoint(metrics: dict | None = None) -> None:
        save_checkpoint(
            last,
            backup=True,
            model=model.state_dict(),
            optimizer=opt.state_dict(),
            generator=gen.get_state(),
            step=step,
            train_s=trained_s + time.monotonic() - t_start,
            model_cfg=cfg.model,
            train_cfg=cfg,
            metrics=metrics,
            log_window=list(window),
        )

    t_start = time.monotonic()
    bar = tqdm(total=cfg.total_steps, initial=step, desc="train", unit="step", disable=not cfg.progress)
    log = (cfg.out / "metrics.jsonl").open("a")
    model.train()
    while step < cfg.total_steps:
        timed_out = cfg.time_limit_s and time.monotonic() - t0 > cfg.time_limit_s
        if timed_out or (cfg.stop_at_step and step == cfg.stop_at_step):
            checkpoint()
            bar.close()
            log.close()
            why = "time limit" if timed_out else "stop_at_step"
            print(f"{why}: stopped at step {step} of {cfg.total_steps}; run again to resume")
            return last
        for group in opt.param_groups:
            group["lr"] = learning_rate(cfg, step)
        batch = [frames[i] for i in torch.randint(len(frames), (cfg.batch_frames,), generator=gen).tolist()]
        if cfg.turn_deg:  # no draw when off: the runs without it keep their random sequence
            batch = [turn_frames(f, math.radians(cfg.turn_deg) * (2 * torch.rand(len(f.types), generator=gen) - 1))
                     for f in batch]  # fmt: skip
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
            if step < cfg.pretrain_steps:
                loss = pretrain_loss(model, batch, cfg.min_hits, cfg.balance_types)
            else:
                loss = coop_loss(model, batch, gen, cfg.tau_max, cfg.aux_weight, cfg.min_hits, cfg.balance_types)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        step += 1
        bar.update(1)
        window.append(float(loss.detach()))
        if step % cfg.log_every == 0 or step == cfg.total_steps:
            phase = "pretrain" if step <= cfg.pretrain_steps else "coop"
            record = {
                "step": step,
                "phase": phase,
                "loss": sum(window) / len(window),
                "lr": learning_rate(cfg, step - 1),
                "elapsed_s": round(time.monotonic() - t0, 2),
            }
            log.write(json.dumps(record) + "\n")
            log.flush()
            bar.set_postfix(loss=f"{record['loss']:.3f}", phase=phase)
            window = []
        if step % cfg.checkpoint_every == 0:
            checkpoint()
    bar.close()
    log.close()
    metrics = {
        "steps": step,
        "frames": len(frames),
        "device": device_name(device),
        "train_s": trained_s + time.monotonic() - t_start,
    }
    checkpoint(metrics)
    final = cfg.out / "model.pt"
    save_checkpoint(final, model=model.state_dict(), model_cfg=cfg.model, train_cfg=cfg, metrics=metrics)
    return final
