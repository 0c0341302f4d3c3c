"""``agcp rl train``: HPPO-AT on traces (trace mode, CPU by default) or on live worlds (``--mode live``: physics,
LiDAR and perception every slot), with a progress bar, tensorboard logs, ``metrics.jsonl``, checkpoints and
resume.

Run folder: ``config.json`` (resolved config), ``metrics.jsonl`` (one line per iteration), ``last.pt``
(both levels, written every ``checkpoint_every`` iterations and at the end; a rerun with the same ``out``
resumes from it: the learners' weights and optimizers, with fresh episode draws, so not bit-identical to an
uninterrupted run), tensorboard events under ``tb/`` with the metric names of ``HierarchicalRunner.learn``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import torch
from tqdm import tqdm

from agcp_mj.checkpoints import backup_path
from agcp_mj.env.trace import load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.output import keep_rows, write_text_atomic
from agcp_mj.plain import differences, to_plain
from agcp_mj.rl import distributed
from agcp_mj.rl.checkpoint import env_state, load_env_state
from agcp_mj.rl.config import OFF_POLICY_ALGOS, HppoTrainCfg, OffPolicyCfg, TrainCfg
from agcp_mj.rl.offpolicy import OffPolicyRunner
from agcp_mj.rl.runner import HierarchicalRunner

RANK_SEED = 7919
"""Process r of a torchrun run seeds its envs and sampling with seed + RANK_SEED * r."""


def algo_cfg(cfg: TrainCfg) -> HppoTrainCfg | OffPolicyCfg:
    """The runner config of ``cfg.algo``: Fix-Frequency holds the middle interval of K."""
    if cfg.algo in OFF_POLICY_ALGOS:
        return dataclasses.replace(cfg.offpolicy, algo=cfg.algo)
    if cfg.algo == "hppo":
        return dataclasses.replace(cfg.hppo, low_model="mlp")
    if cfg.algo == "himpala":
        return dataclasses.replace(cfg.hppo, low_model="mlp", objective="vtrace")
    if cfg.algo == "hppo-gru":
        gru = dataclasses.replace(cfg.hppo.high_net, kind="gru")
        return dataclasses.replace(cfg.hppo, low_model="mlp", high_net=gru)
    if cfg.algo == "fix-frequency":
        fixed = cfg.hppo.fix_interval if cfg.hppo.fix_interval is not None else len(cfg.env.intervals) // 2
        return dataclasses.replace(cfg.hppo, fix_interval=fixed)
    return cfg.hppo


def build_runner(env: AgcpVecEnv, runner_cfg, device: str = "cpu", dist=None, seed: int = 0):
    """The runner of a learner config (``HppoTrainCfg``: the PPO family; ``OffPolicyCfg``)."""
    if isinstance(runner_cfg, OffPolicyCfg):
        return OffPolicyRunner(env, runner_cfg, device=device, dist=dist, seed=seed)
    if getattr(runner_cfg, "objective", "ppo") == "vtrace":
        from agcp_mj.rl.impala import ImpalaRunner

        return ImpalaRunner(env, runner_cfg, device=device, dist=dist)
    return HierarchicalRunner(env, runner_cfg, device=device, dist=dist)


def make_env(cfg: TrainCfg, num_envs: int, seed: int, device: str) -> AgcpVecEnv:
    """The training envs: trace replay on ``device``, or ``num_envs`` live worlds from world seed ``seed``."""
    if cfg.mode == "trace":
        return AgcpVecEnv.from_traces(load_trace_set(cfg.traces, device), cfg.env, num_envs=num_envs, seed=seed)
    from agcp_mj.env.live_parallel import live_source

    live = cfg.live
    source = live_source(cfg.env, live.model, num_envs=num_envs, seed=seed, world=live.world, lidar=live.lidar,
                         chunk=live.chunk, workers=live.workers, device=live.device, threads=live.threads)  # fmt: skip
    return AgcpVecEnv(cfg.env, source)


def check_resume(cfg: TrainCfg) -> None:
    """Refuses to resume the run in ``cfg.out`` with other settings than its ``config.json`` (besides
    ``TrainCfg.RUN_ONLY``), naming them, unless ``cfg.allow_changed``."""
    path = cfg.out / "config.json"
    if not path.exists():
        return
    changed = [
        k for k in differences(json.loads(path.read_text()), to_plain(cfg)) if k.split(".")[0] not in cfg.RUN_ONLY
    ]
    if changed and not cfg.allow_changed:
        raise ValueError(f"{cfg.out}: resuming a run made with other settings ({', '.join(changed)}); use another "
                         "--out, or --allow-changed to resume with these")  # fmt: skip
    if changed:
        print(f"{cfg.out}: resuming with changed settings: {', '.join(changed)}")


def train_hierarchical(cfg: TrainCfg) -> list[dict]:
    """Trains (or resumes) and returns the per-iteration metrics of this run. Under torchrun every process
    trains on its own envs (seeds offset by rank) and rank 0 logs the means over processes and checkpoints
    (``agcp_mj.rl.distributed``)."""
    from torch.utils.tensorboard import SummaryWriter

    info = distributed.from_environment()
    device = distributed.setup(info, cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed + RANK_SEED * info.rank)
    last = cfg.out / "last.pt"
    resuming = last.exists() or backup_path(last).exists()
    if info.is_main:
        cfg.out.mkdir(parents=True, exist_ok=True)
        if resuming:
            check_resume(cfg)
        else:  # a run killed before its first checkpoint starts again: its logged rows go with it
            (cfg.out / "metrics.jsonl").unlink(missing_ok=True)
        write_text_atomic(cfg.out / "config.json", json.dumps(to_plain(cfg), indent=2))
    env_seed = cfg.seed + RANK_SEED * info.rank
    runner_cfg = algo_cfg(cfg)
    env = make_env(cfg, runner_cfg.num_envs, env_seed, device)
    runner = build_runner(env, runner_cfg, device=device, dist=info, seed=cfg.seed)
    exact = cfg.mode == "trace" and cfg.algo not in OFF_POLICY_ALGOS
    if resuming:
        ckpt = runner.load(last)
        if info.is_main:
            keep_rows(cfg.out / "metrics.jsonl", lambda row: row.get("iteration", -1) < runner.iteration)
        if exact and "env_state" in ckpt:  # where the run stopped: its curve goes on as if never stopped
            load_env_state(env, ckpt["env_state"])
        else:  # live worlds and replay buffers are not checkpointed: fresh episodes for what is left
            env.source.reseed(env_seed + 1_000_003 * runner.iteration)
            env.core.reset(torch.arange(env.num_envs, device=env.device))

    def save(path: Path) -> None:
        runner.save(path, **({"env_state": env_state(env)} if exact else {}))

    runner.planned_iterations = cfg.iterations
    todo = max(cfg.iterations - runner.iteration, 0)
    rows = []
    writer = SummaryWriter(str(cfg.out / "tb")) if info.is_main else None
    log = (cfg.out / "metrics.jsonl").open("a") if info.is_main else None
    with tqdm(total=todo, desc=cfg.algo, disable=not (cfg.progress and info.is_main)) as bar:
        for _ in range(todo):
            t0 = time.perf_counter()
            row = runner.learn(1, log_every=0)[-1]
            row = {**distributed.mean_across(row, info, device), "time_s": time.perf_counter() - t0}
            rows.append(row)
            bar.set_postfix(T=f"{row['tchebycheff']:.3f}", AP=f"{row['ap']:.3f}")
            bar.update(1)
            if not info.is_main:
                continue
            log.write(json.dumps(row) + "\n")
            log.flush()
            for key, value in row.items():
                if key != "iteration":
                    writer.add_scalar(key if "/" in key else f"Train/{key}", value, row["iteration"])
            if runner.iteration % cfg.checkpoint_every == 0:
                save(last)
            if cfg.keep_every and runner.iteration % cfg.keep_every == 0:
                save(cfg.out / f"it_{runner.iteration:04d}.pt")
    if info.is_main:
        save(last)
        writer.close()
        log.close()
    distributed.teardown(info)
    return rows
