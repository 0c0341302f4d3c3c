"""``agcp bench power``: how much the partner choice can matter on a trace set.

From each set's AP table (the AP@0.5 of every partner subset at every slot and operating point), per
operating point: the AP of the ego alone and of every partner; in the median slot, the share of the 2^C
subsets within ``near_best`` of the slot's best; how often the all-partner set is (one of) the best; what
adding the UAVs, or the RSUs, to the CAVs adds; and Full-Coop's AP and latency in the decision env (with its
availability constraints and sampled radio). A benchmark that cannot separate methods shows it here: few
subsets near the best, an all-partner set that is often not the best, and air and roadside agents that add
AP.
"""

from __future__ import annotations

import dataclasses

import torch

from agcp_mj.agents import TYPE_CAV, TYPE_RSU, TYPE_UAV
from agcp_mj.bench.config import PowerBenchCfg
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.trace import TraceSet, load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.output import machine, print_table, write_json
from agcp_mj.paths import portable_path
from agcp_mj.plain import to_plain
from agcp_mj.rl.evaluate import episode_means, rule_policy, run_episodes


def subset_of(link_type: torch.Tensor, types: tuple[int, ...]) -> int:
    """The subset code (bit i set: candidate i + 1 included) of every candidate whose type is in ``types``."""
    return sum(1 << i for i, t in enumerate(link_type.tolist()) if t in types)


def power_of(traces: TraceSet, tau: int, near_best: float) -> dict[str, float]:
    """The partner choice's room at operating point ``tau`` of a trace set (module docstring)."""
    ap = traces.ap[:, :, tau, 0, :].double().flatten(0, 1)  # [slots, S], delivered at once
    best = ap.max(dim=1).values
    link_type = traces.agent_types[1:]
    everyone = ap.shape[1] - 1
    cavs = subset_of(link_type, (TYPE_CAV,))

    def added(types: tuple[int, ...]) -> float:
        with_them = subset_of(link_type, (TYPE_CAV, *types))
        return float((ap[:, with_them] - ap[:, cavs]).mean()) if with_them != cavs else float("nan")

    return {
        "ego_only_ap": float(ap[:, 0].mean()),
        "all_partner_ap": float(ap[:, everyone].mean()),
        "all_partner_ap_by_delay": {
            f"{d:g}": float(traces.ap[:, :, tau, i, everyone].double().mean())
            for i, d in enumerate(traces.delays_s.tolist())
        },
        "best_subset_ap": float(best.mean()),
        "median_share_near_best": float((ap >= best[:, None] - near_best).double().mean(dim=1).median()),
        "all_partner_best_share": float((ap[:, everyone] >= best - 1e-9).double().mean()),
        "uav_adds_to_cavs": added((TYPE_UAV,)),
        "rsu_adds_to_cavs": added((TYPE_RSU,)),
    }


def full_coop(traces: TraceSet, cfg: EnvCfg, mask_ratio: float, envs: int, seed: int) -> dict[str, float]:
    """Full-Coop's per-slot AP (as delivered, and at once) and latency in the decision env ``cfg`` at
    ``mask_ratio``."""
    cfg = dataclasses.replace(cfg, mask_ratio=mask_ratio)
    env = AgcpVecEnv.from_traces(traces, cfg, num_envs=envs, seed=seed)
    means = episode_means(run_episodes(env, rule_policy("full-coop", env, seed)))
    return {"full_coop_ap": means["ap"], "full_coop_ap_at_once": means["ap_at_once"],
            "full_coop_latency_ms": 1e3 * means["latency_s"]}  # fmt: skip


def _signed(x: float) -> str:
    return f"{round(x, 3) + 0.0:+.3f}"  # no "-0.000" for a difference that rounds to nothing


def run_power_bench(cfg: PowerBenchCfg) -> dict:
    rows, results = [], []
    for folder in cfg.traces:
        traces = load_trace_set(folder)
        for tau, ratio in enumerate(traces.mask_ratios.tolist()):
            r = {"traces": portable_path(folder), "fusion": traces.fusion, "merge": traces.merge,
                 "worlds": traces.num_episodes, "mask_ratio": ratio, **power_of(traces, tau, cfg.near_best),
                 **full_coop(traces, cfg.env, ratio, cfg.envs, cfg.seed)}  # fmt: skip
            results.append(r)
            rows.append({
                "set": folder.name, "mask ratio": f"{ratio:g}", "ego": f"{r['ego_only_ap']:.3f}",
                "all": f"{r['all_partner_ap']:.3f}", "best": f"{r['best_subset_ap']:.3f}",
                "near best": f"{100 * r['median_share_near_best']:.0f} %",
                "all is best": f"{100 * r['all_partner_best_share']:.0f} %",
                "+UAV": _signed(r["uav_adds_to_cavs"]), "+RSU": _signed(r["rsu_adds_to_cavs"]),
                "Full-Coop AP": f"{r['full_coop_ap']:.3f}", "latency ms": f"{r['full_coop_latency_ms']:.2f}",
            })  # fmt: skip
    print(f"AP@0.5 per slot; near best: subsets within {cfg.near_best} of the slot's best (median slot)")
    print_table(rows, list(rows[0]))
    config = {"traces": [portable_path(t) for t in cfg.traces], "near_best": cfg.near_best, "envs": cfg.envs,
              "seed": cfg.seed, "env": to_plain(cfg.env)}  # fmt: skip
    payload = {"benchmark": "power", "config": config, "machine": machine(), "results": results}
    write_json(cfg.out, payload)
    return payload
