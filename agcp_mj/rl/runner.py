"""The hierarchical runner: two rsl-rl PPO instances, the high level picking the interval k at its decision
points, the low level the partner mask x at every low-level decision (paper Sec. III-B).

Credit assignment is semi-Markov: a low-level decision covers k slots and its return R^l is discounted
by gamma^k into the next decision's value; a high-level decision covers its P low-level decisions (their
slots) and R^h is discounted by gamma^slots. Each level's advantages come from ``semi_mdp_gae``. The high
level acts only at its decision points, so its transitions are collected per env as they complete and
trained from a storage that holds exactly those (no masked filler samples). Episodes end by time limit:
as rsl-rl does, a time-out adds gamma^duration V(s) of the decision's own state to its reward.
"""

from __future__ import annotations

import types
from pathlib import Path

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.rl.checkpoint import read_policy, save_policy
from agcp_mj.rl.config import (
    HppoTrainCfg,
    high_level_train_cfg,
    low_level_train_cfg,
)
from agcp_mj.rl.distributed import DistInfo, all_agree
from agcp_mj.verbosity import quiet_unless_verbose


def semi_mdp_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    durations: torch.Tensor,
    ends: torch.Tensor,
    next_values: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE over decisions of varying duration, [T, N] each (time along dim 0).

    delta_t = r_t + gamma^{d_t} V_{t+1} (1 - end_t) - V_t and A_t = delta_t + (gamma^{d_t} lam) A_{t+1} (1 - end_t),
    where ``next_values`` [T, N] is V_{t+1} (the next decision's value, or a bootstrap at the rollout's
    end) and ``ends`` marks the last decision of an episode. Returns (advantages, returns = A + V).
    """
    discount = gamma ** durations.to(values.dtype)
    adv = torch.zeros_like(values)
    running = torch.zeros_like(values[0])
    for t in reversed(range(values.shape[0])):
        live = 1.0 - ends[t].to(values.dtype)
        delta = rewards[t] + discount[t] * next_values[t] * live - values[t]
        running = delta + discount[t] * lam * live * running
        adv[t] = running
    return adv, adv + values


def completed_decisions(high: dict, done_high: dict) -> dict:
    """The high-level decisions of a rollout whose periods completed, [M, ...] each: ``obs``, ``action``,
    ``log_prob``, ``value``, ``params`` (the distribution's), ``env`` and ``t`` (where and when each was
    taken) from ``high``; ``reward`` (R^h), ``slots``, ``end`` and ``next_value`` from ``done_high``."""
    index = torch.cat(done_high["index"])
    out = {k: torch.cat(high[k])[index] for k in ("obs", "action", "log_prob", "value", "env", "t")}
    out["params"] = tuple(torch.cat([p[i] for p in high["params"]])[index] for i in range(len(high["params"][0])))
    return out | {k: torch.cat(done_high[k]) for k in ("reward", "slots", "end", "next_value")}


def env_sequences(env_of: torch.Tensor, t_of: torch.Tensor) -> list[torch.Tensor]:
    """Row indices of each env's decisions, in time order."""
    seqs = []
    for e in torch.unique(env_of).tolist():
        rows = torch.nonzero(env_of == e).flatten()
        seqs.append(rows[torch.argsort(t_of[rows])])
    return seqs


