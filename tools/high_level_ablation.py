"""Is a learner's distance to the best row in its high level (the interval k) or in its low level (the
partner sets)?

Scores trained runs (``agcp rl train`` or ``agcp rl reproduce`` run folders) on held-out traces exactly as
``agcp rl reproduce`` scores a row (``eval-seeds`` x ``envs`` test episodes, the same episodes and radio draws
for every row, learned rows averaged over their training seeds per episode), once with their own high level
and once with the interval held at each ``--intervals`` k, the low level unchanged. Prints each variant's AP,
latency, Tchebycheff distance and mean k, with the paired difference in Tchebycheff distance to the first
group's own policy; writes the same as JSON.

    python tools/high_level_ablation.py --test-traces assets/traces/urban_boxes_attention_test \
        --group hppo-at RUN_S0 RUN_S1 RUN_S2 --group hppo RUN_S0 RUN_S1 RUN_S2 --intervals 1 \
        --out docs/experiments/.../high_level_ablation.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from agcp_mj.env.trace import load_trace_set
from agcp_mj.output import write_text_atomic
from agcp_mj.rl.checkpoint import read_policy
from agcp_mj.rl.evaluate import learned_policy
from agcp_mj.rl.reproduce import paired_episodes, score_episodes
from agcp_mj.rl.rows import paired_difference, summarize


def held_policy(run: Path, interval_index: int | None):
    """``policy(env, seed) -> act`` of a run's ``last.pt``; with ``interval_index``, its high level replaced
    by that fixed interval."""

    def policy(env, seed):
        act = learned_policy(run / "last.pt", env)[1]
        if interval_index is None:
            return act

        def held(obs):
            k, mask = act(obs)
            return torch.full_like(k, interval_index), mask

        return held

    return policy


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--test-traces", type=Path, required=True)
    p.add_argument("--group", nargs="+", action="append", required=True, metavar=("NAME", "RUN"),
                   help="a row's name and its training runs (one per training seed)")  # fmt: skip
    p.add_argument("--intervals", type=int, nargs="*", default=[1], help="intervals k to hold the high level at")
    p.add_argument("--eval-seeds", type=int, default=5)
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    traces = load_trace_set(args.test_traces)
    env_cfg = None
    for name, *runs in args.group:
        if not runs:
            p.error(f"--group {name}: name its training runs")
        for run in runs:
            cfg = read_policy(Path(run) / "last.pt")["env_cfg"]
            if env_cfg is not None and cfg != env_cfg:
                p.error(f"--group {name}: {run} was trained in another env setting than the first run's")
            env_cfg = cfg
    bad = [k for k in args.intervals if k not in env_cfg.intervals]
    if bad:
        p.error(f"--intervals {bad}: not among the env's intervals {list(env_cfg.intervals)}")

    rows = {}
    for name, *runs in args.group:
        for k in (None, *args.intervals):
            index = None if k is None else list(env_cfg.intervals).index(k)
            policies = [held_policy(Path(r), index) for r in runs]
            per_slot = score_episodes(traces, env_cfg, args.eval_seeds, args.envs, policies)
            per_slot.pop("world")
            label = f"{name}, {'own k' if k is None else f'k = {k}'}"
            rows[label] = paired_episodes(per_slot, args.eval_seeds, len(runs), args.envs)
            print(f"scored {label}", flush=True)
    first = next(iter(rows))
    out = {}
    print(f"\n{args.test_traces}, mask ratio {env_cfg.mask_ratio}, {args.eval_seeds} x {args.envs} episodes")
    print(f"{'row':<22} {'AP':>7} {'latency ms':>10} {'Tchebycheff':>11} {'mean k':>6}  Δ T to {first} (paired)")
    for label, v in rows.items():
        (ap, _), (lat, _), (t, t_half), (k, _) = (summarize(v[key]) for key in ("ap", "latency_s", "tchebycheff", "k"))
        d, d_half = paired_difference(v["tchebycheff"], rows[first]["tchebycheff"])
        out[label] = {"ap": ap, "latency_s": lat, "tchebycheff": t, "tchebycheff_half": t_half, "mean_k": k,
                      "delta_tchebycheff": d, "delta_half": d_half}  # fmt: skip
        print(f"{label:<22} {ap:7.4f} {1e3 * lat:10.2f} {t:7.4f} ± {t_half:.4f} {k:6.2f}  {d:+.4f} ± {d_half:.4f}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        groups = {n: r for n, *r in args.group}
        payload = {"test_traces": str(args.test_traces), "groups": groups, "intervals": args.intervals,
                   "eval_seeds": args.eval_seeds, "envs": args.envs, "rows": out}  # fmt: skip
        write_text_atomic(args.out, json.dumps(payload, indent=2))


if __name__ == "__main__":
    main()
