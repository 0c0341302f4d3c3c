"""Where the oracle's headroom over Full-Coop comes from, on one held-out trace set: simple policies that use
only what the env shows, scored on the same replays as Full-Coop and the oracle.

- every fixed partner set, re-planned every slot (k = 1): the best one in hindsight of the whole set;
- "take a candidate when its novelty entry exceeds a threshold" (k = 1; needs traces of version 4);
- behaviour cloning of the oracle: a per-candidate classifier (MLP on the candidate's F, G, M and their
  means over candidates) of "the oracle takes it", trained on the oracle's choices in the first worlds and
  scored as a policy (take where p > 0.5, k = 1) on the others.

Each row: AP, latency, Tchebycheff distance and the share of the oracle's headroom it captures,
(T_Full-Coop - T) / (T_Full-Coop - T_oracle). First, how well each entry of G foretells what a candidate
adds: its correlation, over every candidate and slot, with the AP the candidate adds to the ego alone and
with the AP the set of all candidates loses without it (delay 0). Tables on stdout, JSON to --out.

    python tools/headroom_probe.py --traces assets/traces/urban_boxes_attention_test --preset urban \\
        --out docs/experiments/<day>/headroom_probe.json
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import torch

from agcp_mj.env.policies import FixedRulePolicy, NoveltyRulePolicy, OraclePolicy
from agcp_mj.env.trace import CONF_FEATURES, TraceSet, load_trace_set, trace_paths
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.output import print_table
from agcp_mj.perception.novelty import NOVELTY_FEATURES
from agcp_mj.presets import env_preset
from agcp_mj.rl.evaluate import episode_means, novelty_rule_act, rule_policy, run_episodes


def _features(obs: dict) -> torch.Tensor:
    """[E, C, 2 D] per candidate: its F, G, M and their means over the candidates."""
    feat = torch.cat([obs["F"], obs["G"], obs["M"]], -1).float()
    return torch.cat([feat, feat.mean(1, keepdim=True).expand_as(feat)], -1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--traces", type=Path, required=True)
    ap.add_argument("--preset", default="urban")
    ap.add_argument("--mask-ratio", type=float, default=0.78)
    ap.add_argument("--envs", type=int, default=16, help="replays per policy (test episodes)")
    ap.add_argument("--clone-worlds", type=int, default=5, help="worlds the cloned policy learns from")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    cfg = env_preset(args.preset, mask_ratio=args.mask_ratio)
    paths = trace_paths(args.traces)
    k1 = list(cfg.intervals).index(1)

    def score(worlds: TraceSet, act_of, seed: int) -> dict[str, float]:
        env = AgcpVecEnv.from_traces(worlds, cfg, num_envs=args.envs, seed=seed)
        return episode_means(run_episodes(env, act_of(env)))

    def rule(name: str):
        return lambda env: rule_policy(name, env, args.seed)

    everything, held_out = load_trace_set(paths), load_trace_set(paths[args.clone_worlds :])
    correlations = _correlations(everything, args.mask_ratio)
    columns = ["entry", "with AP added alone", "with AP lost from all"]
    print_table([dict(zip(columns, (k, f"{a:.3f}", f"{b:.3f}"), strict=True)) for k, (a, b) in correlations.items()],
                columns)  # fmt: skip
    rows: dict[str, dict[str, float]] = {}
    C = everything.num_candidates
    for part, worlds, seed in (("all worlds", everything, args.seed), ("held-out part", held_out, 99)):
        here = {name: score(worlds, rule(name), seed) for name in ("full-coop", "oracle")}
        if part == "all worlds":
            fixed = {}
            for bits in itertools.product([False, True], repeat=C):
                policy = FixedRulePolicy("fix-all", cfg, C, fix_interval=k1, fix_partners=bits)
                act = lambda env, p=policy: lambda obs: p({"available": obs["available"] > 0.5})  # noqa: E731
                fixed["".join("1" if b else "0" for b in bits)] = score(worlds, act, seed)
            best = min(fixed, key=lambda k: fixed[k]["tchebycheff"])
            here[f"best fixed set {best}"] = fixed[best]
            for entry, name in ((0, "novel"), (1, "novel_score")) if cfg.observe_novelty else ():
                for threshold in (0.0, 0.1, 0.2, 0.3):
                    here[f"{name} > {threshold}"] = score(worlds, _novelty_rule(cfg, entry, threshold), seed)
        else:
            teacher = load_trace_set(paths[: args.clone_worlds])
            here["cloned oracle"] = score(worlds, _cloned(_clone_oracle(cfg, teacher, args.envs, args.seed), k1), seed)
        gap = here["full-coop"]["tchebycheff"] - here["oracle"]["tchebycheff"]
        for name, r in here.items():
            rows[f"{name} ({part})"] = r | {"headroom": (here["full-coop"]["tchebycheff"] - r["tchebycheff"]) / gap}
    table = [
        {"policy": name, "AP": f"{r['ap']:.4f}", "latency ms": f"{1e3 * r['latency_s']:.2f}",
         "Tchebycheff": f"{r['tchebycheff']:.4f}", "partners": f"{r['partners']:.2f}",
         "headroom": f"{100 * r['headroom']:.0f} %"}
        for name, r in rows.items()
    ]  # fmt: skip
    print(f"{args.traces}, {args.preset} env at mask ratio {args.mask_ratio}: {args.envs} replays per policy")
    print_table(table, ["policy", "AP", "latency ms", "Tchebycheff", "partners", "headroom"])
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        payload = {"traces": str(args.traces), "preset": args.preset, "mask_ratio": args.mask_ratio,
                   "correlations": correlations, "rows": rows}  # fmt: skip
        args.out.write_text(json.dumps(payload, indent=2))


def _correlations(traces, mask_ratio: float) -> dict[str, tuple[float, float]]:
    """{G entry: (corr. with the AP a candidate adds to the ego alone, corr. with the AP all lose without it)}."""
    ap = traces.ap[:, :, traces.tau_index(mask_ratio), 0].double()  # [E, N, S]
    C = traces.num_candidates
    full = 2**C - 1
    alone = torch.stack([ap[..., 1 << i] - ap[..., 0] for i in range(C)], -1).flatten()
    lost = torch.stack([ap[..., full] - ap[..., full & ~(1 << i)] for i in range(C)], -1).flatten()
    g = torch.cat([traces.conf_feat, traces.novelty], -1).double().flatten(0, 2)  # [E N C, D]
    names = [f"conf {n}" for n in CONF_FEATURES] + [f"novelty {n}" for n in NOVELTY_FEATURES]
    out = {}
    for j, name in enumerate(names):
        if torch.isnan(g[:, j]).any():
            continue
        out[name] = tuple(float(torch.corrcoef(torch.stack([g[:, j], y]))[0, 1]) for y in (alone, lost))
    return out


def _novelty_rule(cfg, entry: int, threshold: float):
    """Takes every available candidate whose novelty entry ``entry`` exceeds ``threshold``, every slot."""
    act = novelty_rule_act(NoveltyRulePolicy(cfg, entry, threshold))
    return lambda env: act


def _cloned(net: torch.nn.Module, k1: int):
    """Takes every available candidate the classifier ``net`` gives p > 0.5, every slot."""

    def policy(env):
        def act(obs):
            o = env.core.observe()
            with torch.no_grad():
                p = torch.sigmoid(net(_features(o))[..., 0])
            return torch.full((len(p),), k1, dtype=torch.long), (p > 0.5) & o["available"].bool()

        return act

    return policy


def _clone_oracle(cfg, worlds: TraceSet, envs: int, seed: int) -> torch.nn.Module:
    """The per-candidate classifier of the oracle's choices on ``worlds`` (6 replay seeds x ``envs``)."""
    xs, ys = [], []
    for s in range(6):
        env = AgcpVecEnv.from_traces(worlds, cfg, num_envs=envs, seed=seed + s)
        oracle = OraclePolicy(env.core)

        def act(obs, env=env, oracle=oracle):
            o = env.core.observe()
            k, x = oracle()
            keep = o["available"].bool()
            xs.append(_features(o)[keep])
            ys.append(x[keep].float())
            return k, x

        run_episodes(env, act)
    x, y = torch.cat(xs), torch.cat(ys)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 128), torch.nn.ReLU(), torch.nn.Linear(128, 128), torch.nn.ReLU(),
        torch.nn.Linear(128, 1),
    )  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(3000):
        i = torch.randint(len(x), (512,), generator=gen)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(net(x[i])[:, 0], y[i])
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net


if __name__ == "__main__":
    main()
