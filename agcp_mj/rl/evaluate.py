"""``agcp eval``: the non-learning policies and, given a checkpoint, HPPO-AT (deterministic), each over the
same replays of a trace set: ``envs`` envs x one episode, radio and compute parameters drawn from ``seed``;
per-slot means of AP, end-to-end latency and Tchebycheff distance. Table + JSON.

(The paper's full evaluation — at least 5 seeds on held-out traces, Tables III-V with confidence intervals
— is ``agcp reproduce``, not built yet.)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import torch

from agcp_mj.bench.common import print_table
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.policies import POLICIES, FixedRulePolicy
from agcp_mj.env.trace import load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.paths import asset_path


@dataclass(frozen=True, kw_only=True)
class EvalCfg:
    """Evaluation of policies on traces."""

    traces: Path = field(default_factory=lambda: asset_path("traces/attention"))
    checkpoint: Path | None = None
    """An ``agcp train`` run's ``last.pt`` (HPPO-AT, HPPO or Fix-Frequency); none: only the non-learning
    policies."""
    policies: tuple[str, ...] = POLICIES
    envs: int = 8
    """Replays (one episode each) per policy."""
    seed: int = 123
    """Seed of the episode windows and radio / compute draws (the same for every policy)."""
    env: EnvCfg = field(default_factory=EnvCfg)
    out: Path | None = None
    """JSON file for the results."""


def _episode_means(env: AgcpVecEnv, act) -> dict[str, float]:
    n = env.num_envs
    sums = {k: torch.zeros(n, dtype=torch.float64) for k in ("ap", "latency_s", "tchebycheff", "partners", "slots")}
    finished = torch.zeros(n, dtype=torch.bool)
    while not finished.all():
        k, x = act(env.get_observations())
        _, _, done, _ = env.step(torch.cat([k[:, None].float(), x.float()], dim=1))
        info = env.last_info
        live = (~finished).double()
        for key in ("ap", "latency_s", "tchebycheff", "partners"):
            sums[key] += info[key].cpu() * live
        sums["slots"] += info["slots"].cpu().double() * live
        finished |= done.cpu()
    slots = float(sums["slots"].sum())
    return {key: float(sums[key].sum()) / slots for key in ("ap", "latency_s", "tchebycheff", "partners")}


def evaluate_policies(cfg: EvalCfg) -> dict[str, dict[str, float]]:
    traces = load_trace_set(cfg.traces)
    results = {}

    def fresh_env() -> AgcpVecEnv:
        return AgcpVecEnv.from_traces(traces, cfg.env, num_envs=cfg.envs, seed=cfg.seed)

    if cfg.checkpoint is not None:
        from agcp_mj.rl.runner import HierarchicalRunner, HppoTrainCfg

        saved = torch.load(cfg.checkpoint, map_location="cpu", weights_only=False)
        runner = HierarchicalRunner(fresh_env(), saved.get("cfg", HppoTrainCfg()))  # the networks it was trained with
        runner.load(cfg.checkpoint)

        def learned(obs):
            a = runner.act(obs)
            return a[:, 0].round().long(), a[:, 1:] > 0.5

        results[runner.cfg.learner] = _episode_means(fresh_env(), learned)
    for name in cfg.policies:
        env = fresh_env()
        policy = FixedRulePolicy(name, cfg.env, env.num_candidates, seed=cfg.seed)
        results[name] = _episode_means(env, lambda obs, p=policy: p({"available": obs["available"] > 0.5}))
    rows = [
        {"policy": name, "AP": f"{r['ap']:.4f}", "latency ms": f"{1e3 * r['latency_s']:.2f}",
         "Tchebycheff": f"{r['tchebycheff']:.4f}", "partners": f"{r['partners']:.2f}"}
        for name, r in results.items()
    ]  # fmt: skip
    print(f"{cfg.traces} at mask ratio {cfg.env.mask_ratio}: {cfg.envs} replays (seed {cfg.seed}), per-slot means")
    print_table(rows, ["policy", "AP", "latency ms", "Tchebycheff", "partners"])
    if cfg.out is not None:
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        cfg.out.write_text(json.dumps({"traces": str(cfg.traces), "mask_ratio": cfg.env.mask_ratio, "seed": cfg.seed,
                                       "envs": cfg.envs, "results": results}, indent=2))  # fmt: skip
    return results
