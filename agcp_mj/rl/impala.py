"""HIMPALA (paper Sec. IV-B): "a hierarchical version of IMPALA with V-trace, using feed-forward MLPs for
both policy layers". It collects the same rollouts as the PPO runner (the policy at rollout time is the
behaviour policy mu) and replaces PPO's clipped objective by IMPALA's V-trace actor-critic loss, in
``epochs`` full-batch steps per level and iteration, the V-trace targets recomputed before each (the
correction the importance weights make grows as the policy moves away from mu). Semi-Markov: a decision's
discount is gamma^duration, as in ``semi_mdp_gae``.
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO
from tensordict import TensorDict
from torch import nn

from agcp_mj.rl.runner import HierarchicalRunner, completed_decisions, env_sequences


def vtrace(
    log_ratio: torch.Tensor,
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    durations: torch.Tensor,
    ends: torch.Tensor,
    gamma: float,
    rho_bar: float = 1.0,
    c_bar: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """V-trace targets (Espeholt et al. 2018, Eq. 1, with per-decision discounts gamma^{d_t}), [T, N] each,
    time along dim 0: rho_t = min(rho_bar, pi/mu), c_t = min(c_bar, pi/mu),
    delta_t = rho_t (r_t + gamma^{d_t} V_{t+1} (1 - end_t) - V_t),
    v_t = V_t + delta_t + gamma^{d_t} c_t (1 - end_t) (v_{t+1} - V_{t+1}), where ``next_values`` [T, N] is
    V_{t+1} = V(s_{t+1}) and v_{t+1} - V_{t+1} is 0 beyond the data (the bootstrap). Returns (v [T, N],
    policy-gradient advantages rho_t (r_t + gamma^{d_t} v_{t+1} - V_t))."""
    ratio = log_ratio.exp()
    rho, c = torch.clamp(ratio, max=rho_bar), torch.clamp(ratio, max=c_bar)
    live = 1.0 - ends.to(values.dtype)
    discount = gamma ** durations.to(values.dtype) * live
    delta = rho * (rewards + discount * next_values - values)
    v, v_next = torch.zeros_like(values), torch.zeros_like(values)
    carry = torch.zeros_like(values[0])  # v_{t+1} - V_{t+1}
    for t in reversed(range(values.shape[0])):
        v_next[t] = next_values[t] + carry
        carry = delta[t] + discount[t] * c[t] * carry
        v[t] = values[t] + carry
    adv = rho * (rewards + discount * v_next - values)
    return v, adv


class ImpalaRunner(HierarchicalRunner):
    """``HierarchicalRunner`` with V-trace updates instead of PPO's (``HppoTrainCfg.objective = "vtrace"``)."""

    def _vtrace_step(self, ppo: PPO, obs, actions, old_log_prob, rewards, durations, ends, last_obs,
                     gamma: float) -> dict[str, float]:  # fmt: skip
        """One full-batch step of ``ppo``'s actor and critic on time-major [T, N] decisions."""
        T, N = rewards.shape
        flat = obs.flatten(0, 1) if isinstance(obs, TensorDict) else obs
        ppo.actor(flat, stochastic_output=True)
        log_prob = ppo.actor.get_output_log_prob(actions.flatten(0, 1)).view(T, N)
        entropy = ppo.actor.output_entropy.view(T, N)
        values = ppo.critic(flat)[:, 0].view(T, N)
        with torch.no_grad():
            last = ppo.critic(last_obs)[:, 0] if last_obs is not None else torch.zeros(N, device=values.device)
            next_values = torch.cat([values[1:].detach(), last[None]], dim=0)
            v, adv = vtrace(log_prob.detach() - old_log_prob, rewards, values.detach(), next_values, durations,
                            ends, gamma)  # fmt: skip
        policy_loss = -(adv * log_prob).mean()
        value_loss = 0.5 * ((v - values) ** 2).mean()
        loss = policy_loss + ppo.value_loss_coef * value_loss - ppo.entropy_coef * entropy.mean()
        ppo.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(ppo.actor.parameters(), ppo.max_grad_norm)
        nn.utils.clip_grad_norm_(ppo.critic.parameters(), ppo.max_grad_norm)
        ppo.optimizer.step()
        return {
            "surrogate": float(policy_loss.detach()),
            "value_function": float(value_loss.detach()),
            "entropy": float(entropy.mean().detach()),
        }

    def _update_low(self, durations: torch.Tensor) -> dict[str, float]:
        st, cfg = self.low.storage, self.cfg.low
        out = {}
        for _ in range(cfg.num_learning_epochs):
            out = self._vtrace_step(self.low, st.observations, st.actions, st.actions_log_prob[..., 0],
                                    st.rewards[..., 0], durations, st.dones[..., 0].bool(), self._last_obs,
                                    cfg.gamma)  # fmt: skip
        st.clear()
        return out

    def _update_high(self, high: dict, done_high: dict) -> dict[str, float] | None:
        if not done_high["index"]:
            return None
        d = completed_decisions(high, done_high)
        obs, action, log_prob = d["obs"], d["action"], d["log_prob"]
        reward, slots, end, next_value = d["reward"], d["slots"], d["end"], d["next_value"]
        # one column per env, its completed decisions in time order, padded at the end (as episode ends)
        rows = env_sequences(d["env"], d["t"])
        T = max(len(r) for r in rows)
        pad = torch.full((T, len(rows)), -1, dtype=torch.long, device=reward.device)
        for j, r in enumerate(rows):
            pad[: len(r), j] = r
        valid = pad >= 0
        safe = torch.where(valid, pad, torch.zeros_like(pad))
        cfg, out = self.cfg.high, None
        for _ in range(cfg.num_learning_epochs):
            self.high.actor(obs, stochastic_output=True)
            lp = self.high.actor.get_output_log_prob(action)
            ent = self.high.actor.output_entropy
            val = self.high.critic(obs)[:, 0]
            m = valid.float()
            with torch.no_grad():
                # V(s_{t+1}): the next decision's current value where it is in this batch, else the value
                # stored when the decision completed; padding contributes nothing (zeros, marked as ends)
                values = val.detach()[safe] * m
                following = torch.cat([valid[1:], torch.zeros_like(valid[:1])])
                nv = torch.where(following, torch.cat([values[1:], values[:1]]), next_value[safe]) * m
                v, adv = vtrace((lp.detach() - log_prob)[safe] * m, reward[safe] * m, values, nv, slots[safe],
                                end[safe] | ~valid, cfg.gamma)  # fmt: skip
            policy_loss = -(adv * lp[safe] * m).sum() / m.sum()
            value_loss = 0.5 * (((v - val[safe]) ** 2) * m).sum() / m.sum()
            loss = policy_loss + self.high.value_loss_coef * value_loss - self.high.entropy_coef * ent.mean()
            self.high.optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(self.high.actor.parameters(), self.high.max_grad_norm)
            nn.utils.clip_grad_norm_(self.high.critic.parameters(), self.high.max_grad_norm)
            self.high.optimizer.step()
            out = {"surrogate": float(policy_loss.detach()), "value_function": float(value_loss.detach())}
        return out
