"""HPPO-AT and its baselines: the decision learners' recipe, whole, in one file.

    python -m train.hppo --algo hppo-at --iterations 40 --out outputs/recipe/hppo-at
    python -m train.hppo --algo hppo --iterations 40 --out outputs/recipe/hppo

The problem (paper Sec. II-D): every slot the ego-CAV's low level picks a partner subset x among the
candidates it can reach (CAVs, RSUs, UAVs; constraints C3-C8 mask the others); every P low-level decisions
the high level picks how many slots k each subset is kept. The reward is the Tchebycheff distance of
(AP, latency) to its utopia point, weighted lambda_AP : lambda_L.

The recipe: replay recorded traces (the AP of every subset at every slot, so a slot costs microseconds), a
runner of two learners (``--algo``: the attention actor-critic at the low level for HPPO-AT, an MLP for
HPPO, a GRU high level for HPPO-GRU, a fixed k for Fix-Frequency, V-trace for HIMPALA, replay buffers for
HDQN / HSAC / HDDPG / HTD3), iterations of 4,096 low-level decisions, then a deterministic evaluation on
held-out traces next to the non-learning policies. ``agcp rl train`` runs the same training with
checkpoints, resuming, tensorboard and torchrun on top.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
import tyro

from agcp_mj.env.trace import load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.paths import asset_path
from agcp_mj.rl.config import TrainCfg
from agcp_mj.rl.evaluate import episode_means, learned_policy, rule_policy, run_episodes
from agcp_mj.rl.rows import EVAL_SEED
from agcp_mj.rl.train import algo_cfg, build_runner


@dataclass(frozen=True, kw_only=True)
class RecipeCfg:
    train: TrainCfg = field(default_factory=TrainCfg)
    """What to train and on what (``--train.algo``, ``--train.traces``, ``--train.iterations``, ...)."""
    test_traces: Path = field(default_factory=lambda: asset_path("traces/attention_test"))
    """Held-out traces of the evaluation."""
    test_envs: int = 8
    """Held-out episodes per policy."""


def main(cfg: RecipeCfg) -> dict[str, dict[str, float]]:
    run = cfg.train
    torch.manual_seed(run.seed)

    # 1. The training envs: trace replays of the recorded worlds, radio and compute drawn per episode.
    learner_cfg = algo_cfg(run)  # the settings of --algo (Table II for the PPO family)
    env = AgcpVecEnv.from_traces(load_trace_set(run.traces), run.env, num_envs=learner_cfg.num_envs, seed=run.seed)

    # 2. The two-level learner, then its iterations: rollouts of both levels, semi-Markov advantages for the
    #    high level (its reward is the sum over the k slots its choice held), an update of each.
    runner = build_runner(env, learner_cfg, seed=run.seed)
    for _ in range(run.iterations):
        row = runner.learn(1, log_every=0)[-1]
        print(f"iteration {row['iteration']}: AP {row['ap']:.3f}, latency {row['latency_ms']:.2f} ms, "
              f"Tchebycheff {row['tchebycheff']:.4f}")  # fmt: skip
    run.out.mkdir(parents=True, exist_ok=True)
    runner.save(run.out / "last.pt")

    # 3. Held-out episodes, the same for every policy: the learner (deterministic) against the rules.
    traces = load_trace_set(cfg.test_traces)

    def held_out() -> AgcpVecEnv:
        return AgcpVecEnv.from_traces(traces, run.env, num_envs=cfg.test_envs, seed=EVAL_SEED + run.seed)

    env = held_out()
    _, learned = learned_policy(run.out / "last.pt", env)  # the saved learner, acting deterministically
    results = {run.algo: episode_means(run_episodes(env, learned))}
    for rule in ("no-coop", "full-coop", "all-random"):
        env = held_out()
        results[rule] = episode_means(run_episodes(env, rule_policy(rule, env, run.seed)))
    for name, r in results.items():
        print(
            f"{name:>12}: AP {r['ap']:.4f}, latency {1e3 * r['latency_s']:.2f} ms, Tchebycheff {r['tchebycheff']:.4f}"
        )
    return results


if __name__ == "__main__":
    main(tyro.cli(RecipeCfg))
