"""Recording traces from live mode (``agcp traces record``): per slot, the AP of every one of the 2^C partner
subsets at every operating point of tau and delivery delay (``EnvCfg.delays_s``), the payloads, confidence
features, novelty summaries, geometry and FLOP counts.

Seeded (episode e is the world of seed ``seed + e``), resumable (finished episodes are skipped; each is
written to a temporary file and renamed when complete), with a progress bar. Needs 2^C fusions per slot
and operating point: on the GPU machine (``--device cuda --lidar.device cuda:0``) for the shipped models.
Sets of the same episodes recorded at different operating points merge into one (``agcp traces merge``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from agcp_mj.env.config import TraceGenCfg, TraceMergeCfg, TraceSuiteCfg
from agcp_mj.env.live import LiveSource
from agcp_mj.env.trace import TRACE_VERSION, TraceError, load_trace, merge_traces, save_trace, trace_paths
from agcp_mj.output import write_text_atomic
from agcp_mj.paths import portable_path
from agcp_mj.perception.runtime import (
    checkpoint_points,
    checkpoint_sha256,
    detector_from_checkpoint,
    read_checkpoint,
    resolve_device,
    weights_sha256,
)
from agcp_mj.perception.subsets import all_subsets, make_fuser, subset_aps
from agcp_mj.recording import compile_lidar, record_episodes, recording_meta


def record_episode(source: LiveSource, slots: int, chunk: int) -> dict[str, np.ndarray]:
    """Steps env 0 of a live source for ``slots`` slots and returns its trace arrays (``agcp_mj.env.trace``)."""
    include = all_subsets(source.num_candidates).to(source.model_device)
    rec: dict[str, list] = {
        k: []
        for k in ("pos", "yaw_roll", "speed", "cav_state", "conf_feat", "conf_peak", "novelty", "payload_bits", "ap",
                  "num_gt")
    }  # fmt: skip
    for n in range(slots):
        s = source.slots[0]
        rec["pos"].append(s.pos.numpy().astype(np.float32))
        rec["yaw_roll"].append(s.yaw_roll.numpy())
        rec["speed"].append(s.speed.numpy())
        rec["cav_state"].append(s.cav_state.numpy().astype(np.int8))
        rec["conf_feat"].append(s.conf_feat.numpy())
        rec["conf_peak"].append(s.conf_peak.numpy())
        rec["novelty"].append(s.novelty.numpy())
        rec["payload_bits"].append(np.stack([m.bits.cpu().numpy() for m in s.messages]))
        aps = [subset_aps(make_fuser(source.model, m), include, s.gt, chunk).T.numpy() for m in s.messages]
        rec["ap"].append(np.stack(aps).astype(np.float32))  # [T, D, S]
        rec["num_gt"].append(s.gt.shape[1])
        if n + 1 < slots:
            source.advance(torch.ones(1, dtype=torch.bool))
    params = source.params_of[0]
    flops = source.flops
    return {
        "version": np.array(TRACE_VERSION),
        "merge": np.array(source.cfg.merge),
        "seed": np.array(source.episode_seed[0]),
        "slot_s": np.array(source.cfg.compute.slot_s),
        "agent_names": np.array(source.agent_names),
        "agent_types": source.agent_types.numpy().astype(np.int8),
        "taus": np.array(source.taus, dtype=np.float64),
        "mask_ratios": np.array(source.mask_ratios, dtype=np.float64),
        "delays_s": source.delays_s.numpy(),
        "pose_error": np.array([source.cfg.pose_error_m, source.cfg.pose_error_deg]),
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
    meta = recording_meta(cfg, trace_version=TRACE_VERSION, taus={str(k): v for k, v in taus.items()},
                          model_sha256=weights_sha256(cfg.model))  # fmt: skip
    return record_episodes(cfg, meta, _record, compile_lidar, "trace episodes")


def _record(job: tuple[TraceGenCfg, int, Path]) -> int:
    cfg, seed, path = job
    torch.set_num_threads(max(1, cfg.threads))
    ckpt = read_checkpoint(cfg.model)  # once: the detector and its fingerprint
    detector = detector_from_checkpoint(ckpt, cfg.model, resolve_device(cfg.device))
    model, taus = detector.model, detector.points.select(cfg.mask_ratios)
    source = LiveSource(cfg.env, model, taus, seed=seed, world=cfg.world, lidar=cfg.lidar, chunk=cfg.chunk,
                        delays=True)  # fmt: skip
    data = record_episode(source, cfg.slots, cfg.chunk)
    data.update(fusion=np.array(model.cfg.fusion), model_sha256=np.array(checkpoint_sha256(ckpt)))
    save_trace(path, data)
    return 1


def suite_sets(cfg: TraceSuiteCfg) -> list[TraceGenCfg]:
    """The recordings of ``agcp traces suite``, held-out sets first."""
    from agcp_mj.presets import env_preset, preset_model, world_preset

    sets = []
    for test in (True, False):
        for i, preset in enumerate(cfg.presets):
            episodes = (cfg.test_episodes if test else cfg.train_episodes)[i]
            for fusion in cfg.fusions if episodes else ():
                sets.append(TraceGenCfg(
                    out=cfg.out / f"{preset}_{fusion}{'_test' if test else ''}", episodes=episodes,
                    seed=cfg.test_seed if test else cfg.train_seed, world=world_preset(preset),
                    env=env_preset(preset), model=cfg.models / preset_model(preset, fusion).name, slots=cfg.slots,
                    device=cfg.device, lidar=cfg.lidar, workers=cfg.workers, threads=cfg.threads,
                    progress=cfg.progress,
                ))  # fmt: skip
    return sets


def record_suite(cfg: TraceSuiteCfg) -> list[Path]:
    """Records (or completes) every set of ``suite_sets``; returns the folders."""
    sets = suite_sets(cfg)
    missing = sorted({str(s.model) for s in sets if not s.model.exists()})
    if missing:
        raise FileNotFoundError(f"TraceSuiteCfg.models: no {', '.join(missing)}")
    for s in sets:
        print(f"[suite] {s.out} ({s.episodes} worlds from seed {s.seed}, {s.model.name})", flush=True)
        generate_traces(s)
    return [s.out for s in sets]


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
    meta = {"trace_version": TRACE_VERSION, "merged_from": [portable_path(s) for s in cfg.sets], "metas": metas}
    write_text_atomic(cfg.out / "meta.json", json.dumps(meta, indent=2))
    return out
