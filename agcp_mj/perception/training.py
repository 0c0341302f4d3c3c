"""Training the cooperative detector (``agcp train-perception``, ``train/perception.py``).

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

import dataclasses
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from agcp_mj.config import check_min, to_jsonable
from agcp_mj.perception.model import CoopDetector, PerceptionCfg
from agcp_mj.perception.samples import Frame, episode_paths, load_frames, relative_poses
from agcp_mj.perception.targets import head_loss, make_targets

CHECKPOINT_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class PerceptionTrainCfg:
    """Detector training (``agcp train-perception``)."""

    data: Path = Path("outputs/dataset")
    """Dataset folder written by ``agcp gen-dataset``."""
    out: Path = Path("outputs/perception")
    """Run folder: config.json, metrics.jsonl, last.pt, model.pt."""
    init: Path | None = None
    """Start from the weights of this checkpoint (e.g. a pretraining run); ignored when resuming."""
    model: PerceptionCfg = field(default_factory=PerceptionCfg)
    device: str = "auto"
    """``cpu``, ``cuda``, ``cuda:N`` or ``auto`` (CUDA when available)."""
    seed: int = 0
    pretrain_steps: int = 2000
    """Single-agent steps."""
    coop_steps: int = 2000
    """Cooperative steps after pretraining."""
    batch_frames: int = 4
    """Frames per step (all agents of each frame are encoded)."""
    lr: float = 2e-3
    weight_decay: float = 1e-2
    grad_clip: float = 10.0
    tau_max: float = 0.5
    """Partners' thresholds are drawn from U(0, tau_max) during cooperative steps."""
    aux_weight: float = 0.5
    """Weight of the single-agent loss during cooperative steps."""
    min_hits: int = 1
    """LiDAR returns a vehicle needs to be a target."""
    amp: bool = True
    """bfloat16 autocast on CUDA (ignored on the CPU)."""
    checkpoint_every: int = 250
    log_every: int = 25
    time_limit_s: float = 0.0
    """Stop (after checkpointing) once this much wall time has passed; 0: no limit."""
    stop_at_step: int = 0
    """Stop (after checkpointing) on reaching this step; 0: run to the end. Run again to resume."""
    progress: bool = True

    def __post_init__(self) -> None:
        check_min(self, ("batch_frames", "checkpoint_every", "log_every", "min_hits"), 1)
        check_min(
            self, ("pretrain_steps", "coop_steps", "time_limit_s", "stop_at_step", "aux_weight", "weight_decay"), 0
        )
        if not 0.0 <= self.tau_max <= 1.0:
            raise ValueError(f"PerceptionTrainCfg.tau_max: must lie in [0, 1], got {self.tau_max}")
        check_min(self, ("lr",), 0, strict=True)

    @property
    def total_steps(self) -> int:
        return self.pretrain_steps + self.coop_steps


def resolve_device(device: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; a CUDA request without CUDA raises."""
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r}: CUDA is not available on this machine")
    return dev


def device_name(device: torch.device) -> str:
    """The GPU's name for a CUDA device, ``cpu`` otherwise (recorded with metrics and evaluations)."""
    return torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu"


def learning_rate(cfg: PerceptionTrainCfg, step: int) -> float:
    """Warm-up then cosine decay within the phase that ``step`` belongs to."""
    start, length = (0, cfg.pretrain_steps) if step < cfg.pretrain_steps else (cfg.pretrain_steps, cfg.coop_steps)
    t = (step - start) / max(length, 1)
    warm = 0.05
    if t < warm:
        return cfg.lr * (0.1 + 0.9 * t / warm)
    return cfg.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * (t - warm) / (1 - warm))))


def pretrain_loss(model: CoopDetector, frames: list[Frame], min_hits: int) -> torch.Tensor:
    """Single-agent loss of every agent of ``frames`` against what it hit."""
    points = [p for f in frames for p in f.points]
    types = [t for f in frames for t in f.types]
    out = model.encode(points, types)
    grid = model.cfg.grid
    targets = make_targets(
        [f.single_targets(s, grid, min_hits) for f in frames for s in range(len(f.types))], grid, model.stride
    )
    return head_loss(out.head.float(), targets)


