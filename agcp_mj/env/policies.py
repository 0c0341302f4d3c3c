"""The paper's non-learning policies (Sec. IV-B), batched: given an observation of ``DecisionCore.observe``
they return (interval index [E], partner mask [E, C]).

- No-Coop: never cooperates (k = the smallest interval).
- Full-Coop: every available candidate, every slot (k = 1).
- Frequent-Random: random partners re-drawn every slot (k = 1).
- Infrequent-Random: random partners held for the largest interval (k = 5 by default).
- All-Random: random interval and random partners.
- Fix-All: one fixed interval and one fixed partner set for the whole run.

Random partners are drawn among the available candidates, each with probability 1/2, from the policy's
own generator (seeded).
"""

from __future__ import annotations

import torch

from agcp_mj.env.config import POLICIES, EnvCfg


class FixedRulePolicy:
    """One of ``POLICIES``. ``fix_interval`` and ``fix_partners`` set Fix-All's choice (defaults: the middle
    interval of K and every candidate)."""

    def __init__(
        self,
        name: str,
        cfg: EnvCfg,
        num_candidates: int,
        seed: int = 0,
        fix_interval: int | None = None,
        fix_partners: tuple[bool, ...] | None = None,
    ):
        if name not in POLICIES:
            raise ValueError(f"unknown policy {name!r}; known: {', '.join(POLICIES)}")
        self.name, self.cfg, self.C = name, cfg, num_candidates
        self.generator = torch.Generator().manual_seed(seed)
        K = list(cfg.intervals)
        self.smallest = K.index(min(K))
        self.largest = K.index(max(K))
        self.fix_interval = len(K) // 2 if fix_interval is None else fix_interval
        if not 0 <= self.fix_interval < len(K):
            raise ValueError(f"fix_interval must index EnvCfg.intervals (0..{len(K) - 1}), got {fix_interval}")
        partners = (True,) * num_candidates if fix_partners is None else tuple(fix_partners)
        if len(partners) != num_candidates:
            raise ValueError(f"fix_partners needs {num_candidates} entries, got {len(partners)}")
        self.fix_partners = torch.tensor(partners, dtype=torch.bool)

    def _random_mask(self, available: torch.Tensor) -> torch.Tensor:
        draw = torch.rand(available.shape, generator=self.generator) < 0.5
        return draw.to(available.device) & available

    def __call__(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        available = obs["available"].bool()
        E, dev = available.shape[0], available.device
        index = lambda i: torch.full((E,), i, dtype=torch.long, device=dev)  # noqa: E731
        if self.name == "no-coop":
            return index(self.smallest), torch.zeros_like(available)
        if self.name == "full-coop":
            return index(self.smallest), available.clone()
        if self.name == "frequent-random":
            return index(self.smallest), self._random_mask(available)
        if self.name == "infrequent-random":
            return index(self.largest), self._random_mask(available)
        if self.name == "all-random":
            k = torch.randint(len(self.cfg.intervals), (E,), generator=self.generator).to(dev)
            return k, self._random_mask(available)
        return index(self.fix_interval), self.fix_partners.to(dev).expand(E, -1).clone()
