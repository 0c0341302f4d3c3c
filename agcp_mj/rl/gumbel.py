"""One level of HSAC, HDDPG or HTD3 (paper Sec. IV-B): "since both the persistence-interval and
collaborator-selection actions are intrinsically discrete, their actors output relaxed categorical
distributions through the Gumbel-Softmax reparameterization, and transitions are reused from a replay
buffer for value-function updates".

The actor gives logits [heads, choices] (the high level: 1 head over K; the low level: one head per
candidate over {0, 1}, selecting an unavailable candidate masked); the critics read the state and the
action as concatenated one-hots. The actor's gradient flows through straight-through Gumbel-Softmax samples
(``hard=True``: the critic sees one-hot actions, the gradient is the relaxed one's).

- ``ddpg``: one critic and its target; actor and critic targets by Polyak averaging; the target action is
  the target actor's Gumbel sample; a small L2 penalty on the actor's logits (``logit_reg``, as MADDPG's
  discrete actors have) keeps the softmax from saturating, where the straight-through gradient vanishes
  (also for ``td3``).
- ``td3``: twin critics (the minimum in the target), target-policy smoothing (a Gumbel sample at a higher
  temperature ``td3_noise_tau``), actor and target updates every ``policy_delay`` critic updates.
- ``sac``: twin critics, an entropy bonus alpha (tuned towards a target entropy of ``entropy_frac`` x the
  uniform policy's), the target action sampled from the current actor.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import nn

from agcp_mj.rl.distributions import epsilon_greedy, mask_selection
from agcp_mj.rl.models import mlp

VARIANTS = ("sac", "ddpg", "td3")


class GumbelActorCritic(nn.Module):
    """Actor, critic(s) and targets of one level; ``act`` and ``update`` as ``DQNLevel``'s."""

    def __init__(self, variant: str, in_dim: int, heads: int, choices: int, hidden: tuple[int, ...], lr: float,
                 polyak: float = 0.005, policy_delay: int = 2, td3_noise_tau: float = 2.0,
                 entropy_frac: float = 0.3, logit_reg: float = 1e-3):  # fmt: skip
        super().__init__()
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        self.variant, self.heads, self.choices = variant, heads, choices
        self.polyak, self.policy_delay, self.td3_noise_tau = polyak, policy_delay, td3_noise_tau
        self.logit_reg = logit_reg
        self.actor = mlp([in_dim, *hidden, heads * choices])
        n_critics = 1 if variant == "ddpg" else 2
        self.critics = nn.ModuleList([mlp([in_dim + heads * choices, *hidden, 1]) for _ in range(n_critics)])
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_targets = copy.deepcopy(self.critics).requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(0.1)), requires_grad=variant == "sac")
        self.target_entropy = entropy_frac * heads * math.log(choices)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=lr)
        self.updates = 0

    def logits(self, net: nn.Module, s: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        return mask_selection(net(s).view(len(s), self.heads, self.choices), mask)

    def q(self, critic: nn.Module, s: torch.Tensor, onehot: torch.Tensor) -> torch.Tensor:
        return critic(torch.cat([s, onehot.flatten(1)], dim=1))[:, 0]

    @torch.no_grad()
    def act(self, s: torch.Tensor, mask: torch.Tensor | None, explore: float, gen: torch.Generator) -> torch.Tensor:
        """Choices [N, heads]: greedy when ``explore`` is 0; else SAC samples its policy and DDPG / TD3 take a
        random (allowed) choice per head with probability ``explore``."""
        logits = self.logits(self.actor, s, mask)
        a = logits.argmax(-1)
        if explore <= 0:
            return a
        if self.variant == "sac":
            flat = torch.softmax(logits, -1).reshape(-1, self.choices).cpu()
            return torch.multinomial(flat, 1, generator=gen).view(a.shape).to(a.device)
        return epsilon_greedy(a, mask, explore, self.choices, gen)

    def update(self, b: dict[str, torch.Tensor], gamma: float, target_update: int = 0) -> float:
        s, s2, mask, mask2 = b["s"], b["s2"], b.get("mask"), b.get("mask2")
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            if self.variant == "sac":
                logits2 = self.logits(self.actor, s2, mask2)
                a2 = nn.functional.gumbel_softmax(logits2, hard=True)
                logp2 = (torch.log_softmax(logits2, -1) * a2).sum((-1, -2))
            else:
                tau = self.td3_noise_tau if self.variant == "td3" else 1.0
                a2 = nn.functional.gumbel_softmax(self.logits(self.actor_target, s2, mask2), tau=tau, hard=True)
                logp2 = torch.zeros(len(s2), device=s2.device)
            q2 = torch.stack([self.q(c, s2, a2) for c in self.critic_targets]).min(0).values
            y = b["r"] + (gamma ** b["d"]) * (1.0 - b["done"]) * (q2 - alpha * logp2)
        onehot = nn.functional.one_hot(b["a"], self.choices).float()
        critic_loss = sum(nn.functional.mse_loss(self.q(c, s, onehot), y) for c in self.critics)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        nn.utils.clip_grad_norm_(self.critics.parameters(), 10.0)
        self.critic_opt.step()
        self.updates += 1
        if self.variant != "td3" or self.updates % self.policy_delay == 0:
            logits = self.logits(self.actor, s, mask)
            relaxed = nn.functional.gumbel_softmax(logits, hard=True)
            qs = torch.stack([self.q(c, s, relaxed) for c in self.critics])
            q = qs.min(0).values if self.variant == "sac" else qs[0]
            logp = (torch.log_softmax(logits, -1) * relaxed).sum((-1, -2))
            if self.variant == "sac":
                actor_loss = (alpha * logp - q).mean()
            else:  # a small penalty on the logits keeps the softmax from saturating (MADDPG's remedy)
                actor_loss = -q.mean() + self.logit_reg * (self.actor(s) ** 2).mean()
            self.actor_opt.zero_grad()
            actor_loss.backward()
            nn.utils.clip_grad_norm_(self.actor.parameters(), 10.0)
            self.actor_opt.step()
            if self.variant == "sac":
                entropy = -(torch.softmax(logits, -1) * torch.log_softmax(logits, -1)).sum((-1, -2)).detach()
                alpha_loss = (self.log_alpha * (entropy - self.target_entropy)).mean()
                self.alpha_opt.zero_grad()
                alpha_loss.backward()
                self.alpha_opt.step()
            self._soft_update()
        return float(critic_loss.detach())

    @torch.no_grad()
    def _soft_update(self) -> None:
        for target, online in ((self.actor_target, self.actor), (self.critic_targets, self.critics)):
            for t, o in zip(target.parameters(), online.parameters(), strict=True):
                t.mul_(1.0 - self.polyak).add_(self.polyak * o)

    def optimizers(self) -> list[torch.optim.Optimizer]:
        return [self.actor_opt, self.critic_opt, self.alpha_opt]
