"""Scores ``agcp rl train`` runs the way ``agcp rl reproduce`` scores a table row: ``--eval-seeds`` x ``--envs``
held-out test episodes (the same episodes as the tables' rows of that setting), deterministic policies,
per-slot means +- 95 % confidence half-widths over the episodes. For experiments outside the tables.

python tools/eval_runs.py outputs/exp/run_a outputs/exp/run_b --mask-ratio 0.98
python tools/eval_runs.py RUN --test-traces assets/traces/attention  # on the training world instead
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import tyro

from agcp_mj.paths import asset_path
from agcp_mj.rl.config import ReproduceCfg
from agcp_mj.rl.reproduce import evaluate_cell
from agcp_mj.rl.rows import Cell, summarize


@dataclass(frozen=True, kw_only=True)
class EvalRunsCfg:
    runs: tyro.conf.Positional[tuple[Path, ...]]
    """Run folders (each with ``last.pt``)."""
    mask_ratio: float = 0.98
    test_traces: Path = field(default_factory=lambda: asset_path("traces/attention_test"))
    eval_seeds: int = 5
    envs: int = 8
    out: Path | None = None
    """JSON file for the results."""


def main(cfg: EvalRunsCfg) -> dict:
    rcfg = ReproduceCfg(test_traces=cfg.test_traces, eval_seeds=cfg.eval_seeds, envs=cfg.envs)
    results = {}
    for run in cfg.runs:
        if not (run / "last.pt").exists():
            raise FileNotFoundError(f"{run}: no last.pt (not an agcp rl train run folder)")
        result = evaluate_cell(Cell("-", str(run), "hppo-at", cfg.mask_ratio), rcfg, [run])
        stats = {k: summarize(v) for k, v in result["episodes"].items()}
        results[str(run)] = stats
        ap, lat, tch = stats["ap"], stats["latency_s"], stats["tchebycheff"]
        print(f"{run}: AP {ap[0]:.4f} +- {ap[1]:.4f}, latency {1e3 * lat[0]:.2f} +- {1e3 * lat[1]:.2f} ms, "
              f"Tchebycheff {tch[0]:.4f} +- {tch[1]:.4f}, partners {stats['partners'][0]:.2f}, "
              f"mean k {stats['k'][0]:.2f}")  # fmt: skip
    if cfg.out:
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        cfg.out.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main(tyro.cli(EvalRunsCfg))
