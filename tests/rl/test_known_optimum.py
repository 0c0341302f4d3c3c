"""Every learner finds the known optimum of a tiny env within a few iterations.

Three candidates: fusing candidate 0 raises AP from 0.5 to 0.9 (every other subset leaves it alone),
candidate 1's message always misses the deadline (C8: the slot's latency becomes L_max, d_L = 1),
candidate 2 is never available (C6). The optimal low level fuses exactly candidate 0."""

import numpy as np
import pytest
import torch

from agcp_mj.env import AgcpVecEnv, EnvCfg, load_trace_set, save_trace
from agcp_mj.env.trace import synthetic_trace
from agcp_mj.rl.config import ALGOS, AttentionCfg, HppoTrainCfg, OffPolicyCfg, PPOCfg, TrainCfg
from agcp_mj.rl.train import algo_cfg, build_runner


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    folder = tmp_path_factory.mktemp("known")
    tr = synthetic_trace(0, slots=40, candidates=3, taus=2)
    codes = np.arange(8)
    tr["ap"][:] = (0.5 + 0.4 * (codes & 1)).astype(np.float32)[None, None]
    tr["conf_peak"][:] = 0.9
    tr["conf_peak"][:, 2] = 0.0
    tr["payload_bits"][:, :, 1] = 5e8
    save_trace(folder / "episode_000000.npz", tr)
    return load_trace_set(folder)


DEFAULT_RUN = ("hppo-at",)
"""The paper's learner runs in the default suite; the others (minutes together) under ``pytest -m slow``."""


@pytest.mark.parametrize("algo", [a if a in DEFAULT_RUN else pytest.param(a, marks=pytest.mark.slow) for a in ALGOS])
def test_the_learner_fuses_exactly_the_useful_candidate(traces, algo):
    torch.manual_seed(0)
    fast = PPOCfg(train_batch_size=128, minibatch_size=32, rollout_fragment_length=16, learning_rate=1e-3)
    hppo = HppoTrainCfg(low=fast, high=PPOCfg(train_batch_size=32, minibatch_size=8, rollout_fragment_length=4,
                                              learning_rate=1e-3),
                        attention=AttentionCfg(hidden=32, heads=2, layers=1))  # fmt: skip
    off = OffPolicyCfg(num_envs=8, steps=16, warmup=64, batch_size=32, hidden=(64,), eps_decay=600, learning_rate=1e-3)
    env_cfg = EnvCfg(episode_slots=20)
    runner_cfg = algo_cfg(TrainCfg(algo=algo, env=env_cfg, hppo=hppo, offpolicy=off))
    env = AgcpVecEnv.from_traces(traces, env_cfg, num_envs=runner_cfg.num_envs, seed=0)
    runner = build_runner(env, runner_cfg, seed=0)
    start = runner.act(env.get_observations())[:, 1:]
    runner.learn(16)
    chosen = runner.act(env.get_observations())[:, 1:].mean(0)
    assert float(chosen[0]) >= 0.9 and float(chosen[1]) <= 0.1 and float(chosen[2]) == 0.0, (start.mean(0), chosen)
