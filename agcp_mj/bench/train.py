"""Training-speed benchmark (``agcp bench train``): trains a learner in trace mode and reports the wall time
to come within ``tolerance`` of its final Tchebycheff distance.

The curve is the training rollouts' per-slot Tchebycheff distance (stochastic policy), smoothed over
``window`` iterations; "final" is the mean of the last ``window`` iterations; the time to converge is the
cumulative wall time (rollouts + updates) at the first iteration from which the smoothed curve stays within
``tolerance`` x final of it. A curve that enters that band only in its last two windows has not levelled
off: the run is reported as not converged. Target (issue 7): <= 15 minutes on the 2-core development
machine. The anchor of the same run is the whole training's wall time.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import torch

from agcp_mj.bench.common import machine, print_table, write_json
from agcp_mj.rl.train import TrainCfg, train_hierarchical


@dataclass(frozen=True, kw_only=True)
class TrainBenchCfg:
    """Training-speed benchmark settings."""

    train: TrainCfg = field(default_factory=lambda: TrainCfg(iterations=60, out=Path("outputs/bench/train_run")))
    """The run (resumed if its folder holds one)."""
    tolerance: float = 0.02
    window: int = 5
    out: Path = Path("outputs/bench/train.json")


def time_to_converge(rows: list[dict], tolerance: float, window: int) -> dict:
    """(iteration, wall seconds) at which the smoothed Tchebycheff curve enters and stays within tolerance
    of its final value; see the module docstring."""
    t = torch.tensor([r["tchebycheff"] for r in rows], dtype=torch.float64)
    if len(t) < 2 * window:
        raise ValueError(f"needs at least {2 * window} iterations, got {len(t)}")
    smooth = torch.stack([t[max(0, i - window + 1) : i + 1].mean() for i in range(len(t))])
    final = float(t[-window:].mean())
    inside = (smooth - final).abs() <= tolerance * final
    first = len(t) - 1
    while first > 0 and bool(inside[first - 1 :].all()):
        first -= 1
    wall = torch.tensor([r["time_s"] for r in rows], dtype=torch.float64).cumsum(0)
    # entering the band only inside the last two windows (the one "final" averages, and the one before)
    # shows no plateau: the run was too short to say when it converges
    converged = first <= len(t) - 2 * window
    return {"iteration": int(first), "seconds": float(wall[first]), "final_tchebycheff": final,
            "total_seconds": float(wall[-1]), "iterations": len(t), "converged": bool(converged)}  # fmt: skip


def run_train_bench(cfg: TrainBenchCfg) -> dict:
    train_hierarchical(cfg.train)
    rows = [json.loads(x) for x in (cfg.train.out / "metrics.jsonl").read_text().splitlines()]
    result = time_to_converge(rows, cfg.tolerance, cfg.window)
    print(f"{cfg.train.algo} on {cfg.train.traces}, device {cfg.train.device}, torch threads {torch.get_num_threads()}")
    tol = f"within {100 * cfg.tolerance:g} % at it"
    row = {
        "iterations": result["iterations"],
        "final T": f"{result['final_tchebycheff']:.4f}",
        tol: result["iteration"],
        "time to converge": f"{result['seconds'] / 60:.1f} min",
        "whole run": f"{result['total_seconds'] / 60:.1f} min",
        "target <= 15 min": ("met" if result["seconds"] <= 900 else "missed")
        if result["converged"]
        else f"not converged in {result['iterations']} iterations",
    }
    print_table([row], list(row))
    curve = [{"iteration": r["iteration"], "tchebycheff": r["tchebycheff"], "time_s": r["time_s"]} for r in rows]
    payload = {
        "benchmark": "train",
        "machine": machine(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)),
        "result": result,
        "curve": curve,
    }
    write_json(cfg.out, payload)
    return payload
