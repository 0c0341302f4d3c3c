"""rsl-rl 5.5.1's PPO trains the attention actor-critic with the masked Bernoulli on a tiny partner-choice
problem with a known optimum: pick exactly the available candidates whose first feature is positive."""

import pytest
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict


class PickTheGoodOnes(VecEnv):
    def __init__(self, num_envs: int = 64, candidates: int = 4, seed: int = 0):
        self.num_envs, self.num_actions, self.max_episode_length = num_envs, candidates, 1
        self.device, self.cfg = torch.device("cpu"), {}
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.gen = torch.Generator().manual_seed(seed)
        self._draw()

    def _draw(self) -> None:
        self.low = torch.randn(self.num_envs, self.num_actions, 3, generator=self.gen)
        self.available = (torch.rand(self.num_envs, self.num_actions, generator=self.gen) < 0.75).float()

    def get_observations(self) -> TensorDict:
        return TensorDict({"low": self.low, "available": self.available}, batch_size=[self.num_envs])

    def step(self, actions: torch.Tensor):
        good = (self.low[..., 0] > 0).float() * self.available
        reward = (actions == good).float().mean(-1)  # 1.0 = the optimum
        self._draw()
        done = torch.ones(self.num_envs, dtype=torch.bool)
        return self.get_observations(), reward, done, {"time_outs": torch.zeros(self.num_envs, dtype=torch.bool)}


@pytest.mark.slow  # about 30 s; the default suite's learner test is test_known_optimum's HPPO-AT
def test_ppo_learns_the_masked_partner_choice(tmp_path):
    torch.manual_seed(0)
    env = PickTheGoodOnes()
    model = {"class_name": "agcp_mj.rl.models:AttentionModel", "hidden": 32, "layers": 1, "heads": 2,
             "dropout": 0.0, "head": "per_candidate", "head_hidden": [32]}  # fmt: skip
    cfg = {
        "num_steps_per_env": 8,
        "save_interval": 1000,
        "obs_groups": {"actor": ["low"], "critic": ["low"]},
        "algorithm": {"class_name": "PPO", "learning_rate": 3e-3, "num_learning_epochs": 4, "num_mini_batches": 4,
                      "entropy_coef": 0.0, "schedule": "fixed"},
        "actor": {**model, "distribution_cfg": {"class_name": "agcp_mj.rl.distributions:BernoulliDistribution"}},
        "critic": model,
    }  # fmt: skip
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")

    def score() -> float:
        policy = runner.get_inference_policy()
        with torch.no_grad():
            total = 0.0
            for _ in range(10):
                _, r, _, _ = env.step(policy(env.get_observations()))
                total += float(r.mean())
        return total / 10

    before = score()
    runner.learn(num_learning_iterations=60)
    after = score()
    assert after > 0.95 and after > before + 0.2, (before, after)
