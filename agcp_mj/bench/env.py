"""Decision-env benchmark: trace-mode slot-steps/s of the batched replay at several env counts, and live-mode
slots/s of one or more worlds (physics, every agent's LiDAR, perception, radio and compute every slot).

A slot-step is one env advancing one 200 ms slot. Timed work per decision: ``AgcpVecEnv.step`` with random
intervals and partner masks (auto-resets included). The trace set is ``traces`` (a folder of trace
episodes) or, without one, synthetic traces of the default layout (7 candidates, 3 operating points, 120
slots; ``agcp_mj.env.trace.synthetic_trace``): replay cost does not depend on the recorded values.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import torch

from agcp_mj.bench.config import EnvBenchCfg
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.trace import load_trace_set, save_trace, synthetic_trace
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.output import machine, print_table, write_json
from agcp_mj.paths import portable_path


def _trace_rate(cfg: EnvBenchCfg, traces, num_envs: int) -> dict:
    env = AgcpVecEnv.from_traces(traces, cfg.env, num_envs=num_envs, seed=cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    C, K = env.num_candidates, len(cfg.env.intervals)

    def actions() -> torch.Tensor:
        a = torch.zeros(num_envs, 1 + C)
        a[:, 0] = torch.randint(K, (num_envs,), generator=gen).float()
        a[:, 1:] = (torch.rand(num_envs, C, generator=gen) < 0.5).float()
        return a.to(env.device)

    sync = torch.cuda.synchronize if env.device.type == "cuda" else (lambda: None)
    for _ in range(3):
        env.step(actions())
    sync()
    slots = 0
    t0 = time.perf_counter()
    for _ in range(cfg.decisions):
        _, _, _, extras = env.step(actions())
        slots += int(extras["slots"].sum())
    sync()
    seconds = time.perf_counter() - t0
    return {"envs": num_envs, "seconds": seconds, "slot_steps": slots, "slot_steps_per_s": slots / seconds,
            "decisions_per_s": cfg.decisions * num_envs / seconds}  # fmt: skip


def _live_rate(cfg: EnvBenchCfg, num_envs: int, workers: int) -> dict:
    from agcp_mj.env.core import DecisionCore
    from agcp_mj.env.live_parallel import live_source
    from agcp_mj.env.policies import FixedRulePolicy

    env_cfg = EnvCfg(**{**cfg.env.__dict__, "ap_bounds": "anchors"})
    device = "cuda" if cfg.device.startswith("cuda") else "cpu"
    lidar = LidarCfg(device="cuda:0" if device == "cuda" else "cpu")
    source = live_source(env_cfg, cfg.live_model, num_envs=num_envs, seed=cfg.seed, world=cfg.world, lidar=lidar,
                         chunk=cfg.live_chunk, workers=workers, device=device, threads=max(cfg.threads, 1))  # fmt: skip
    core = DecisionCore(env_cfg, source)
    policy = FixedRulePolicy("full-coop", env_cfg, source.num_candidates)
    core.step(*policy(core.observe()))
    t0 = time.perf_counter()
    for _ in range(cfg.live_slots):
        core.step(*policy(core.observe()))
    seconds = time.perf_counter() - t0
    rate = cfg.live_slots * num_envs / seconds
    out = {"envs": num_envs, "workers": workers, "slots": cfg.live_slots, "seconds": seconds, "slots_per_s": rate,
           "real_time_factor": rate * env_cfg.compute.slot_s, "model": portable_path(cfg.live_model)}  # fmt: skip
    if cfg.live_profile:
        source.profile(True)
        t0 = time.perf_counter()
        for _ in range(cfg.live_slots):
            core.step(*policy(core.observe()))
        wall = time.perf_counter() - t0
        per = 1e3 / (cfg.live_slots * num_envs)
        stages = {k: v * per for k, v in source.stage_seconds().items()}
        out["profile"] = {"wall_ms_per_slot": 1e3 * wall / cfg.live_slots, "stage_ms_per_world_slot": stages}
        if cfg.live_ops and not workers:
            source.profile(True)
            with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
                for _ in range(3):
                    core.step(*policy(core.observe()))
            ops = stage_op_calls(prof.events())
            out["profile"]["ops_per_world_slot"] = {k: v / (3 * num_envs) for k, v in ops.items()}
        source.profile(False)
    if workers:
        source.close()
    return out


def stage_op_calls(events) -> dict[str, int]:
    """Top-level torch operator calls (``aten::`` events not inside another) in each live stage's range
    (``StageTimer``) of a ``torch.profiler`` event list; the others under ``outside the stages``."""
    from agcp_mj.env.live import STAGE_PREFIX

    counts: dict[str, int] = {}
    for e in events:
        if not e.name.startswith("aten::"):
            continue
        up = e.cpu_parent
        while up is not None and not up.name.startswith(("aten::", STAGE_PREFIX)):
            up = up.cpu_parent
        if up is not None and up.name.startswith("aten::"):
            continue  # called by another operator
        key = up.name[len(STAGE_PREFIX) :] if up is not None else "outside the stages"
        counts[key] = counts.get(key, 0) + 1
    return counts


def _print_profile(run: dict) -> None:
    prof = run["profile"]
    stages = prof["stage_ms_per_world_slot"]
    where = f"{run['workers']} processes" if run["workers"] else "one process"
    print(f"\nlive stages, {run['envs']} worlds in {where}: {prof['wall_ms_per_slot']:.1f} ms wall per slot (profiled)")
    ops = prof.get("ops_per_world_slot", {})
    cols = ["stage", "ms per world-slot"] + (["torch calls per world-slot"] if ops else [])
    rows = [{"stage": k, "ms per world-slot": f"{v:.2f}", "torch calls per world-slot": f"{ops.get(k, 0):,.0f}"}
            for k, v in sorted(stages.items(), key=lambda kv: -kv[1])]  # fmt: skip
    if ops:
        rows.append({"stage": "outside the stages", "ms per world-slot": "",
                     "torch calls per world-slot": f"{ops.get('outside the stages', 0):,.0f}"})  # fmt: skip
    rows.append({"stage": "sum of stages", "ms per world-slot": f"{sum(stages.values()):.2f}",
                 "torch calls per world-slot": f"{sum(v for k, v in ops.items() if k in stages):,.0f}"})  # fmt: skip
    if ops:
        rows.append({"stage": "all (stages and outside)", "ms per world-slot": "",
                     "torch calls per world-slot": f"{sum(ops.values()):,.0f}"})  # fmt: skip
    print_table(rows, cols)


def run_env_bench(cfg: EnvBenchCfg) -> dict:
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    with tempfile.TemporaryDirectory() as tmp:
        folder = cfg.traces
        if folder is None:
            folder = Path(tmp)
            for s in range(4):
                save_trace(folder / f"episode_{s:06d}.npz", synthetic_trace(s, slots=120, candidates=7, taus=3))
        traces = load_trace_set(folder, cfg.device)
    runs = [_trace_rate(cfg, traces, n) for n in cfg.envs]
    live = [_live_rate(cfg, n, w) for n in cfg.live_envs for w in cfg.live_workers] if cfg.live_slots > 0 else []
    rows = [
        {"mode": f"trace [{cfg.device}]", "envs": r["envs"], "slot-steps/s": f"{r['slot_steps_per_s']:,.0f}",
         "decisions/s": f"{r['decisions_per_s']:,.0f}"}
        for r in runs
    ]  # fmt: skip
    for r in live:
        workers = f", {r['workers']} processes" if r["workers"] else ""
        rate = f"{r['slots_per_s']:.2f}"
        rows.append({"mode": f"live [{cfg.device}{workers}]", "envs": r["envs"], "slot-steps/s": rate,
                     "decisions/s": rate})  # fmt: skip
    source = str(cfg.traces) if cfg.traces else "synthetic traces (7 candidates, 3 taus, 120 slots)"
    print(f"decision env, {source}; torch threads {torch.get_num_threads()}")
    print_table(rows, ["mode", "envs", "slot-steps/s", "decisions/s"])
    for r in live:
        if "profile" in r:
            _print_profile(r)
    payload = {
        "benchmark": "env",
        "machine": machine(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "config": {"device": cfg.device, "envs": list(cfg.envs), "decisions": cfg.decisions, "traces": source},
        "trace": runs,
        "live": live,
    }
    if cfg.device.startswith("cuda"):
        payload["machine"]["gpu"] = torch.cuda.get_device_name()
    write_json(cfg.out, payload)
    return payload
