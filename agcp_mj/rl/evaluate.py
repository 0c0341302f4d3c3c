"""``agcp rl eval``: the non-learning policies and, given a checkpoint, HPPO-AT (deterministic), each over the
same replays of a trace set: ``envs`` envs x one episode, radio and compute parameters drawn from ``seed``;
per-slot means of AP, end-to-end latency and Tchebycheff distance. Table + JSON.

(The paper's full evaluation — several seeds on held-out traces, Tables III-V with confidence intervals —
is ``agcp rl reproduce``, ``agcp_mj.rl.reproduce``.)
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import torch

from agcp_mj.env.config import NOVELTY_RULE, ORACLE
from agcp_mj.env.observations import candidate_g
from agcp_mj.env.policies import FixedRulePolicy, NoveltyRulePolicy, OraclePolicy
from agcp_mj.env.trace import load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.output import print_table, write_text_atomic
from agcp_mj.rl.checkpoint import read_policy
from agcp_mj.rl.config import EvalCfg
from agcp_mj.rl.train import build_runner

STEPWISE = ("ap", "ap_at_once", "latency_s", "tchebycheff", "partners", "k")
"""Per-slot quantities ``run_episodes`` returns."""


def run_episodes(env: AgcpVecEnv, act: Callable) -> dict[str, torch.Tensor]:
    """One episode in every env of ``env`` (a fresh one) under ``act(obs) -> (interval index [N], mask [N, C])``:
    ``STEPWISE`` quantities per slot, [N, slots] float64 (latency in s, k the interval in effect), and on
    traces ``world``, the trace episode each env replays."""
    n, slots = env.num_envs, env.cfg.episode_slots
    per_slot = {k: torch.full((n, slots), float("nan"), dtype=torch.float64) for k in STEPWISE}
    world = getattr(env.core.source, "episode", None)  # which trace episode each env replays
    if world is not None:
        per_slot["world"] = world.cpu().double()[:, None].expand(n, slots).clone()
    finished = torch.zeros(n, dtype=torch.bool)
    env.core.slot_log = log = []
    try:
        while not finished.all():
            k, x = act(env.get_observations())
            _, _, done, _ = env.step(torch.cat([k[:, None].float(), x.float()], dim=1))
            for entry in log:
                live = entry["active"].cpu() & ~finished
                rows = torch.nonzero(live).flatten()
                t = entry["t"].cpu()[rows]
                for key in STEPWISE:
                    per_slot[key][rows, t] = entry[key].cpu().double()[rows]
            log.clear()
            finished |= done.cpu()
    finally:
        env.core.slot_log = None
    return per_slot


def episode_means(per_slot: dict[str, torch.Tensor]) -> dict[str, float]:
    """Per-slot means over every slot of every episode (all episodes have the same length)."""
    return {key: float(per_slot[key].mean()) for key in ("ap", "ap_at_once", "latency_s", "tchebycheff", "partners")}


def learned_policy(checkpoint: Path, env: AgcpVecEnv) -> tuple[str, Callable]:
    """(learner name, act) of an ``agcp rl train`` checkpoint, deterministic."""
    runner = build_runner(env, read_policy(checkpoint)["cfg"])  # the networks it was trained with
    runner.load(checkpoint)

    def act(obs):
        a = runner.act(obs)
        return a[:, 0].round().long(), a[:, 1:] > 0.5

    return runner.cfg.learner, act


def novelty_rule_act(rule: NoveltyRulePolicy) -> Callable:
    """``rule`` acting on the vec env's observations: G out of the low-level state, not a second observation
    of the core."""
    return lambda obs: rule({"G": candidate_g(obs["low"]), "available": obs["available"] > 0.5})


def rule_policy(name: str, env: AgcpVecEnv, seed: int) -> Callable:
    """A non-learning policy of ``POLICIES``, the hindsight ``oracle`` (``OraclePolicy``) or the
    ``novelty-rule`` (``NoveltyRulePolicy``), on ``env``."""
    if name == ORACLE:
        oracle = OraclePolicy(env.core)
        return lambda obs: oracle()
    if name == NOVELTY_RULE:
        return novelty_rule_act(NoveltyRulePolicy(env.cfg))
    policy = FixedRulePolicy(name, env.cfg, env.num_candidates, seed=seed)
    return lambda obs: policy({"available": obs["available"] > 0.5})


def evaluate_policies(cfg: EvalCfg) -> dict[str, dict[str, float]]:
    traces = load_trace_set(cfg.traces)
    results = {}

    def fresh_env() -> AgcpVecEnv:
        return AgcpVecEnv.from_traces(traces, cfg.env, num_envs=cfg.envs, seed=cfg.seed)

    if cfg.checkpoint is not None:
        name, act = learned_policy(cfg.checkpoint, fresh_env())
        results[name] = episode_means(run_episodes(fresh_env(), act))
    for name in cfg.policies:
        env = fresh_env()
        results[name] = episode_means(run_episodes(env, rule_policy(name, env, cfg.seed)))
    rows = [
        {"policy": name, "AP": f"{r['ap']:.4f}", "latency ms": f"{1e3 * r['latency_s']:.2f}",
         "Tchebycheff": f"{r['tchebycheff']:.4f}", "partners": f"{r['partners']:.2f}"}
        for name, r in results.items()
    ]  # fmt: skip
    print(f"{cfg.traces} at mask ratio {cfg.env.mask_ratio}: {cfg.envs} replays (seed {cfg.seed}), per-slot means")
    print_table(rows, ["policy", "AP", "latency ms", "Tchebycheff", "partners"])
    if cfg.out is not None:
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        payload = {"traces": str(cfg.traces), "mask_ratio": cfg.env.mask_ratio, "seed": cfg.seed, "envs": cfg.envs,
                   "results": results}  # fmt: skip
        write_text_atomic(cfg.out, json.dumps(payload, indent=2))
    return results
