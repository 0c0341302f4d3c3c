"""Table II defaults and the rsl-rl configurations of the two levels, built on the decision env's
observations."""

import types

import pytest
from rsl_rl.algorithms import PPO

from agcp_mj.env import AgcpVecEnv, EnvCfg, load_trace_set, save_trace
from agcp_mj.env.trace import synthetic_trace
from agcp_mj.rl.config import AttentionCfg, HighLevelCfg, PPOCfg, high_level_train_cfg, low_level_train_cfg


def test_table_ii_in_rsl_rl_terms():
    ppo = PPOCfg()
    alg = ppo.algorithm()
    assert (alg["learning_rate"], alg["gamma"], alg["lam"], alg["clip_param"]) == (5e-5, 0.99, 0.95, 0.1)
    assert (alg["entropy_coef"], alg["value_loss_coef"], alg["num_learning_epochs"]) == (0.01, 0.5, 10)
    assert alg["num_mini_batches"] == 32 and ppo.num_envs == 16  # 4096 = 16 envs x 256 steps, 128 per batch
    net = AttentionCfg()
    assert (net.hidden, net.layers, net.heads, net.dropout, net.multiplier) == (128, 2, 4, 0.05, 2)
    with pytest.raises(ValueError, match="minibatch_size"):
        PPOCfg(minibatch_size=100)
    with pytest.raises(ValueError, match="heads"):
        AttentionCfg(heads=3)


def test_both_levels_build_as_rsl_rl_ppo_on_the_env(tmp_path):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=30, candidates=7, taus=3))
    cfg = EnvCfg(episode_slots=20)
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), cfg, num_envs=4)
    obs = env.get_observations()
    ppo = PPOCfg(train_batch_size=32, minibatch_size=8, rollout_fragment_length=8)
    levels = {
        "high": (high_level_train_cfg(ppo, HighLevelCfg(), len(cfg.intervals)), 1),
        "low": (low_level_train_cfg(ppo, AttentionCfg(hidden=32, heads=2)), env.num_candidates),
    }
    for name, (train_cfg, num_actions) in levels.items():
        proxy = types.SimpleNamespace(num_envs=env.num_envs, num_actions=num_actions)
        alg = PPO.construct_algorithm(obs, proxy, {**train_cfg, "multi_gpu": None}, "cpu")
        actions = alg.act(obs)
        assert actions.shape == (4, num_actions), name
        if name == "high":
            assert int(actions.max()) < len(cfg.intervals) and bool((actions == actions.round()).all())
        else:
            assert float((actions * (1 - obs["available"])).sum()) == 0.0  # masked partners never chosen


def test_the_adaptive_schedule_lowers_a_learning_rate_that_moves_the_policy_too_far(tmp_path):
    from agcp_mj.rl.config import HppoTrainCfg
    from agcp_mj.rl.runner import HierarchicalRunner

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), EnvCfg(episode_slots=30), num_envs=4, seed=0)
    rates = {}
    for schedule in ("fixed", "adaptive"):
        low = PPOCfg(train_batch_size=64, minibatch_size=16, rollout_fragment_length=16, learning_rate=1e-2,
                     schedule=schedule, desired_kl=1e-6)  # fmt: skip
        cfg = HppoTrainCfg(low=low, high=PPOCfg(train_batch_size=16, minibatch_size=4, rollout_fragment_length=4),
                           attention=AttentionCfg(hidden=16, heads=2, layers=1))  # fmt: skip
        runner = HierarchicalRunner(env, cfg)
        runner.learn(1, log_every=0)
        rates[schedule] = runner.low.optimizer.param_groups[0]["lr"]
    # a rate of 1e-2 moves the policy far beyond a KL of 1e-6: the adaptive schedule divides it by 1.5 per
    # minibatch (down to rsl-rl's floor of 1e-5), the fixed one keeps it
    assert rates["fixed"] == 1e-2 and rates["adaptive"] < 1e-3
    with pytest.raises(ValueError, match="schedule"):
        PPOCfg(schedule="cosine")


def test_linear_schedule_anneals_both_levels_over_the_run(tmp_path):
    """Under ``linear`` the rate of iteration i of N is lr x (1 - i / N) at both levels; the runner refuses
    to guess N."""
    from agcp_mj.rl.config import HppoTrainCfg
    from agcp_mj.rl.runner import HierarchicalRunner

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), EnvCfg(episode_slots=30), num_envs=4, seed=0)
    low = PPOCfg(train_batch_size=64, minibatch_size=16, rollout_fragment_length=16, learning_rate=1e-3,
                 schedule="linear")  # fmt: skip
    high = PPOCfg(train_batch_size=16, minibatch_size=4, rollout_fragment_length=4, learning_rate=4e-4,
                  schedule="linear")  # fmt: skip
    cfg = HppoTrainCfg(low=low, high=high, attention=AttentionCfg(hidden=16, heads=2, layers=1))
    runner = HierarchicalRunner(env, cfg)
    with pytest.raises(ValueError, match="planned_iterations"):
        runner.learn(1, log_every=0)
    runner.planned_iterations = 4
    rates = []
    for _ in range(4):
        runner.learn(1, log_every=0)
        rates += [runner.low.optimizer.param_groups[0]["lr"], runner.high.optimizer.param_groups[0]["lr"]]
    assert rates == pytest.approx([r * f for f in (1.0, 0.75, 0.5, 0.25) for r in (1e-3, 4e-4)])
    assert low.algorithm()["schedule"] == "fixed"  # rsl-rl itself keeps the rate the runner sets
