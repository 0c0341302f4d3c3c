"""The hindsight oracle: the best selection of every slot, below every rule's Tchebycheff distance; the
novelty rule: the candidates that see a vehicle the ego does not."""

import dataclasses

import pytest
import torch

from agcp_mj.env.config import POLICIES, EnvCfg
from agcp_mj.env.core import DecisionCore
from agcp_mj.env.policies import FixedRulePolicy, NoveltyRulePolicy, OraclePolicy
from agcp_mj.env.replay import TraceSource
from agcp_mj.env.trace import load_trace_set, save_trace, synthetic_trace
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.rl.evaluate import rule_policy

CFG = EnvCfg(episode_slots=10, delivery_delay=True, l_max_s=0.3)


@pytest.fixture
def traces(tmp_path):
    for seed in range(2):
        save_trace(tmp_path / f"episode_{seed:06d}.npz", synthetic_trace(seed, slots=12))
    return load_trace_set(tmp_path)


def _mean_t(traces, policy_of, cfg: EnvCfg = CFG) -> float:
    core = DecisionCore(cfg, TraceSource(traces, cfg, 4, seed=1, params="recorded", random_windows=False))
    policy, total, slots = policy_of(core), 0.0, 0
    done = torch.zeros(4, dtype=torch.bool)
    while not done.all():
        _, done, info = core.step(*policy(core.observe()))
        total += float(info["tchebycheff"].sum())
        slots += int(info["slots"].sum())
    return total / slots


def test_the_oracle_takes_the_slots_best_selection(traces):
    core = DecisionCore(CFG, TraceSource(traces, CFG, 4, seed=1, params="recorded", random_windows=False))
    k, choice = OraclePolicy(core)()
    assert k.tolist() == [0] * 4  # interval 1
    lam_ap, lam_l = CFG.lambdas
    every = []
    for code in range(8):
        sel = torch.tensor([[bool(code >> i & 1) for i in range(3)]]).expand(4, -1)
        *_, d_ap, d_l = core.score(sel)
        every.append(torch.maximum(lam_ap * d_ap, lam_l * d_l))
    *_, d_ap, d_l = core.score(choice)
    assert torch.equal(torch.maximum(lam_ap * d_ap, lam_l * d_l), torch.stack(every).amin(0))


def test_no_rule_beats_the_oracle(traces):
    oracle = _mean_t(traces, OraclePolicy)
    for name in POLICIES:
        rule = _mean_t(traces, lambda core, name=name: FixedRulePolicy(name, CFG, 3, seed=0))
        assert oracle <= rule + 1e-12, name


def test_the_oracle_needs_an_interval_of_one_slot(traces):
    cfg = dataclasses.replace(CFG, intervals=(2, 3))
    with pytest.raises(ValueError, match="lacks 1"):
        OraclePolicy(DecisionCore(cfg, TraceSource(traces, cfg, 1)))


def test_the_novelty_rule_takes_the_candidates_with_a_box_the_ego_lacks(traces):
    cfg = dataclasses.replace(CFG, observe_novelty=True)
    core = DecisionCore(cfg, TraceSource(traces, cfg, 4, seed=1, params="recorded", random_windows=False))
    obs = core.observe()
    k, take = NoveltyRulePolicy(cfg)(obs)
    unmatched = core.source.novelty()[..., 0]  # confident boxes that match none of the ego's
    assert k.tolist() == [0] * 4  # every slot
    assert torch.equal(take, (unmatched > 0) & obs["available"].bool())
    assert take.any() and not take.all()
    assert _mean_t(traces, OraclePolicy, cfg) <= _mean_t(traces, lambda core: NoveltyRulePolicy(cfg), cfg)
    # as the reports run it: from the vec env's flattened low-level state
    env = AgcpVecEnv.from_traces(traces, cfg, num_envs=4, seed=1)
    _, from_low = rule_policy("novelty-rule", env, seed=0)(env.get_observations())
    assert torch.equal(from_low, NoveltyRulePolicy(cfg)(env.core.observe())[1])
    with pytest.raises(ValueError, match=r"needs --env\.observe-novelty"):
        NoveltyRulePolicy(CFG)
