"""Reproducing one of the paper's tables, the recipe whole in one file: Table III at one operating point.

    python -m train.reproduce --mask-ratio 0.98 --run.iterations 30 --run.learners hppo-at hppo --run.out outputs/recipe

Every learned row is trained on the training traces (``train_seeds`` runs each); every row, learned or not,
is scored on the same held-out episodes (``eval_seeds`` x ``envs``, radio and compute drawn per episode)
and reported as per-slot means of AP, latency and Tchebycheff distance with 95 % confidence half-widths
over the episodes (Student t), next to the paper's numbers. ``agcp rl reproduce`` makes all of Tables
III-V and Figs. 4 and 6-9 the same way, resumably and with training runs shared between tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import tyro

from agcp_mj.rl import paper
from agcp_mj.rl.config import ReproduceCfg, TrainCfg
from agcp_mj.rl.reproduce import evaluate_cell
from agcp_mj.rl.rows import RULES, Cell, summarize
from agcp_mj.rl.train import train_hierarchical


@dataclass(frozen=True, kw_only=True)
class TableCfg:
    mask_ratio: float = 0.98
    """Operating point of the table (the paper's 0.98 or 0.78)."""
    run: ReproduceCfg = field(default_factory=lambda: ReproduceCfg(learners=("hppo-at", "hppo", "hppo-gru")))
    """Traces, learners, iterations, seeds and episodes (``--run.learners``, ``--run.iterations``, ...)."""


def main(cfg: TableCfg) -> dict[str, dict[str, tuple[float, float]]]:
    run = cfg.run
    rows = [Cell("III", m, m, cfg.mask_ratio) for m in (*run.learners, *RULES)]
    table = {}
    for row in rows:
        # 1. A learned row: one training run per seed on the training traces (the rules need none).
        runs = []
        for seed in run.train_seeds if row.algo else ():
            out = run.out / "runs" / row.run_key(seed)
            train_hierarchical(TrainCfg(algo=row.algo, traces=run.folder(row.fusion, test=False), out=out,
                                        iterations=run.iterations, seed=seed, env=row.env(run.env),
                                        hppo=run.hppo, offpolicy=run.offpolicy, progress=run.progress))  # fmt: skip
            runs.append(out)
        # 2. The same held-out episodes for every row; per-episode means, then their mean and 95 % interval.
        scored = evaluate_cell(row, run, runs)["episodes"]
        table[row.label] = {k: summarize(scored[k]) for k in ("ap", "latency_s", "tchebycheff")}

    print(f"Table III at mask ratio {cfg.mask_ratio}: ours (mean +- 95 % half-width) | the paper's")
    for label, r in table.items():
        theirs = paper.TABLE_III.get(cfg.mask_ratio, {}).get(label)
        ours = (f"AP {r['ap'][0]:.4f} +- {r['ap'][1]:.4f}  latency {1e3 * r['latency_s'][0]:6.2f} ms  "
                f"Tchebycheff {r['tchebycheff'][0]:.4f} +- {r['tchebycheff'][1]:.4f}")  # fmt: skip
        print(f"{label:>18}: {ours} | {theirs if theirs else '-'}")
    return table


if __name__ == "__main__":
    main(tyro.cli(TableCfg))
