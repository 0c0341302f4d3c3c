"""Recording traces from live mode (``agcp gen-traces``): per slot, the AP of every one of the 2^C partner
subsets at every operating point of tau, the payloads, confidence features, geometry and FLOP counts.

Seeded (episode e is the world of seed ``seed + e``), resumable (finished episodes are skipped; each is
written to a temporary file and renamed when complete), with a progress bar. Needs 2^C fusions per slot
and operating point: on the GPU machine (``--device cuda --lidar.device cuda:0``) for the shipped models.
Sets of the same episodes recorded at different operating points merge into one (``agcp merge-traces``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from agcp_mj.checks import check_min
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.live import LiveSource
from agcp_mj.env.trace import TRACE_VERSION, TraceError, load_trace, merge_traces, save_trace, trace_paths
from agcp_mj.jobs import run_jobs
from agcp_mj.lidar import WorldLidar
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.paths import asset_path
from agcp_mj.perception.operating_points import operating_point
from agcp_mj.perception.runtime import checkpoint_points, load_detector, resolve_device, weights_sha256
from agcp_mj.perception.subsets import SubsetFuser, all_subsets, subset_aps
from agcp_mj.plain import to_plain
from agcp_mj.scene import World
from agcp_mj.scene.config import WorldCfg


@dataclass(frozen=True, kw_only=True)
class TraceGenCfg:
    """Trace recording (``agcp gen-traces``)."""

    model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    """Perception checkpoint (its held-out evaluation gives tau for each mask ratio)."""
    out: Path = Path("outputs/traces/attention")
    """Folder of ``episode_XXXXX.npz`` and ``meta.json``."""
    episodes: int = 2
    seed: int = 0
    """World seed of episode 0; episode e uses seed + e."""
    slots: int = 120
    """Slots recorded per episode (>= the env's episode length; replays draw windows from them)."""
    mask_ratios: tuple[float, ...] = (0.0, 0.78, 0.98)
    """Operating points of tau (named by held-out mask ratio)."""
    device: str = "auto"
    """Torch device of the perception model."""
    chunk: int = 16
    """Subsets decoded per batch (bounds memory; the APs do not depend on it)."""
    workers: int = 1
    """Episodes recorded in parallel processes (they share the GPU)."""
    threads: int = 1
    """torch CPU threads per process."""
    world: WorldCfg = field(default_factory=WorldCfg)
    lidar: LidarCfg = field(default_factory=LidarCfg)
    env: EnvCfg = field(default_factory=EnvCfg)
    """Radio and compute ranges of the recorded run's parameters (stored for exact replays)."""
    progress: bool = True

    def __post_init__(self) -> None:
        check_min(self, ("episodes", "slots", "chunk", "workers", "threads"), 1)
        check_min(self, ("seed",), 0)
        if operating_point(self.mask_ratios, self.env.mask_ratio) is None:
            raise ValueError(
                f"TraceGenCfg: the recording env's mask_ratio {self.env.mask_ratio} must be one of mask_ratios "
                f"{self.mask_ratios} (pass --env.mask-ratio with one of them)"
            )


def record_episode(source: LiveSource, slots: int, chunk: int) -> dict[str, np.ndarray]:
    """Steps env 0 of a live source for ``slots`` slots and returns its trace arrays (``agcp_mj.env.trace``)."""
    include = all_subsets(source.num_candidates).to(source.model_device)
    rec: dict[str, list] = {
        k: []
        for k in ("pos", "yaw_roll", "speed", "cav_state", "conf_feat", "conf_peak", "payload_bits", "ap", "num_gt")
    }
    for n in range(slots):
        s = source.slots[0]
        rec["pos"].append(s.pos.numpy().astype(np.float32))
        rec["yaw_roll"].append(s.yaw_roll.numpy())
        rec["speed"].append(s.speed.numpy())
        rec["cav_state"].append(s.cav_state.numpy().astype(np.int8))
        rec["conf_feat"].append(s.conf_feat.numpy())
        rec["conf_peak"].append(s.conf_peak.numpy())
        rec["payload_bits"].append(np.stack([m.bits.cpu().numpy() for m in s.messages]))
        rec["ap"].append(
            np.stack(
                [subset_aps(SubsetFuser(source.model, m), include, s.gt, chunk).numpy() for m in s.messages]
            ).astype(np.float32)
        )
        rec["num_gt"].append(len(s.gt))
        if n + 1 < slots:
            source.advance(torch.ones(1, dtype=torch.bool))
    params = source.params_of[0]
    flops = source.flops
    return {
        "version": np.array(TRACE_VERSION),
        "seed": np.array(source.episode_seed[0]),
        "slot_s": np.array(source.cfg.compute.slot_s),
        "agent_names": np.array(source.agent_names),
        "agent_types": source.agent_types.numpy().astype(np.int8),
        "taus": np.array(source.taus, dtype=np.float64),
        "mask_ratios": np.array(source.mask_ratios, dtype=np.float64),
        **{k: np.stack(v) for k, v in rec.items()},
        "flops_light": flops["light"].numpy(),
        "flops_send": flops["send"].numpy(),
        "fusion_flops": flops["fusion"].numpy(),
        "p_tx_dbm": params["p_tx_dbm"].numpy(),
        "pool_hz": params["pool_hz"].numpy(),
        "tflops": params["tflops"].numpy(),
        "ego_tflops": params["ego_tflops"].numpy(),
    }


def generate_traces(cfg: TraceGenCfg) -> list[Path]:
    """Records (or completes) ``cfg.episodes`` trace episodes under ``cfg.out``; returns their paths."""
    taus = checkpoint_points(cfg.model).select(cfg.mask_ratios)
    cfg.out.mkdir(parents=True, exist_ok=True)
    meta = {
        "trace_version": TRACE_VERSION,
        "config": to_plain(cfg, portable=True),
        "taus": {str(k): v for k, v in taus.items()},
        "model_sha256": weights_sha256(cfg.model),
    }
    (cfg.out / "meta.json").write_text(json.dumps(meta, indent=2))
    paths = [cfg.out / f"episode_{cfg.seed + e:06d}.npz" for e in range(cfg.episodes)]
    todo = [(cfg, p) for p in paths if not p.exists()]
    bar = tqdm(total=len(todo), desc="trace episodes", unit="episode", disable=not cfg.progress)
    if todo and cfg.workers > 1:
        _compile_lidar(cfg)  # into Warp's kernel cache, once, before the workers start
    run_jobs(_record, todo, cfg.workers, bar)
    bar.close()
    return paths


def _compile_lidar(cfg: TraceGenCfg) -> None:
    world = World.build(cfg.world)
    WorldLidar(world, cfg.lidar).scan()


def _record(job: tuple[TraceGenCfg, Path]) -> int:
    cfg, path = job
    torch.set_num_threads(max(1, cfg.threads))
    detector = load_detector(cfg.model, resolve_device(cfg.device))
    model, taus = detector.model, detector.points.select(cfg.mask_ratios)
    seed = int(path.stem.split("_")[1])
    source = LiveSource(cfg.env, model, taus, seed=seed, world=cfg.world, lidar=cfg.lidar, chunk=cfg.chunk)
    data = record_episode(source, cfg.slots, cfg.chunk)
    data.update(fusion=np.array(model.cfg.fusion), model_sha256=np.array(weights_sha256(cfg.model)))
    save_trace(path, data)
    return 1


@dataclass(frozen=True, kw_only=True)
class TraceMergeCfg:
    """Trace sets of the same episodes recorded at different operating points, merged (``agcp merge-traces``)."""

    sets: tuple[Path, ...]
    """Trace folders holding the same episode files (e.g. one recorded at 0.78 and 0.98, one at 0)."""
    out: Path
    """Folder of the merged episodes and ``meta.json`` (the sources' folders and ``meta.json`` files)."""
    conf_atol: float = 1e-3
    """Tolerance of the confidence summaries (sets recorded on two devices round differently)."""

    def __post_init__(self) -> None:
        if len(self.sets) < 2:
            raise ValueError(f"TraceMergeCfg.sets: needs at least two trace folders, got {len(self.sets)}")
        if self.out.resolve() in {s.resolve() for s in self.sets}:
            raise ValueError(f"TraceMergeCfg.out: {self.out} is one of the sets; write the merge elsewhere")


def merge_trace_sets(cfg: TraceMergeCfg) -> list[Path]:
    """Merges every episode of ``cfg.sets`` (each set must hold the same episode files) into ``cfg.out``."""
    names = [[p.name for p in trace_paths(s)] for s in cfg.sets]
    for s, n in zip(cfg.sets[1:], names[1:], strict=True):
        if n != names[0]:
            raise TraceError(f"{s} holds episodes {n}, {cfg.sets[0]} holds {names[0]}: not the same episodes")
    out = []
    for name in names[0]:
        merged = load_trace(cfg.sets[0] / name)
        for s in cfg.sets[1:]:
            try:
                merged = merge_traces(merged, load_trace(s / name), cfg.conf_atol)
            except TraceError as exc:
                raise TraceError(f"{s / name}: {exc}") from exc
        out.append(save_trace(cfg.out / name, merged))
    metas = [json.loads(m.read_text()) if (m := s / "meta.json").exists() else None for s in cfg.sets]
    meta = {"trace_version": TRACE_VERSION, "merged_from": [str(s) for s in cfg.sets], "metas": metas}
    (cfg.out / "meta.json").write_text(json.dumps(meta, indent=2))
    return out
