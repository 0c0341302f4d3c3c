"""The rows of the paper's Tables III-V (``Cell``) and the statistics each row reports."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from agcp_mj.env.config import NOVELTY_RULE, ORACLE, EnvCfg
from agcp_mj.rl.config import ALGOS, ALL_TYPES, ReproduceCfg

RULES = ("frequent-random", "infrequent-random", "full-coop", "no-coop", "all-random", ORACLE)
"""The non-learning rows of Table III (Fix-All is Table V's); ``oracle``: the best decision of each slot in
hindsight (``agcp_mj.env.policies.OraclePolicy``), the ceiling the other rows are measured against. Where
the env observes the novelty summary, Table III also has the ``novelty-rule`` row (before the oracle): the
floor a learner that reads the state should clear."""


NAMES = {"hdqn": "HDQN", "himpala": "HIMPALA", "hsac": "HSAC", "hddpg": "HDDPG", "htd3": "HTD3",
         "hppo-at": "HPPO-AT", "hppo-gru": "HPPO-GRU", "hppo": "HPPO", "fix-frequency": "Fix-Frequency",
         "nofusion-at": "NoFusionAT", "fix-all": "Fix-All", "frequent-random": "Frequent-Random",
         "infrequent-random": "Infrequent-Random", "full-coop": "Full-Coop", "no-coop": "No-Coop",
         "all-random": "All-Random", "novelty-rule": "Novelty-Rule", "oracle": "Oracle"}  # fmt: skip
"""Display names of the rows' methods."""

EVAL_SEED = 10_000
"""Test episodes of evaluation seed s draw their windows and parameters from EVAL_SEED + s."""


@dataclass(frozen=True)
class Cell:
    """One row of one table at one operating point."""

    table: str
    label: str
    method: str
    """A learner of ``ALGOS``, ``nofusion-at`` (HPPO-AT on max-fusion traces) or a rule policy."""
    mask_ratio: float
    weights: tuple[float, float] = (5.0, 1.0)
    partners: tuple[str, ...] = ALL_TYPES

    @property
    def fusion(self) -> str:
        return "max" if self.method == "nofusion-at" else "attention"

    @property
    def algo(self) -> str | None:
        """The learner trained for this row (None for a rule)."""
        if self.method == "nofusion-at":
            return "hppo-at"
        return self.method if self.method in ALGOS else None

    def env(self, base: EnvCfg) -> EnvCfg:
        return dataclasses.replace(base, mask_ratio=self.mask_ratio, weights=self.weights, partners=self.partners)

    def setting(self) -> str:
        """What identifies the environment of this row (shared by the rows evaluated on it)."""
        w = f"{self.weights[0]:g}-{self.weights[1]:g}"
        return f"{self.fusion}_mr{self.mask_ratio:g}_w{w}_{'-'.join(self.partners)}"

    def run_key(self, seed: int) -> str:
        return f"{self.algo}_{self.setting()}_s{seed}"

    def eval_key(self) -> str:
        return f"{self.method}_{self.setting()}"


def cells(cfg: ReproduceCfg) -> list[Cell]:
    """Every row of the requested tables (those labelled in ``cfg.rows`` where it names any)."""
    rows: list[Cell] = []
    rules = (*RULES[:-1], NOVELTY_RULE, RULES[-1]) if cfg.env.observe_novelty else RULES
    for mr in cfg.mask_ratios:
        if "III" in cfg.tables:
            rows += [Cell("III", m, m, mr) for m in (*cfg.learners, *rules)]
        if "V" in cfg.tables:
            rows += [Cell("V", m, m, mr) for m in ("hppo-at", "hppo", "nofusion-at", "fix-frequency", "fix-all")]
    if "IV" in cfg.tables:
        medium = 0.78
        for w in ((5.0, 1.0), (3.0, 1.0), (1.0, 1.0), (1.0, 3.0), (1.0, 5.0)):
            rows.append(Cell("IV", f"weights {w[0]:g}:{w[1]:g}", "hppo-at", medium, weights=w))
        for types in (("cav",), ("cav", "rsu"), ("cav", "uav"), ALL_TYPES):
            rows.append(Cell("IV", f"partners {' '.join(types)}", "hppo-at", medium, partners=types))
        for mr in (0.0, 0.78, 0.98):
            rows.append(Cell("IV", f"mask ratio {mr:g}", "hppo-at", mr))
    if cfg.rows:
        unknown = set(cfg.rows) - {c.label for c in rows}
        if unknown:
            labels = ", ".join(dict.fromkeys(c.label for c in rows))
            raise ValueError(f"ReproduceCfg.rows: no row {sorted(unknown)} in tables {cfg.tables}; rows: {labels}")
        rows = [c for c in rows if c.label in cfg.rows]
    return rows


def t95(n: int) -> float:
    """Two-sided 95 % Student-t quantile for n samples (n - 1 degrees of freedom)."""
    table = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
             12: 2.179, 15: 2.131, 20: 2.086, 25: 2.060, 30: 2.042, 40: 2.021, 60: 2.000, 120: 1.980}  # fmt: skip
    dof = max(n - 1, 1)
    return table[max(k for k in table if k <= dof)] if dof <= 120 else 1.960


def summarize(per_episode: list[float]) -> tuple[float, float]:
    """(mean, 95 % confidence half-width) of per-episode values."""
    x = torch.tensor(per_episode, dtype=torch.float64)
    if len(x) < 2:
        return float(x.mean()), float("nan")
    return float(x.mean()), t95(len(x)) * float(x.std()) / math.sqrt(len(x))


def paired_difference(a: list[float], b: list[float]) -> tuple[float, float]:
    """(mean, 95 % half-width) of a - b over paired episodes (the same test episode and radio draw)."""
    if len(a) != len(b):
        raise ValueError(f"paired rows need the same episodes, got {len(a)} and {len(b)}")
    return summarize([x - y for x, y in zip(a, b, strict=True)])


def run_means(per_episode: list[float], eval_seeds: int, runs: int) -> list[float]:
    """Each training run's own mean of a row's per-episode values (``score_episodes``' order: evaluation
    seed, run, test episode): the spread a single training seed could have reported."""
    x = torch.tensor(per_episode, dtype=torch.float64).view(eval_seeds, runs, -1)
    return x.mean(dim=(0, 2)).tolist()


def world_spread(a: list[float], b: list[float], worlds: list[float]) -> tuple[float, float]:
    """(smallest, largest) over the trace worlds of the mean paired difference a - b of a world's episodes."""
    per: dict[int, list[float]] = {}
    for x, y, w in zip(a, b, worlds, strict=True):
        per.setdefault(int(w), []).append(x - y)
    means = [sum(v) / len(v) for v in per.values()]
    return min(means), max(means)


def headroom_share(row: float, full_coop: float, oracle: float) -> float:
    """The share of the oracle's headroom over Full-Coop that a row captures, in Tchebycheff distance:
    (T_Full-Coop - T_row) / (T_Full-Coop - T_oracle); NaN without headroom."""
    room = full_coop - oracle
    return (full_coop - row) / room if room > 1e-12 else float("nan")
