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

Beside them, not the paper's: ``OraclePolicy``, the best decision of each slot in hindsight (the ceiling),
and ``NoveltyRulePolicy``, a one-line rule on the novelty summary (the floor a learner that reads the state
should clear).
"""

from __future__ import annotations

import torch

from agcp_mj.env.config import POLICIES, EnvCfg
from agcp_mj.env.observations import D_G
from agcp_mj.env.reward import tchebycheff_distance
from agcp_mj.perception.subsets import all_subsets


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


class OraclePolicy:
    """The best decision of each slot in hindsight: it re-plans every slot (k = 1) and takes, of all 2^C
    partner selections, the one whose slot has the smallest Tchebycheff distance (``DecisionCore.score``:
    the trace's AP table, delivered at the selection's latency, with every constraint and the switching
    cost from the previous slot). Greedy over slots (it does not give up one slot for the next), so it is
    the ceiling of per-slot choice, not of planning. Ties go to the lowest subset code. Needs 1 among
    ``EnvCfg.intervals``; on a live source it fuses every subset of every slot."""

    def __init__(self, core):
        if 1 not in core.cfg.intervals:
            raise ValueError(f"the oracle re-plans every slot: EnvCfg.intervals {core.cfg.intervals} lacks 1")
        self.core, self.k_index = core, list(core.cfg.intervals).index(1)
        self.subsets = all_subsets(core.num_candidates, core.device)

    def __call__(self, obs: dict[str, torch.Tensor] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        core = self.core
        lam_ap, lam_l = core.cfg.lambdas
        E = core.num_envs
        best = torch.full((E,), float("inf"), dtype=torch.float64, device=core.device)
        choice = torch.zeros(E, core.num_candidates, dtype=torch.bool, device=core.device)
        for row in self.subsets:
            selection = row.expand(E, -1)
            *_, d_ap, d_l = core.score(selection)
            t = tchebycheff_distance(d_ap, d_l, lam_ap, lam_l)
            better = t < best
            best = torch.where(better, t, best)
            choice = torch.where(better[:, None], selection, choice)
        return torch.full((E,), self.k_index, dtype=torch.long, device=core.device), choice


class NoveltyRulePolicy:
    """Re-plans every slot (k = 1) and takes each available candidate that has at least one confident box
    (score >= ``novelty.CONFIDENT``) matching none of the ego's own: the novelty summary's first entry
    (``EnvCfg.observe_novelty``) above 0 (``entry`` and ``threshold`` pick another entry of
    ``NOVELTY_FEATURES`` or bound). It reads the state only, so it is the floor of what a learner of this env
    should reach; it ignores latency, links and the boxes the ego already has."""

    def __init__(self, cfg: EnvCfg, entry: int = 0, threshold: float = 0.0):
        if not cfg.observe_novelty:
            raise ValueError("the novelty rule reads the novelty summary: needs --env.observe-novelty")
        if 1 not in cfg.intervals:
            raise ValueError(f"the novelty rule re-plans every slot: EnvCfg.intervals {cfg.intervals} lacks 1")
        self.k_index = list(cfg.intervals).index(1)
        self.entry, self.threshold = entry, threshold

    def __call__(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """``obs``: ``DecisionCore.observe``'s G [E, C, 12] and availability [E, C]."""
        novel = obs["G"][..., D_G + self.entry] > self.threshold
        take = novel & obs["available"].bool()
        return torch.full((take.shape[0],), self.k_index, dtype=torch.long, device=take.device), take