class HierarchicalRunner:
    """Trains both levels on an ``AgcpVecEnv`` (its ``num_envs`` envs, ``cfg.low.rollout_fragment_length``
    low-level decisions per env per iteration). With ``dist`` (under torchrun, ``agcp_mj.rl.distributed``)
    each process trains on its own env and the gradients are averaged."""

    def __init__(self, env: AgcpVecEnv, cfg: HppoTrainCfg, device: str = "cpu", dist: DistInfo | None = None):
        self.env, self.cfg, self.device = env, cfg, device
        self.dist = dist or DistInfo()
        obs = env.get_observations()
        N, C, K = env.num_envs, env.num_candidates, len(env.cfg.intervals)
        self.steps = cfg.low.rollout_fragment_length
        if cfg.fix_interval is not None and not 0 <= cfg.fix_interval < K:
            raise ValueError(f"fix_interval must index EnvCfg.intervals (0..{K - 1}), got {cfg.fix_interval}")
        multi = self.dist.rsl_rl_cfg()
        low_cfg = {**low_level_train_cfg(cfg.low, cfg.attention, cfg.low_model), "multi_gpu": multi}
        high_cfg = {**high_level_train_cfg(cfg.high, cfg.high_net, K), "multi_gpu": multi}
        low_cfg["num_steps_per_env"] = self.steps
        with quiet_unless_verbose():  # rsl-rl prints every network it builds
            self.low = PPO.construct_algorithm(obs, types.SimpleNamespace(num_envs=N, num_actions=C), low_cfg, device)
            self.high = PPO.construct_algorithm(obs, types.SimpleNamespace(num_envs=N, num_actions=1), high_cfg, device)
        self.high_batches = high_cfg["algorithm"]["num_mini_batches"]
        if self.dist.enabled:  # every process starts from rank 0's weights
            self.low.broadcast_parameters()
            self.high.broadcast_parameters()
        self.iteration = 0
        self.planned_iterations = 0
        """The run's length, for the ``linear`` learning-rate schedule (``agcp_mj.rl.train`` sets it)."""
        self.history: list[dict[str, float]] = []

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def _rollout(self) -> tuple[dict, dict, torch.Tensor, dict]:
        """(high-level decisions opened, high-level periods completed, low-level decision durations [T, N],
        sums of the logged quantities) of one rollout; the low level's transitions go to its storage."""
        env, N, T = self.env, self.env.num_envs, self.steps
        obs = env.get_observations()
        held = torch.zeros(N, 1, device=self.device)
        high = {"obs": [], "action": [], "log_prob": [], "value": [], "params": [], "env": [], "t": []}
        pending = torch.full((N,), -1, dtype=torch.long)  # index into high[...] of each env's open decision
        reward_acc = torch.zeros(N, device=self.device)
        slot_acc = torch.zeros(N, device=self.device)
        done_high = {"index": [], "reward": [], "slots": [], "end": [], "next_value": []}
        durations = torch.zeros(T, N, device=self.device)
        sums = {"reward": 0.0, "slots": 0.0, "ap": 0.0, "latency_ms": 0.0, "tchebycheff": 0.0}
        for t in range(T):
            turn = obs["high_turn"][:, 0] > 0.5
            if self.cfg.fix_interval is not None:  # Fix-Frequency: no high-level decisions to learn
                turn = torch.zeros_like(turn)
                held[:] = float(self.cfg.fix_interval)
            k = self.high.actor(obs, stochastic_output=True)
            k_value = self.high.critic(obs)
            if turn.any():
                k_log_prob = self.high.actor.get_output_log_prob(k)
                params = self.high.actor.output_distribution_params
                ids = torch.nonzero(turn).flatten()
                for key, value in (("obs", obs[ids]), ("action", k[ids]), ("log_prob", k_log_prob[ids]),
                                   ("value", k_value[ids]), ("params", tuple(p[ids] for p in params))):  # fmt: skip
                    high[key].append(value)
                base = sum(len(e) for e in high["env"])
                pending[ids.cpu()] = torch.arange(base, base + len(ids))
                high["env"].append(ids)
                high["t"].append(torch.full_like(ids, t))
                held[ids] = k[ids]
            x = self.low.act(obs)
            next_obs, reward, done, extras = env.step(torch.cat([held, x], dim=1))
            slots = extras["slots"].to(self.device).float()
            durations[t] = slots
            self.low.transition.rewards = reward.clone().to(self.device)
            self.low.transition.dones = done.to(self.device)
            # a time-out bootstraps with the decision's own value, discounted over its slots (as rsl-rl does)
            timeout = extras["time_outs"].to(self.device).float()
            self.low.transition.rewards += (self.cfg.low.gamma**slots) * self.low.transition.values[:, 0] * timeout
            self.low.storage.add_transition(self.low.transition)
            self.low.transition.clear()
            reward_acc += reward.to(self.device)
            slot_acc += slots
            finished = extras["high_done"].to(self.device)
            # a period that began in an earlier rollout has no decision recorded here: its sample is dropped
            opened = (pending >= 0).to(self.device)
            if (finished & ~opened).any():
                gone = torch.nonzero(finished & ~opened).flatten()
                reward_acc[gone] = 0.0
                slot_acc[gone] = 0.0
            finished = finished & opened
            if finished.any():
                ids = torch.nonzero(finished).flatten()
                next_v = self.high.critic(next_obs)[ids, 0]
                done_high["index"].append(pending[ids.cpu()].clone())
                done_high["reward"].append(reward_acc[ids].clone())
                done_high["slots"].append(slot_acc[ids].clone())
                done_high["end"].append(done[ids].to(self.device).clone())
                done_high["next_value"].append(next_v)
                pending[ids.cpu()] = -1
                reward_acc[ids] = 0.0
                slot_acc[ids] = 0.0
            log = extras["log"]
            sums["reward"] += float(reward.sum())
            sums["slots"] += float(slots.sum())
            for key, name in (("ap", "Env/ap"), ("latency_ms", "Env/latency_ms"), ("tchebycheff", "Env/tchebycheff")):
                sums[key] += log[name] * float(slots.sum())
            obs = next_obs
        self._last_obs = obs
        return high, done_high, durations, sums

    # ------------------------------------------------------------------ updates
    def _update_low(self, durations: torch.Tensor) -> dict[str, float]:
        st, cfg = self.low.storage, self.cfg.low
        last = self.low.critic(self._last_obs).detach()[:, 0]
        values = st.values[..., 0]
        next_values = torch.cat([values[1:], last[None]], dim=0)
        adv, ret = semi_mdp_gae(st.rewards[..., 0], values, durations, st.dones[..., 0].bool(), next_values,
                                cfg.gamma, cfg.lam)  # fmt: skip
        st.returns[..., 0] = ret
        st.advantages[..., 0] = (adv - adv.mean()) / (adv.std() + 1e-8)
        losses = self.low.update()
        self.low.storage.clear()
        return losses

    def _update_high(self, high: dict, done_high: dict) -> dict[str, float] | None:
        enough = bool(done_high["index"]) and sum(len(i) for i in done_high["index"]) >= self.high_batches
        if not all_agree(enough, self.dist, self.device):  # all processes update together, or none does
            return None
        d = completed_decisions(high, done_high)
        obs, value, slots, end = d["obs"], d["value"][:, 0], d["slots"], d["end"]
        cfg = self.cfg.high
        reward = d["reward"] + (cfg.gamma**slots) * value * end.float()  # time-out bootstrap
        # each env's completed decisions in time order: the next decision's value is its bootstrap
        M = len(value)
        adv = torch.zeros(M, device=self.device)
        for rows in env_sequences(d["env"], d["t"]):
            a, _ = semi_mdp_gae(reward[rows][:, None], value[rows][:, None], slots[rows][:, None],
                                end[rows][:, None], d["next_value"][rows][:, None], cfg.gamma, cfg.lam)  # fmt: skip
            adv[rows] = a[:, 0]
        st = RolloutStorage("rl", M, 1, obs, [1], self.device)
        st.observations[0] = obs
        st.actions[0] = d["action"]
        st.values[0, :, 0] = value
        st.actions_log_prob[0, :, 0] = d["log_prob"]
        st.distribution_params = tuple(p[None] for p in d["params"])
        st.returns[0, :, 0] = adv + value
        st.advantages[0, :, 0] = (adv - adv.mean()) / (adv.std() + 1e-8)
        st.step = 1
        self.high.storage = st
        return self.high.update()

    def _schedule_rates(self) -> None:
        """Sets both levels' learning rates for this iteration under the ``linear`` schedule."""
        for algo, cfg in ((self.low, self.cfg.low), (self.high, self.cfg.high)):
            if cfg.schedule != "linear":
                continue
            if self.planned_iterations < 1:
                raise ValueError("the linear learning-rate schedule needs the run's length: set planned_iterations")
            algo.learning_rate = cfg.rate_at(self.iteration, self.planned_iterations)
            for group in algo.optimizer.param_groups:
                group["lr"] = algo.learning_rate

    def learn(self, iterations: int, log_every: int = 1) -> list[dict[str, float]]:
        """Runs ``iterations`` rollouts and updates; returns per-iteration statistics (also kept in
        ``history``): mean slot reward, AP, latency (ms), Tchebycheff distance, high-level decisions."""
        for _ in range(iterations):
            self._schedule_rates()
            self.low.train_mode()
            self.high.train_mode()
            high, done_high, durations, sums = self._rollout()
            low_losses = self._update_low(durations)
            high_losses = None if self.cfg.fix_interval is not None else self._update_high(high, done_high)
            s = max(sums["slots"], 1.0)
            row = {
                "iteration": self.iteration,
                "reward_per_slot": sums["reward"] / s,
                "ap": sums["ap"] / s,
                "latency_ms": sums["latency_ms"] / s,
                "tchebycheff": sums["tchebycheff"] / s,
                "high_decisions": float(sum(len(i) for i in done_high["index"])),
                **{f"low/{k}": float(v) for k, v in (low_losses or {}).items()},
                **{f"high/{k}": float(v) for k, v in (high_losses or {}).items()},
            }
            self.history.append(row)
            self.iteration += 1
            if log_every and self.iteration % log_every == 0:
                print(
                    f"[{self.cfg.learner}] it {row['iteration']:4d}  reward/slot {row['reward_per_slot']:+.4f}"
                    f"  AP {row['ap']:.3f}"
                    f"  latency {row['latency_ms']:6.2f} ms  T {row['tchebycheff']:.3f}",
                    flush=True,
                )
        return self.history

    def save(self, path: str | Path, **extra: object) -> None:
        """Both levels, the iteration and ``extra`` (e.g. the env's state) as a policy checkpoint."""
        save_policy(path, self.cfg, self.env.cfg, low=self.low.save(), high=self.high.save(), iteration=self.iteration,
                    **extra)  # fmt: skip

    def load(self, path: str | Path) -> dict:
        """Restores both levels and the iteration; returns the whole checkpoint."""
        ckpt = read_policy(path, self.device)
        self.low.load(ckpt["low"], None, True)
        self.high.load(ckpt["high"], None, True)
        self.iteration = int(ckpt["iteration"])
        return ckpt

    @torch.no_grad()
    def act(self, obs: TensorDict) -> torch.Tensor:
        """Deterministic actions [N, 1 + C] (interval index, mask) for evaluation (models in eval mode: no
        dropout)."""
        self.low.eval_mode()
        self.high.eval_mode()
        k = self.high.actor(obs)
        if self.cfg.fix_interval is not None:
            k = torch.full_like(k, float(self.cfg.fix_interval))
        return torch.cat([k, self.low.actor(obs)], dim=1)
