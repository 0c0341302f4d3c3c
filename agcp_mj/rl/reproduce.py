"""``agcp rl reproduce``: the paper's Tables III-V and Figs. 4 and 6-9 regenerated on this testbed's traces.

Every learned row is trained (``agcp rl train``, one run per method x operating point x weights x partner
types x training seed, shared between the tables that need it) on the training traces, and every row,
learned or not, is evaluated on held-out traces (other world seeds) over ``eval_seeds`` x ``envs`` test
episodes of 100 slots with radio and compute parameters drawn per episode. Reported: per-slot means of AP,
end-to-end latency and Tchebycheff distance with 95 % confidence intervals over the test episodes (Student
t), next to the paper's numbers. NoFusionAT is HPPO-AT trained and evaluated on the max-fusion traces.

Resumable: finished trainings (their ``last.pt`` at ``iterations``) and evaluations (their JSON) are kept;
rerun with the same ``out`` after an interruption. A row whose evaluation is stored (over the same training
runs) is not trained again, so evaluations made on another machine can be copied into ``out/evals`` without
the checkpoints. ``workers`` trains several runs at once.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import torch
from tqdm import tqdm

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.trace import TraceSet, load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.jobs import run_jobs
from agcp_mj.output import machine, write_text_atomic
from agcp_mj.rl.checkpoint import read_policy
from agcp_mj.rl.config import ReproduceCfg, TrainCfg
from agcp_mj.rl.evaluate import learned_policy, rule_policy, run_episodes
from agcp_mj.rl.report import write_report
from agcp_mj.rl.rows import EVAL_SEED, Cell, cells
from agcp_mj.rl.train import train_hierarchical


def unrecorded_points(cfg: ReproduceCfg, rows: list[Cell]) -> list[tuple[Cell, str]]:
    """The rows whose operating point (mask ratio) is not recorded in their training or test traces, each
    with the reason (such rows are reported as not run instead of failing the whole reproduction)."""
    sets: dict[Path, TraceSet] = {}
    out = []
    for c in rows:
        for folder in (cfg.folder(c.fusion, test=False), cfg.folder(c.fusion, test=True)):
            if folder not in sets:
                sets[folder] = load_trace_set(folder)
            traces = sets[folder]
            try:
                traces.tau_index(c.mask_ratio)  # the match the env makes
            except ValueError:
                out.append((c, f"{folder} records mask ratios {traces.mask_ratios.tolist()} only"))
                break
    return out


def _train_job(cfg: TrainCfg) -> int:
    train_hierarchical(cfg)
    return 1


def _finished(run: Path, iterations: int) -> bool:
    last = run / "last.pt"
    return last.exists() and read_policy(last)["iteration"] >= iterations


def _runs(cfg: ReproduceCfg, cell: Cell) -> list[Path]:
    """The training runs behind a row, one per training seed (none for a rule)."""
    return [cfg.out / "runs" / cell.run_key(s) for s in cfg.train_seeds] if cell.algo else []


def _stored_eval(cfg: ReproduceCfg, cell: Cell) -> dict | None:
    """The row's evaluation stored by an earlier run over the same training runs, or None (other training
    seeds: scored again). Rows scored elsewhere come back as their JSON, without the checkpoints."""
    path = cfg.out / "evals" / f"{cell.eval_key()}.json"
    stored = json.loads(path.read_text()) if path.exists() else None
    if stored is not None and stored.get("runs") == [str(r) for r in _runs(cfg, cell)]:
        return stored
    return None


def score_episodes(traces: TraceSet, env_cfg: EnvCfg, eval_seeds: int, envs: int, policies: list) -> dict:
    """Per-slot values {key: [episodes, slots]} of ``eval_seeds`` x ``envs`` test episodes of ``traces`` (env
    seeds ``EVAL_SEED + s``: the same episodes for every policy), under each of ``policies``
    (``policy(env, seed) -> act``), seeds outermost."""
    per_slot: dict[str, list[torch.Tensor]] = {}
    for s in range(eval_seeds):
        for policy in policies:
            env = AgcpVecEnv.from_traces(traces, env_cfg, num_envs=envs, seed=EVAL_SEED + s)
            for key, value in run_episodes(env, policy(env, EVAL_SEED + s)).items():
                per_slot.setdefault(key, []).append(value)
    return {k: torch.cat(v) for k, v in per_slot.items()}


def paired_episodes(per_slot: dict, eval_seeds: int, policies: int, envs: int) -> dict[str, list[float]]:
    """What rows are paired on: ``score_episodes``' values of ``policies`` policies (a row's training runs)
    averaged per test episode (evaluation seed x env), over its slots and then over the policies."""
    shape = (eval_seeds, policies, envs)
    return {k: v.mean(dim=1).view(shape).mean(1).flatten().tolist() for k, v in per_slot.items()}


def evaluate_cell(cell: Cell, cfg: ReproduceCfg, runs: list[Path]) -> dict:
    """Every row of a table is scored this way: ``cfg.eval_seeds`` x ``cfg.envs`` held-out test episodes of
    the cell's setting, under the rule or each of ``runs`` (deterministic); per-episode and 10-slot means."""
    traces = load_trace_set(cfg.folder(cell.fusion, test=True), cfg.device)
    if runs:
        policies = [lambda env, seed, run=run: learned_policy(run / "last.pt", env)[1] for run in runs]
    else:
        policies = [lambda env, seed: rule_policy(cell.method, env, seed=seed)]
    stacked = score_episodes(traces, cell.env(cfg.env), cfg.eval_seeds, cfg.envs, policies)  # [episodes, slots]
    world = stacked.pop("world")[:, 0]
    episodes = {k: v.mean(dim=1).tolist() for k, v in stacked.items()}
    steps = stacked["ap"].shape[1]
    stepwise = {k: [float(v[:, i : i + 10].mean()) for i in range(0, steps, 10)] for k, v in stacked.items()}
    paired = paired_episodes(stacked, cfg.eval_seeds, len(policies), cfg.envs)
    shape = (cfg.eval_seeds, len(policies), cfg.envs)
    return {"cell": dataclasses.asdict(cell), "episodes": episodes, "stepwise_10": stepwise, "paired": paired,
            "worlds": world.view(shape)[:, 0].flatten().tolist(), "runs": [str(r) for r in runs]}  # fmt: skip


