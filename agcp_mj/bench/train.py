"""Training-speed benchmark (``agcp bench train``): trains a learner in trace mode and reports the wall time
to come within ``tolerance`` of its final Tchebycheff distance.

The curve is the training rollouts' per-slot Tchebycheff distance (stochastic policy), smoothed over
``window`` iterations; "final" is the mean of the last ``window`` iterations; the time to converge is the
cumulative wall time (rollouts + updates) at the first iteration from which the smoothed curve stays within
``tolerance`` x final of it. A curve that enters that band only in its last two windows has not levelled
off: the run is reported as not converged. Target: <= 15 minutes on the 2-core development
machine. The anchor of the same run is the whole training's wall time.

The training rollouts' distance falls as the policy's entropy falls, even where its most likely actions no
longer change. With ``policy_every`` the run also keeps a checkpoint every ``policy_every`` iterations and
scores each, deterministic, as ``agcp rl reproduce`` scores a row (``policy_seeds`` x ``policy_envs`` test
episodes of ``policy_traces``, the same episodes for every checkpoint): the policy's time to converge is the
wall time at the first checkpoint from which every later one is within ``tolerance`` x the last one's
distance; entering that band only at one of the last two checkpoints counts as not converged.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import torch

from agcp_mj.bench.config import TrainBenchCfg
from agcp_mj.env.trace import load_trace_set
from agcp_mj.output import machine, print_table, write_json
from agcp_mj.rl.evaluate import learned_policy
from agcp_mj.rl.reproduce import score_episodes
from agcp_mj.rl.train import train_hierarchical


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


def policy_distance(checkpoint: Path, cfg: TrainBenchCfg, traces=None) -> float:
    """Per-slot Tchebycheff distance of a checkpoint's deterministic policy on ``cfg.policy_traces`` (mean over
    the test episodes, as a table row); ``traces``: that trace set, if already loaded."""
    traces = load_trace_set(cfg.policy_traces, "cpu") if traces is None else traces
    policy = [lambda env, seed: learned_policy(checkpoint, env)[1]]
    per_slot = score_episodes(traces, cfg.train.env, cfg.policy_seeds, cfg.policy_envs, policy)
    return float(per_slot["tchebycheff"].mean(dim=1).mean())


def policy_time_to_converge(points: list[dict], tolerance: float) -> dict:
    """(iterations, wall seconds) of the first checkpoint from which every later one's distance is within
    ``tolerance`` of the last one's; see the module docstring. ``points``: iteration, seconds, distance."""
    if len(points) < 3:
        raise ValueError(f"needs at least 3 scored checkpoints, got {len(points)}")
    final = points[-1]["tchebycheff"]
    inside = [abs(p["tchebycheff"] - final) <= tolerance * final for p in points]
    first = len(points) - 1
    while first > 0 and all(inside[first - 1 :]):
        first -= 1
    return {"iteration": points[first]["iteration"], "seconds": points[first]["seconds"], "final_tchebycheff": final,
            "converged": first <= len(points) - 3}  # fmt: skip


def _score_checkpoints(cfg: TrainBenchCfg, rows: list[dict]) -> list[dict]:
    wall = torch.tensor([r["time_s"] for r in rows], dtype=torch.float64).cumsum(0)
    traces = load_trace_set(cfg.policy_traces, "cpu")  # once for every checkpoint
    points = []
    for path in sorted(cfg.train.out.glob("it_*.pt")):
        done = int(path.stem.split("_")[1])
        if done > len(rows):
            continue
        distance = policy_distance(path, cfg, traces)
        points.append({"iteration": done, "seconds": float(wall[done - 1]), "tchebycheff": distance})
        print(f"policy after {done} iterations ({points[-1]['seconds'] / 60:.1f} min): {points[-1]['tchebycheff']:.4f}")
    return points


def run_train_bench(cfg: TrainBenchCfg) -> dict:
    train_cfg = dataclasses.replace(cfg.train, keep_every=cfg.policy_every) if cfg.policy_every else cfg.train
    train_hierarchical(train_cfg)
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
    policy = None
    if cfg.policy_every:
        points = _score_checkpoints(cfg, rows)
        policy = {"points": points, **policy_time_to_converge(points, cfg.tolerance)}
        verdict = ("met" if policy["seconds"] <= 900 else "missed") if policy["converged"] else "not converged"
        print(
            f"deterministic policy on {cfg.policy_traces}: final {policy['final_tchebycheff']:.4f}, within "
            f"{100 * cfg.tolerance:g} % from iteration {policy['iteration']} ({policy['seconds'] / 60:.1f} min): "
            f"target <= 15 min {verdict}"
        )
    curve = [{"iteration": r["iteration"], "tchebycheff": r["tchebycheff"], "time_s": r["time_s"]} for r in rows]
    payload = {
        "benchmark": "train",
        "machine": machine(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)),
        "result": result,
        "curve": curve,
        "policy": policy,
    }
    write_json(cfg.out, payload)
    return payload
