"""The hierarchical runner: semi-MDP advantages by hand, and a few iterations on a trace env."""

import pytest
import torch

from agcp_mj.env import AgcpVecEnv, EnvCfg, load_trace_set, save_trace
from agcp_mj.env.trace import synthetic_trace
from agcp_mj.rl.config import AttentionCfg, HppoTrainCfg, PPOCfg
from agcp_mj.rl.runner import HierarchicalRunner, semi_mdp_gae
from tests.rl.tiny import TINY


def test_semi_mdp_gae_by_hand():
    r = torch.tensor([[1.0], [2.0], [0.5]])
    v = torch.tensor([[0.5], [1.0], [0.2]])
    d = torch.tensor([[2.0], [1.0], [3.0]])
    end = torch.tensor([[False], [True], [False]])
    nv = torch.tensor([[1.0], [9.0], [0.4]])  # the 9 is never used: decision 1 ends its episode
    g, lam = 0.9, 0.8
    adv, ret = semi_mdp_gae(r, v, d, end, nv, g, lam)
    a2 = 0.5 + g**3 * 0.4 - 0.2
    a1 = 2.0 - 1.0
    a0 = 1.0 + g**2 * 1.0 - 0.5 + g**2 * lam * a1
    assert adv[:, 0].tolist() == pytest.approx([a0, a1, a2])
    assert torch.allclose(ret, adv + v)


def test_a_few_iterations_run_and_checkpoint(tmp_path):
    torch.manual_seed(0)
    for s in range(2):
        save_trace(tmp_path / f"episode_{s:06d}.npz", synthetic_trace(s, slots=40, candidates=7, taus=3))
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), EnvCfg(episode_slots=30), num_envs=8, seed=0)
    small = PPOCfg(train_batch_size=128, minibatch_size=32, rollout_fragment_length=16, learning_rate=1e-3)
    cfg = HppoTrainCfg(low=small, high=PPOCfg(train_batch_size=32, minibatch_size=8, rollout_fragment_length=4),
                       attention=AttentionCfg(hidden=32, heads=2, layers=1))  # fmt: skip
    runner = HierarchicalRunner(env, cfg)
    history = runner.learn(3, log_every=0)
    # periods spill over rollouts (16 decisions of k in 1..5, P = 4): only periods opened in a rollout count
    # (at most one per 4 decisions, plus one more per episode end, which closes a period early)
    assert all(0 < h["high_decisions"] <= 8 * (16 / 4 + 2) for h in history), [h["high_decisions"] for h in history]
    assert len(history) == 3 and all(h["high_decisions"] > 0 for h in history)
    for h in history:
        assert -1.0 <= h["reward_per_slot"] <= 0.0 and 0.0 <= h["ap"] <= 1.0
        assert all(v == v for v in h.values())  # no NaN
    assert any(k.startswith("high/") for k in history[-1])  # the high level was updated
    runner.save(tmp_path / "ckpt.pt")
    other = HierarchicalRunner(env, cfg)
    other.load(tmp_path / "ckpt.pt")
    obs = env.get_observations()
    assert torch.equal(runner.act(obs), other.act(obs)) and other.iteration == 3


def test_agcp_train_writes_its_run_and_resumes(tmp_path):
    from agcp_mj.rl.config import TrainCfg
    from agcp_mj.rl.train import train_hierarchical

    for s in range(2):
        save_trace(tmp_path / f"episode_{s:06d}.npz", synthetic_trace(s, slots=40, candidates=7, taus=3))
    cfg = TrainCfg(traces=tmp_path, out=tmp_path / "run", iterations=2, hppo=TINY, env=EnvCfg(episode_slots=30),
                   progress=False, checkpoint_every=1, keep_every=2)  # fmt: skip
    assert len(train_hierarchical(cfg)) == 2
    rows = train_hierarchical(TrainCfg(**{**cfg.__dict__, "iterations": 3}))  # resumes at iteration 2
    assert [r["iteration"] for r in rows] == [2]
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 3 and (tmp_path / "run" / "config.json").exists() and any((tmp_path / "run" / "tb").iterdir())
    assert torch.load(tmp_path / "run" / "last.pt", weights_only=True)["iteration"] == 3
    assert [p.name for p in sorted((tmp_path / "run").glob("it_*.pt"))] == ["it_0002.pt"]  # kept after 2 iterations
    with pytest.raises(ValueError, match="unknown learner"):
        TrainCfg(algo="not-a-learner")


def test_agcp_eval_compares_a_checkpoint_with_the_rules(tmp_path):
    from agcp_mj.rl.config import EvalCfg, TrainCfg
    from agcp_mj.rl.evaluate import evaluate_policies
    from agcp_mj.rl.train import train_hierarchical

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    env = EnvCfg(episode_slots=20)
    train_hierarchical(
        TrainCfg(traces=tmp_path, out=tmp_path / "run", iterations=1, hppo=TINY, env=env, progress=False)
    )
    out = evaluate_policies(EvalCfg(traces=tmp_path, checkpoint=tmp_path / "run" / "last.pt", envs=3, env=env,
                                    policies=("no-coop", "full-coop"), out=tmp_path / "eval.json"))  # fmt: skip
    assert set(out) == {"hppo-at", "no-coop", "full-coop"} and (tmp_path / "eval.json").exists()
    assert out["no-coop"]["partners"] == 0.0 and out["full-coop"]["partners"] > 0.0


