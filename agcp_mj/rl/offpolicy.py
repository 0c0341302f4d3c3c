"""The hierarchical off-policy learners of the paper's Table III, sharing one runner: replay buffers
at both levels, the env interface, masking and metrics of the PPO runner.

- HDQN: a DQN high level over K and a factorized DQN low level (one pair of Q values per candidate,
  Q(s, x) = mean_c Q_c(s, x_c)), double-DQN targets, Huber loss, hard target updates, epsilon-greedy.
- HSAC, HDDPG, HTD3: Gumbel-Softmax actor-critics at both levels (``agcp_mj.rl.gumbel``); SAC explores by
  sampling its policy, DDPG and TD3 epsilon-greedily.

Transitions are decisions: a low-level one covers k slots (reward R^l, discount gamma^k), a high-level one
its period (R^h, gamma^slots). An episode's end is terminal (episodes are a fixed 100 slots: the objective is
finite-horizon); the observation after it is the next episode's first and is not bootstrapped from.
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import nn

from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.rl.checkpoint import read_policy, save_policy
from agcp_mj.rl.config import OffPolicyCfg
from agcp_mj.rl.distributions import epsilon_greedy, mask_selection
from agcp_mj.rl.gumbel import GumbelActorCritic
from agcp_mj.rl.models import mlp


class ReplayBuffer:
    """A circular buffer of transitions (a dict of tensors, first dimension the capacity)."""

    def __init__(self, capacity: int, device: str | torch.device = "cpu"):
        self.capacity, self.device = capacity, torch.device(device)
        self.data: dict[str, torch.Tensor] = {}
        self.size = self.cursor = 0

    def add(self, batch: dict[str, torch.Tensor]) -> None:
        n = len(next(iter(batch.values())))
        if n == 0:
            return
        if not self.data:
            self.data = {k: torch.zeros(self.capacity, *v.shape[1:], dtype=v.dtype, device=self.device)
                         for k, v in batch.items()}  # fmt: skip
        idx = (self.cursor + torch.arange(n, device=self.device)) % self.capacity
        for k, v in batch.items():
            self.data[k][idx] = v.to(self.device, self.data[k].dtype)
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        idx = torch.randint(self.size, (n,), generator=generator).to(self.device)
        return {k: v[idx] for k, v in self.data.items()}


class DQNLevel(nn.Module):
    """One level's Q network: ``heads`` x ``choices`` Q values; a factorized DQN averages its heads' values.

    The high level has one head over K; the low level one head per candidate over {0, 1}, with selecting an
    unavailable candidate masked."""

    def __init__(self, in_dim: int, heads: int, choices: int, hidden: tuple[int, ...], lr: float):
        super().__init__()
        self.heads, self.choices = heads, choices
        self.q = mlp([in_dim, *hidden, heads * choices])
        self.target = copy.deepcopy(self.q).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=lr)
        self.updates = 0

    def values(self, net: nn.Module, s: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return mask_selection(net(s).view(len(s), self.heads, self.choices), mask)

    @torch.no_grad()
    def act(self, s: torch.Tensor, mask: torch.Tensor | None, eps: float, gen: torch.Generator) -> torch.Tensor:
        """Choices [N, heads] (long), epsilon-greedy per head (random choices respect the mask)."""
        return epsilon_greedy(self.values(self.q, s, mask).argmax(-1), mask, eps, self.choices, gen)

    def optimizers(self) -> list[torch.optim.Optimizer]:
        return [self.optimizer]

    def update(self, b: dict[str, torch.Tensor], gamma: float, target_update: int) -> float:
        q = self.values(self.q, b["s"], b.get("mask"))
        q_sa = q.gather(-1, b["a"][..., None])[..., 0].mean(-1)
        with torch.no_grad():
            best = self.values(self.q, b["s2"], b.get("mask2")).argmax(-1, keepdim=True)  # double DQN
            q2 = self.values(self.target, b["s2"], b.get("mask2")).gather(-1, best)[..., 0].mean(-1)
            y = b["r"] + (gamma ** b["d"]) * (1.0 - b["done"]) * q2
        loss = nn.functional.smooth_l1_loss(q_sa, y)
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.q.parameters(), 10.0)
        self.optimizer.step()
        self.updates += 1
        if target_update and self.updates % target_update == 0:
            self.target.load_state_dict(self.q.state_dict())
        return float(loss.detach())


class OffPolicyRunner:
    """Trains both levels of an off-policy learner on an ``AgcpVecEnv``; the interface of
    ``HierarchicalRunner`` (``learn``, ``save``, ``load``, ``act``, ``history``)."""

    def __init__(self, env: AgcpVecEnv, cfg: OffPolicyCfg, device: str = "cpu", dist=None, seed: int = 0):
        if dist is not None and dist.enabled:
            raise ValueError("the off-policy learners do not run data-parallel (torchrun)")
        self.env, self.cfg, self.device = env, cfg, device
        obs = env.get_observations()
        C, K = env.num_candidates, len(env.cfg.intervals)
        self.C, self.K = C, K
        self.low = self._level(obs["low"][0].numel(), C, 2).to(device)
        self.high = self._level(obs["high"].shape[-1], 1, K).to(device)
        self.low_buffer = ReplayBuffer(cfg.buffer_size, device)
        self.high_buffer = ReplayBuffer(cfg.high_buffer_size, device)
        self.generator = torch.Generator().manual_seed(seed)
        self.decisions = 0
        self.iteration = 0
        self.history: list[dict[str, float]] = []
        self._obs = obs
        N = env.num_envs
        self._held = torch.zeros(N, dtype=torch.long, device=device)
        self._pending = {"s": torch.zeros(N, obs["high"].shape[-1], device=device),
                         "a": torch.zeros(N, 1, dtype=torch.long, device=device)}  # fmt: skip
        self._open = torch.zeros(N, dtype=torch.bool, device=device)
        self._acc = torch.zeros(N, device=device)
        self._slots = torch.zeros(N, device=device)

    def _level(self, in_dim: int, heads: int, choices: int) -> nn.Module:
        c = self.cfg
        if c.algo == "hdqn":
            return DQNLevel(in_dim, heads, choices, c.hidden, c.learning_rate)
        return GumbelActorCritic(c.algo[1:], in_dim, heads, choices, c.hidden, c.learning_rate)

    @property
    def explore(self) -> float:
        """Exploration of the next decisions: epsilon, or 1 for HSAC (it samples its policy)."""
        return 1.0 if self.cfg.algo == "hsac" else self.epsilon

    @property
    def epsilon(self) -> float:
        c = self.cfg
        frac = min(self.decisions / c.eps_decay, 1.0)
        return c.eps_start + frac * (c.eps_end - c.eps_start)

    def _low_in(self, obs: TensorDict) -> tuple[torch.Tensor, torch.Tensor]:
        return obs["low"].flatten(1).to(self.device), obs["available"].to(self.device) > 0.5

    def learn(self, iterations: int, log_every: int = 0) -> list[dict[str, float]]:
        cfg, env = self.cfg, self.env
        for _ in range(iterations):
            sums = {"reward": 0.0, "slots": 0.0, "ap": 0.0, "latency_ms": 0.0, "tchebycheff": 0.0}
            losses = {"low/q_loss": [], "high/q_loss": []}
            high_count = 0
            obs = self._obs
            for _ in range(cfg.steps):
                eps = self.explore
                turn = (obs["high_turn"][:, 0] > 0.5).to(self.device)
                s_high = obs["high"].to(self.device)
                k = self.high.act(s_high, None, eps, self.generator)[:, 0]
                self._held = torch.where(turn, k, self._held)
                self._pending["s"][turn] = s_high[turn]
                self._pending["a"][turn, 0] = k[turn]
                self._open |= turn
                s_low, mask = self._low_in(obs)
                x = self.low.act(s_low, mask, eps, self.generator)
                action = torch.cat([self._held[:, None].float(), x.float()], dim=1)
                nxt, reward, done, extras = env.step(action)
                slots = extras["slots"].to(self.device).float()
                reward, done = reward.to(self.device), done.to(self.device)
                s2, mask2 = self._low_in(nxt)
                self.low_buffer.add({"s": s_low, "mask": mask, "a": x, "r": reward, "s2": s2, "mask2": mask2,
                                     "done": done.float(), "d": slots})  # fmt: skip
                self._acc += reward
                self._slots += slots
                finished = extras["high_done"].to(self.device) & self._open
                if finished.any():
                    ids = torch.nonzero(finished).flatten()
                    self.high_buffer.add({"s": self._pending["s"][ids], "a": self._pending["a"][ids],
                                          "r": self._acc[ids], "s2": nxt["high"].to(self.device)[ids],
                                          "done": done[ids].float(), "d": self._slots[ids]})  # fmt: skip
                    high_count += len(ids)
                ended = extras["high_done"].to(self.device)
                self._acc[ended], self._slots[ended], self._open[ended] = 0.0, 0.0, False
                self.decisions += env.num_envs
                for _ in range(cfg.updates_per_step):
                    if self.low_buffer.size >= max(cfg.warmup, cfg.batch_size):
                        b = self.low_buffer.sample(cfg.batch_size, self.generator)
                        losses["low/q_loss"].append(self.low.update(b, cfg.gamma, cfg.target_update))
                    if self.high_buffer.size >= max(cfg.warmup // 8, cfg.batch_size):
                        b = self.high_buffer.sample(cfg.batch_size, self.generator)
                        losses["high/q_loss"].append(self.high.update(b, cfg.gamma, cfg.target_update))
                log = extras["log"]
                n_slots = float(slots.sum())
                sums["reward"] += float(reward.sum())
                sums["slots"] += n_slots
                for key, name in (("ap", "Env/ap"), ("latency_ms", "Env/latency_ms"),
                                  ("tchebycheff", "Env/tchebycheff")):  # fmt: skip
                    sums[key] += log[name] * n_slots
                obs = nxt
            self._obs = obs
            s = max(sums["slots"], 1.0)
            row = {"iteration": self.iteration, "reward_per_slot": sums["reward"] / s, "ap": sums["ap"] / s,
                   "latency_ms": sums["latency_ms"] / s, "tchebycheff": sums["tchebycheff"] / s,
                   "high_decisions": float(high_count), "epsilon": self.epsilon,
                   **{k: sum(v) / len(v) for k, v in losses.items() if v}}  # fmt: skip
            self.history.append(row)
            self.iteration += 1
            if log_every and self.iteration % log_every == 0:
                print(f"[{cfg.algo}] it {row['iteration']:4d}  T {row['tchebycheff']:.3f}  eps {self.epsilon:.2f}")
        return self.history

    def save(self, path: str | Path, **extra: object) -> None:
        """Both levels, their optimizers, the counters and ``extra`` as a policy checkpoint (not the replay
        buffers: a resumed run refills them)."""
        optimizers = [o.state_dict() for level in (self.low, self.high) for o in level.optimizers()]
        save_policy(path, self.cfg, self.env.cfg, low=self.low.state_dict(), high=self.high.state_dict(),
                    iteration=self.iteration, decisions=self.decisions, optimizers=optimizers, **extra)  # fmt: skip

    def load(self, path: str | Path) -> dict:
        """Restores both levels, their optimizers and the counters; returns the whole checkpoint."""
        ckpt = read_policy(path, self.device)
        self.low.load_state_dict(ckpt["low"])
        self.high.load_state_dict(ckpt["high"])
        optimizers = [o for level in (self.low, self.high) for o in level.optimizers()]
        for o, state in zip(optimizers, ckpt["optimizers"], strict=True):
            o.load_state_dict(state)
        self.iteration, self.decisions = int(ckpt["iteration"]), int(ckpt["decisions"])
        return ckpt

    @torch.no_grad()
    def act(self, obs: TensorDict) -> torch.Tensor:
        """Greedy actions [N, 1 + C] (interval index, mask)."""
        k = self.high.act(obs["high"].to(self.device), None, 0.0, self.generator)
        s_low, mask = self._low_in(obs)
        return torch.cat([k.float(), self.low.act(s_low, mask, 0.0, self.generator).float()], dim=1)
