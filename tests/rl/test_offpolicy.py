"""The off-policy learners: replay buffer, target updates, a known optimum on a tiny env, checkpoints."""

import pytest
import torch

from agcp_mj.env import AgcpVecEnv, EnvCfg, load_trace_set, save_trace
from agcp_mj.env.trace import synthetic_trace
from agcp_mj.rl.config import OffPolicyCfg
from agcp_mj.rl.offpolicy import DQNLevel, OffPolicyRunner, ReplayBuffer


def test_the_replay_buffer_wraps_around_and_samples_what_it_holds():
    buf = ReplayBuffer(5)
    for i in range(3):
        buf.add({"x": torch.tensor([2.0 * i, 2.0 * i + 1]), "a": torch.tensor([[i, i], [i, i]])})
    assert buf.size == 5 and buf.cursor == 1
    assert buf.data["x"].tolist() == [5.0, 1.0, 2.0, 3.0, 4.0]  # 0 was overwritten by 5
    s = buf.sample(200, torch.Generator().manual_seed(0))
    assert set(s["x"].tolist()) == {1.0, 2.0, 3.0, 4.0, 5.0} and s["a"].shape == (200, 2)


def test_dqn_learns_a_bandit_and_updates_its_target():
    torch.manual_seed(0)
    level = DQNLevel(in_dim=2, heads=2, choices=2, hidden=(16,), lr=1e-2)
    gen = torch.Generator().manual_seed(0)
    s = torch.randn(64, 2, generator=gen)
    before = [p.clone() for p in level.target.parameters()]
    for step in range(300):
        a = torch.randint(2, (64, 2), generator=gen)
        # reward 1 for choosing 1 in head 0 and 0 in head 1; no bootstrap (done)
        r = ((a[:, 0] == 1).float() + (a[:, 1] == 0).float()) / 2
        batch = {"s": s, "a": a, "r": r, "s2": s, "done": torch.ones(64), "d": torch.ones(64)}
        level.update(batch, gamma=0.99, target_update=100)
        if step == 98:
            assert all(torch.equal(b, p) for b, p in zip(before, level.target.parameters(), strict=True))
    assert not all(torch.equal(b, p) for b, p in zip(before, level.target.parameters(), strict=True))
    greedy = level.act(s, None, 0.0, gen)
    assert bool((greedy[:, 0] == 1).all()) and bool((greedy[:, 1] == 0).all())
    mask = torch.tensor([[False, True]]).expand(64, 2)
    assert bool((level.act(s, mask, 1.0, gen)[:, 0] == 0).all())  # never an unavailable candidate


@pytest.mark.parametrize("variant", ["sac", "ddpg", "td3"])
def test_gumbel_actor_critics_learn_a_bandit(variant):
    from agcp_mj.rl.gumbel import GumbelActorCritic

    torch.manual_seed(0)
    level = GumbelActorCritic(variant, in_dim=2, heads=2, choices=2, hidden=(32,), lr=3e-3, polyak=0.05)
    gen = torch.Generator().manual_seed(0)
    s = torch.randn(64, 2, generator=gen)
    start = [p.clone() for p in level.critic_targets.parameters()]
    for _ in range(400):
        a = torch.randint(2, (64, 2), generator=gen)
        r = ((a[:, 0] == 1).float() + (a[:, 1] == 0).float()) / 2
        level.update({"s": s, "a": a, "r": r, "s2": s, "done": torch.ones(64), "d": torch.ones(64)}, gamma=0.99)
    greedy = level.act(s, None, 0.0, gen)
    assert (greedy[:, 0] == 1).float().mean() > 0.9 and (greedy[:, 1] == 0).float().mean() > 0.9
    assert not all(torch.equal(a, b) for a, b in zip(start, level.critic_targets.parameters(), strict=True))
    mask = torch.tensor([[False, True]]).expand(64, 2)
    assert bool((level.act(s, mask, 1.0, gen)[:, 0] == 0).all())  # never an unavailable candidate


@pytest.mark.parametrize("algo", ["hdqn", "hsac", "hddpg", "htd3"])
def test_each_off_policy_learner_trains_checkpoints_and_respects_availability(tmp_path, algo):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), EnvCfg(episode_slots=20), num_envs=4, seed=0)
    cfg = OffPolicyCfg(algo=algo, num_envs=4, steps=16, warmup=32, batch_size=16, hidden=(32,), eps_decay=100)
    runner = OffPolicyRunner(env, cfg, seed=0)
    rows = runner.learn(2)
    assert len(rows) == 2 and "low/q_loss" in rows[-1] and "high/q_loss" in rows[-1] and rows[-1]["epsilon"] < 1.0
    assert runner.low_buffer.size == 2 * 16 * 4 and runner.high_buffer.size > 0
    runner.save(tmp_path / "ckpt.pt")
    other = OffPolicyRunner(env, cfg, seed=1)
    other.load(tmp_path / "ckpt.pt")
    obs = env.get_observations()
    a = other.act(obs)
    assert torch.equal(a, runner.act(obs)) and other.iteration == 2
    assert float((a[:, 1:] * (1 - obs["available"])).sum()) == 0.0


def test_agcp_train_and_eval_run_hdqn(tmp_path):
    from agcp_mj.rl.config import EvalCfg, TrainCfg
    from agcp_mj.rl.evaluate import evaluate_policies
    from agcp_mj.rl.train import train_hierarchical

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    env = EnvCfg(episode_slots=20)
    cfg = TrainCfg(algo="hdqn", traces=tmp_path, out=tmp_path / "run", iterations=1, env=env, progress=False,
                   offpolicy=OffPolicyCfg(num_envs=4, steps=8, warmup=16, batch_size=8, hidden=(16,)))  # fmt: skip
    assert len(train_hierarchical(cfg)) == 1
    out = evaluate_policies(EvalCfg(traces=tmp_path, checkpoint=tmp_path / "run" / "last.pt", envs=2, env=env,
                                    policies=("no-coop",)))  # fmt: skip
    assert set(out) == {"hdqn", "no-coop"}