@pytest.mark.parametrize("algo", ["hppo", "hppo-gru", "himpala", "fix-frequency"])
def test_the_ablation_learners_train(tmp_path, algo):
    from agcp_mj.rl.config import TrainCfg
    from agcp_mj.rl.train import algo_cfg, train_hierarchical

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    cfg = TrainCfg(algo=algo, traces=tmp_path, out=tmp_path / "run", iterations=1, hppo=TINY,
                   env=EnvCfg(episode_slots=20), progress=False)  # fmt: skip
    rows = train_hierarchical(cfg)
    assert len(rows) == 1
    if algo == "fix-frequency":
        assert algo_cfg(cfg).fix_interval == 2 and not any(k.startswith("high/") for k in rows[0])
        runner_cfg = algo_cfg(cfg)
        env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), cfg.env, num_envs=4)
        runner = HierarchicalRunner(env, runner_cfg)
        assert bool((runner.act(env.get_observations())[:, 0] == 2).all())
    else:
        assert algo_cfg(cfg).low_model == "mlp" and algo_cfg(cfg).learner == algo
        assert any(k.startswith("high/") for k in rows[0])


def test_time_to_converge_finds_where_the_curve_settles():
    from agcp_mj.bench.train import time_to_converge

    t = [1.0, 0.8, 0.6, 0.5] + [0.4] * 12  # settles at 0.4 from iteration 4 on
    rows = [{"tchebycheff": v, "time_s": 10.0} for v in t]
    r = time_to_converge(rows, tolerance=0.02, window=3)
    # smoothed over 3: iteration 5 averages (0.5, 0.4, 0.4) = 0.433, 8 % off; iteration 6 is the first inside
    assert r["iteration"] == 6 and r["seconds"] == 70.0 and r["final_tchebycheff"] == pytest.approx(0.4)
    assert r["converged"]
    falling = [{"tchebycheff": 1.0 - 0.01 * i, "time_s": 1.0} for i in range(20)]  # still falling at the end
    assert not time_to_converge(falling, tolerance=0.02, window=3)["converged"]
    with pytest.raises(ValueError, match="at least"):
        time_to_converge(rows[:4], 0.02, 3)


def test_policy_convergence_is_read_from_scored_checkpoints(tmp_path):
    from agcp_mj.bench.config import TrainBenchCfg
    from agcp_mj.bench.train import policy_distance, policy_time_to_converge, run_train_bench
    from agcp_mj.rl.config import TrainCfg

    pts = [{"iteration": 5 * (i + 1), "seconds": 60.0 * (i + 1), "tchebycheff": t}
           for i, t in enumerate([0.20, 0.12, 0.101, 0.1005, 0.100])]  # fmt: skip
    r = policy_time_to_converge(pts, tolerance=0.02)
    assert (r["iteration"], r["seconds"], r["final_tchebycheff"], r["converged"]) == (15, 180.0, 0.100, True)
    assert not policy_time_to_converge(pts[:3], tolerance=0.02)["converged"]  # only the last one is in the band
    with pytest.raises(ValueError, match="at least 3"):
        policy_time_to_converge(pts[:2], 0.02)

    for s in range(2):
        save_trace(tmp_path / f"episode_{s:06d}.npz", synthetic_trace(s, slots=40, candidates=7, taus=3))
    train = TrainCfg(traces=tmp_path, out=tmp_path / "run", iterations=3, hppo=TINY, env=EnvCfg(episode_slots=20),
                     progress=False)  # fmt: skip
    cfg = TrainBenchCfg(train=train, window=1, policy_every=1, policy_traces=tmp_path, policy_seeds=1, policy_envs=2,
                        out=tmp_path / "bench.json")  # fmt: skip
    policy = run_train_bench(cfg)["policy"]
    assert [p["iteration"] for p in policy["points"]] == [1, 2, 3]
    assert all(0.0 <= p["tchebycheff"] <= 1.0 for p in policy["points"])
    assert policy["points"][0]["seconds"] < policy["points"][1]["seconds"] < policy["points"][2]["seconds"]
    # the last kept checkpoint is the run's final policy: it scores exactly as last.pt
    assert policy["points"][-1]["tchebycheff"] == policy_distance(tmp_path / "run" / "last.pt", cfg)


def test_vtrace_on_policy_is_the_discounted_return_and_clips_off_policy():
    from agcp_mj.rl.impala import vtrace

    r = torch.tensor([[1.0], [2.0], [0.5]])
    v = torch.tensor([[0.5], [1.0], [0.2]])
    nv = torch.tensor([[1.0], [0.2], [0.4]])  # V(s_{t+1}); the last is the bootstrap
    d = torch.tensor([[2.0], [1.0], [3.0]])
    end = torch.zeros(3, 1, dtype=torch.bool)
    g = 0.9
    target, adv = vtrace(torch.zeros(3, 1), r, v, nv, d, end, g)
    v2 = 0.5 + g**3 * 0.4
    v1 = 2.0 + g * v2
    v0 = 1.0 + g**2 * v1
    assert target[:, 0].tolist() == pytest.approx([v0, v1, v2])  # on-policy: the n-step discounted return
    assert adv[:, 0].tolist() == pytest.approx([1.0 + g**2 * v1 - 0.5, 2.0 + g * v2 - 1.0, v2 - 0.2])
    # an episode end cuts the recursion; a large ratio is clipped at rho_bar = 1
    t2, _ = vtrace(torch.tensor([[3.0], [0.0], [0.0]]), r, v, nv, d, torch.tensor([[True], [False], [False]]), g)
    assert float(t2[0, 0]) == pytest.approx(0.5 + (1.0 - 0.5))  # rho clipped to 1, no bootstrap