def run_reproduce(cfg: ReproduceCfg) -> dict[str, dict]:
    """Trains what is missing, evaluates every row and writes the report; returns the evaluations by key."""
    t0 = time.monotonic()
    rows = cells(cfg)
    missing = {}
    for fusion in ("attention", "max"):
        for test in (False, True):
            if not cfg.folder(fusion, test).exists():
                missing[f"{fusion} {'test' if test else 'training'}"] = cfg.folder(fusion, test)
    if any(k.startswith("attention") for k in missing):
        raise FileNotFoundError(f"agcp rl reproduce needs attention traces: missing {missing}")
    skipped = [(c, f"missing traces {sorted(missing)}") for c in rows if c.fusion == "max" and missing]
    skipped += unrecorded_points(cfg, [c for c in rows if not (c.fusion == "max" and missing)])
    rows = [c for c in rows if c not in {s for s, _ in skipped}]
    # trainings: those of the rows not scored before (a stored evaluation needs no checkpoints)
    stored = {c.eval_key(): _stored_eval(cfg, c) for c in rows}
    jobs, seen = [], set()
    for c in rows:
        for seed in cfg.train_seeds if c.algo and stored[c.eval_key()] is None else ():
            key = c.run_key(seed)
            out = cfg.out / "runs" / key
            if key in seen or _finished(out, cfg.iterations):
                seen.add(key)
                continue
            seen.add(key)
            one = cfg.progress and cfg.workers == 1
            jobs.append(TrainCfg(algo=c.algo, traces=cfg.folder(c.fusion, test=False), out=out,
                                 iterations=cfg.iterations, seed=seed, device=cfg.device, threads=cfg.threads,
                                 env=c.env(cfg.env), hppo=cfg.hppo, offpolicy=cfg.offpolicy, progress=one))  # fmt: skip
    with tqdm(total=len(jobs), desc="trainings", disable=not cfg.progress) as bar:
        run_jobs(_train_job, jobs, cfg.workers, bar)
    train_s = time.monotonic() - t0
    # evaluations
    evals = {}
    (cfg.out / "evals").mkdir(parents=True, exist_ok=True)
    for c in tqdm(rows, desc="evaluations", disable=not cfg.progress):
        key = c.eval_key()
        if key not in evals:
            evals[key] = stored[key]
            if evals[key] is None:
                evals[key] = evaluate_cell(c, cfg, _runs(cfg, c))
                write_text_atomic(cfg.out / "evals" / f"{key}.json", json.dumps(evals[key]))
    meta = {"train_s": train_s, "total_s": time.monotonic() - t0, "machine": machine(),
            "missing": {k: str(v) for k, v in missing.items()}}  # fmt: skip
    write_report(cfg, rows, skipped, evals, meta)
    return evals
