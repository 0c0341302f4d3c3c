"""``agcp rl reproduce``: the paper's Tables III-V and Figs. 4 and 6-9 regenerated on this testbed's traces.

Every learned row is trained (``agcp rl train``, one run per method x operating point x weights x partner
types x training seed, shared between the tables that need it) on the training traces, and every row,
learned or not, is evaluated on held-out traces (other world seeds) over ``eval_seeds`` x ``envs`` test
episodes of 100 slots with radio and compute parameters drawn per episode. Reported: per-slot means of AP,
end-to-end latency and Tchebycheff distance with 95 % confidence intervals over the test episodes (Student
t), next to the paper's numbers. NoFusionAT is HPPO-AT trained and evaluated on the max-fusion traces.

Resumable: finished trainings (their ``last.pt`` at ``iterations``) and evaluations (their JSON) are kept;
rerun with the same ``out`` after an interruption. ``workers`` trains several runs at once.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.trace import TraceSet, load_trace_set
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.jobs import run_jobs
from agcp_mj.output import machine
from agcp_mj.rl.config import ALGOS, ALL_TYPES, ReproduceCfg, TrainCfg
from agcp_mj.rl.evaluate import learned_policy, rule_policy, run_episodes
from agcp_mj.rl.train import train_hierarchical

RULES = ("frequent-random", "infrequent-random", "full-coop", "no-coop", "all-random")
"""The non-learning rows of Table III (Fix-All is Table V's)."""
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
    """Every row of the requested tables."""
    rows: list[Cell] = []
    for mr in cfg.mask_ratios:
        if "III" in cfg.tables:
            rows += [Cell("III", m, m, mr) for m in (*cfg.learners, *RULES)]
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
    return rows


def unrecorded_points(cfg: ReproduceCfg, rows: list[Cell]) -> list[tuple[Cell, str]]:
    """The rows whose operating point (mask ratio) is not recorded in their training or test traces, each
    with the reason (such rows are reported as not run instead of failing the whole reproduction)."""
    sets: dict[Path, TraceSet] = {}
    out = []
    for c in rows:
        for folder in (cfg.folder(c.fusion, test=False), cfg.folder(c.fusion, test=True)):
            if folder not in sets:
                sets[folder] = load_trace_set(folder)
            traces = sets[folder]
            try:
                traces.tau_index(c.mask_ratio)  # the match the env makes
            except ValueError:
                out.append((c, f"{folder} records mask ratios {traces.mask_ratios.tolist()} only"))
                break
    return out


def _train_job(cfg: TrainCfg) -> int:
    train_hierarchical(cfg)
    return 1


def _finished(run: Path, iterations: int) -> bool:
    last = run / "last.pt"
    return last.exists() and torch.load(last, map_location="cpu", weights_only=False)["iteration"] >= iterations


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


def score_episodes(traces: TraceSet, env_cfg: EnvCfg, eval_seeds: int, envs: int, policies: list) -> dict:
    """Per-slot values {key: [episodes, slots]} of ``eval_seeds`` x ``envs`` test episodes of ``traces`` (env
    seeds ``EVAL_SEED + s``: the same episodes for every policy), under each of ``policies``
    (``policy(env, seed) -> act``), seeds outermost."""
    per_slot: dict[str, list[torch.Tensor]] = {}
    for s in range(eval_seeds):
        for policy in policies:
            env = AgcpVecEnv.from_traces(traces, env_cfg, num_envs=envs, seed=EVAL_SEED + s)
            for key, value in run_episodes(env, policy(env, EVAL_SEED + s)).items():
                per_slot.setdefault(key, []).append(value)
    return {k: torch.cat(v) for k, v in per_slot.items()}


def evaluate_cell(cell: Cell, cfg: ReproduceCfg, runs: list[Path]) -> dict:
    """Every row of a table is scored this way: ``cfg.eval_seeds`` x ``cfg.envs`` held-out test episodes of
    the cell's setting, under the rule or each of ``runs`` (deterministic); per-episode and 10-slot means."""
    traces = load_trace_set(cfg.folder(cell.fusion, test=True), cfg.device)
    if runs:
        policies = [lambda env, seed, run=run: learned_policy(run / "last.pt", env)[1] for run in runs]
    else:
        policies = [lambda env, seed: rule_policy(cell.method, env, seed=seed)]
    stacked = score_episodes(traces, cell.env(cfg.env), cfg.eval_seeds, cfg.envs, policies)  # [episodes, slots]
    episodes = {k: v.mean(dim=1).tolist() for k, v in stacked.items()}
    steps = stacked["ap"].shape[1]
    stepwise = {k: [float(v[:, i : i + 10].mean()) for i in range(0, steps, 10)] for k, v in stacked.items()}
    return {"cell": dataclasses.asdict(cell), "episodes": episodes, "stepwise_10": stepwise,
            "runs": [str(r) for r in runs]}  # fmt: skip


def run_reproduce(cfg: ReproduceCfg) -> dict[str, dict]:
    """Trains what is missing, evaluates every row and writes the report; returns the evaluations by key."""
    t0 = time.monotonic()
    rows = cells(cfg)
    missing = {}
    for fusion in ("attention", "max"):
        for test in (False, True):
            if not cfg.folder(fusion, test).exists():
                missing[f"{fusion} {'test' if test else 'training'}"] = cfg.folder(fusion, test)
    if any(k.startswith("attention") for k in missing):
        raise FileNotFoundError(f"agcp rl reproduce needs attention traces: missing {missing}")
    skipped = [(c, f"missing traces {sorted(missing)}") for c in rows if c.fusion == "max" and missing]
    skipped += unrecorded_points(cfg, [c for c in rows if not (c.fusion == "max" and missing)])
    rows = [c for c in rows if c not in {s for s, _ in skipped}]
    # trainings
    jobs, seen = [], set()
    for c in rows:
        for seed in cfg.train_seeds if c.algo else ():
            key = c.run_key(seed)
            out = cfg.out / "runs" / key
            if key in seen or _finished(out, cfg.iterations):
                seen.add(key)
                continue
            seen.add(key)
            one = cfg.progress and cfg.workers == 1
            jobs.append(TrainCfg(algo=c.algo, traces=cfg.folder(c.fusion, test=False), out=out,
                                 iterations=cfg.iterations, seed=seed, device=cfg.device, threads=cfg.threads,
                                 env=c.env(cfg.env), hppo=cfg.hppo, offpolicy=cfg.offpolicy, progress=one))  # fmt: skip
    with tqdm(total=len(jobs), desc="trainings", disable=not cfg.progress) as bar:
        run_jobs(_train_job, jobs, cfg.workers, bar)
    train_s = time.monotonic() - t0
    # evaluations
    evals = {}
    (cfg.out / "evals").mkdir(parents=True, exist_ok=True)
    for c in tqdm(rows, desc="evaluations", disable=not cfg.progress):
        key = c.eval_key()
        path = cfg.out / "evals" / f"{key}.json"
        if key not in evals:
            if path.exists():
                evals[key] = json.loads(path.read_text())
            else:
                runs = [cfg.out / "runs" / c.run_key(s) for s in cfg.train_seeds] if c.algo else []
                evals[key] = evaluate_cell(c, cfg, runs)
                path.write_text(json.dumps(evals[key]))
    from agcp_mj.rl.report import write_report

    meta = {"train_s": train_s, "total_s": time.monotonic() - t0, "machine": machine(),
            "missing": {k: str(v) for k, v in missing.items()}}  # fmt: skip
    write_report(cfg, rows, skipped, evals, meta)
    return evals