def coop_loss(
    model: CoopDetector, frames: list[Frame], gen: torch.Generator, tau_max: float, aux_weight: float, min_hits: int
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
    fused_loss = head_loss(torch.cat(fused).float(), make_targets(coop_targets, grid, model.stride))
    aux = head_loss(out.head.float(), make_targets(single_targets, grid, model.stride))
    return fused_loss + aux_weight * aux


def save_checkpoint(path: Path, **state) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save({"version": CHECKPOINT_VERSION, **state}, tmp)
    tmp.replace(path)


def load_model(path: str | Path, device: str | torch.device = "cpu") -> CoopDetector:
    """A detector from a checkpoint (``model.pt``, ``last.pt`` or a shipped ``assets/models`` file)."""
    return model_from_checkpoint(torch.load(path, map_location="cpu", weights_only=False), path, device)


def checkpoint_model_cfg(ckpt: dict) -> PerceptionCfg:
    """The model config of a checkpoint; one written before ``PerceptionCfg.heights`` existed was trained
    with sensor heights."""
    cfg = ckpt["model_cfg"]
    return cfg if "heights" in vars(cfg) else dataclasses.replace(cfg, heights="sensor")


def model_from_checkpoint(ckpt: dict, path: str | Path, device: str | torch.device = "cpu") -> CoopDetector:
    """``load_model`` of a checkpoint already read from ``path``."""
    if ckpt.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"{path}: checkpoint version {ckpt.get('version')}, this agcp-mj reads {CHECKPOINT_VERSION}")
    model = CoopDetector(checkpoint_model_cfg(ckpt))
    model.load_state_dict({k: v.float() for k, v in ckpt["model"].items()})
    return model.to(device).eval()


def export_model(src: str | Path, dst: str | Path, **extra) -> Path:
    """Writes the weights of checkpoint ``src`` in float16 with its config and metrics (the shipped form)."""
    ckpt = torch.load(src, map_location="cpu", weights_only=False)
    small = {k: v.half() if v.is_floating_point() else v for k, v in ckpt["model"].items()}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(
        dst,
        model=small,
        model_cfg=ckpt["model_cfg"],
        train_cfg=ckpt.get("train_cfg"),
        metrics=ckpt.get("metrics"),
        **extra,
    )
    return dst


def train(cfg: PerceptionTrainCfg) -> Path:
    """Trains (or resumes) the run in ``cfg.out``; returns the path of ``model.pt`` (or ``last.pt`` when the
    time limit stopped it early)."""
    t0 = time.monotonic()
    device = resolve_device(cfg.device)
    cfg.out.mkdir(parents=True, exist_ok=True)
    (cfg.out / "config.json").write_text(json.dumps(to_jsonable(asdict(cfg)), indent=2))
    frames = load_frames(episode_paths(cfg.data), device, cfg.model.heights)
    print(f"[train] {cfg.out}: {len(frames)} frames on {device} after {time.monotonic() - t0:.0f} s", flush=True)
    torch.manual_seed(cfg.seed)  # parameter initialization
    model = CoopDetector(cfg.model).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator().manual_seed(cfg.seed)
    step, trained_s = 0, 0.0
    last = cfg.out / "last.pt"
    if last.exists():
        ckpt = torch.load(last, map_location=device, weights_only=False)
        if to_jsonable(asdict(ckpt["train_cfg"].model)) != to_jsonable(asdict(cfg.model)):
            raise ValueError(f"{last}: a run with another model config; use another --out or delete it")
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        gen.set_state(ckpt["generator"])
        step, trained_s = ckpt["step"], ckpt["train_s"]
    elif cfg.init is not None:
        init = torch.load(cfg.init, map_location=device, weights_only=False)
        init_heights = checkpoint_model_cfg(init).heights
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
            model=model.state_dict(),
            optimizer=opt.state_dict(),
            generator=gen.get_state(),
            step=step,
            train_s=trained_s + time.monotonic() - t_start,
            model_cfg=cfg.model,
            train_cfg=cfg,
            metrics=metrics,
        )

    t_start = time.monotonic()
    bar = tqdm(total=cfg.total_steps, initial=step, desc="train", unit="step", disable=not cfg.progress)
    log = (cfg.out / "metrics.jsonl").open("a")
    window: list[float] = []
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
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
            if step < cfg.pretrain_steps:
                loss = pretrain_loss(model, batch, cfg.min_hits)
            else:
                loss = coop_loss(model, batch, gen, cfg.tau_max, cfg.aux_weight, cfg.min_hits)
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
