"""The report (``RESULTS.md``) and its figures from ``agcp rl reproduce``'s evaluations (tables with 95 % intervals next
to the paper's numbers; PNG figures like the paper's Figs. 4 and 6-9)."""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

from agcp_mj.output import write_text_atomic
from agcp_mj.rl import paper
from agcp_mj.rl.config import ReproduceCfg
from agcp_mj.rl.findings import Point, paper_findings
from agcp_mj.rl.rows import NAMES, Cell, headroom_share, paired_difference, run_means, summarize, world_spread

POINTS = {0.98: "high compression, mask ratio 0.98 (paper tau = 0.9818)",
          0.78: "medium compression, mask ratio 0.78 (paper tau = 0.981)"}  # fmt: skip


def _fmt(mean: float, half: float, scale: float = 1.0, digits: int = 4) -> str:
    return f"{mean * scale:.{digits}f} ± {half * scale:.{digits}f}"


def _paper(row) -> list[str]:
    if row is None:
        return ["", "", ""]
    return [f"{row[0]:.4f}", f"{row[1]:.2f}", "" if row[2] is None else f"{row[2]:.4f}"]


def _stats(ev: dict) -> dict[str, tuple[float, float]]:
    return {k: summarize(ev["episodes"][k]) for k in ("ap", "latency_s", "tchebycheff", "partners", "k")}


def _table(lines: list[str], rows: list[tuple], eval_seeds: int, with_t: bool = True) -> None:
    """A table of ``rows`` (label, statistics, the paper's row, the evaluation) with, where they exist, the
    range of the training runs' own means, each row's paired difference to HPPO-AT and the share of the
    oracle's headroom over Full-Coop it captures."""
    evals = {label: ev for label, _, _, ev in rows}
    ref = evals.get("HPPO-AT") if with_t else None
    room = with_t and "Full-Coop" in evals and "Oracle" in evals
    seeds = with_t and any(len(ev["runs"]) > 1 for ev in evals.values())
    head = ["row", "AP", "latency (ms)"] + (["Tchebycheff"] if with_t else []) + ["partners", "mean k"]
    head += ["Tchebycheff by training seed"] if seeds else []
    head += ["Δ Tchebycheff to HPPO-AT (paired)", "by world"] if ref is not None else []
    head += ["oracle headroom captured"] if room else []
    head += ["paper AP", "paper latency (ms)"] + (["paper Tchebycheff"] if with_t else [])
    lines += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    best = min((s["tchebycheff"][0] for _, s, _, _ in rows), default=None)
    for label, s, prow, ev in rows:
        t = _fmt(*s["tchebycheff"])
        if with_t and s["tchebycheff"][0] == best:
            t = f"**{t}**"
        cols = [label, _fmt(*s["ap"]), _fmt(*s["latency_s"], scale=1e3, digits=2)] + ([t] if with_t else [])
        cols += [f"{s['partners'][0]:.2f}", f"{s['k'][0]:.2f}"]
        if seeds:
            runs = len(ev["runs"])
            per = run_means(ev["episodes"]["tchebycheff"], eval_seeds, runs) if runs > 1 else []
            cols += [f"{min(per):.4f} .. {max(per):.4f}" if per else ""]
        if ref is not None:
            if ev is ref or "paired" not in ev or "paired" not in ref:
                cols += ["", ""]
            else:
                a, b = ev["paired"]["tchebycheff"], ref["paired"]["tchebycheff"]
                lo, hi = world_spread(a, b, ev["worlds"])
                cols += [f"{_fmt(*paired_difference(a, b))}", f"{lo:+.4f} .. {hi:+.4f}"]
        if room:
            share = headroom_share(s["tchebycheff"][0], _mean_t(evals["Full-Coop"]), _mean_t(evals["Oracle"]))
            cols += [f"{100 * share:.0f} %" if label not in ("Full-Coop", "Oracle") else ""]
        cols += _paper(prow)[: 3 if with_t else 2]
        lines.append("| " + " | ".join(cols) + " |")


def _mean_t(ev: dict) -> float:
    return summarize(ev["episodes"]["tchebycheff"])[0]


def _outcome(rows: list[tuple], point: str) -> str:
    """Whether HPPO-AT has the smallest Tchebycheff distance of the table and, row by row, whether the paired
    95 % interval of its difference excludes 0."""
    ranked = sorted((r for r in rows if r[0] != "Oracle"), key=lambda r: r[1]["tchebycheff"][0])
    ours = next((r for r in rows if r[0] == "HPPO-AT"), None)
    if ours is None or len(ranked) < 2:
        return ""
    best = ranked[0]
    if best[0] != "HPPO-AT":
        return (f"Required outcome at {point}: **not met** — {best[0]} has the smallest mean Tchebycheff distance "
                f"({best[1]['tchebycheff'][0]:.4f}), HPPO-AT {ours[1]['tchebycheff'][0]:.4f}.")  # fmt: skip
    unresolved = []
    for label, _, _, ev in ranked[1:]:
        if "paired" in ev and "paired" in ours[3]:
            mean, half = paired_difference(ev["paired"]["tchebycheff"], ours[3]["paired"]["tchebycheff"])
            if not mean - half > 0:
                unresolved.append(label)
    gap = ranked[1][1]["tchebycheff"][0] - ours[1]["tchebycheff"][0]
    tail = (f"; the paired 95 % interval of the difference includes 0 for {', '.join(unresolved)}." if unresolved
            else "; every paired 95 % interval of the difference excludes 0.")  # fmt: skip
    return (f"Required outcome at {point}: **met** — HPPO-AT has the smallest mean Tchebycheff distance, "
            f"{gap:.4f} below {ranked[1][0]}" + tail)  # fmt: skip


def _point(ev: dict) -> Point:
    s = _stats(ev)
    return s["ap"][0], s["latency_s"][0] * 1e3, s["tchebycheff"][0]


def _findings(by_table: dict[str, list[Cell]], evals: dict) -> list[str]:
    """The section that checks the paper's findings (``agcp_mj.rl.findings``) on these tables."""
    t3: dict[float, dict[str, Point]] = {}
    t5: dict[float, dict[str, Point]] = {}
    for table, out in (("III", t3), ("V", t5)):
        for c in by_table.get(table, []):
            out.setdefault(c.mask_ratio, {})[c.method] = _point(evals[c.eval_key()])
    t4 = {c.label: _point(evals[c.eval_key()]) for c in by_table.get("IV", [])}
    lines = ["## The paper's findings", "",
             "Each finding of the paper's Sec. IV, tested on the means above (the paper's own tables pass every test).",
             "", "| finding | here | numbers |", "| --- | --- | --- |"]  # fmt: skip
    for f in paper_findings(t3, t4, t5):
        verdict = f"**{f.verdict}**" if f.verdict != "not run" else f.verdict
        lines.append(f"| {f.claim} | {verdict} | {f.numbers} |")
    return [*lines, ""]


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _episodes(folder: Path) -> str:
    n = len(list(folder.glob("episode_*.npz")))
    return f"`{_rel(folder)}` ({n} episode{'s' if n != 1 else ''})"


def _run_seconds(cfg: ReproduceCfg, rows: list[Cell]) -> tuple[float, int]:
    """Wall time of the trainings behind the learned rows (from their metrics), and their number."""
    total, runs = 0.0, set()
    for c in rows:
        for seed in cfg.train_seeds if c.algo else ():
            runs.add(cfg.out / "runs" / c.run_key(seed))
    for run in runs:
        metrics = run / "metrics.jsonl"
        if metrics.exists():
            total += sum(json.loads(x).get("time_s", 0.0) for x in metrics.read_text().splitlines())
    return total, len(runs)


def _traces_line(cfg: ReproduceCfg) -> str:
    train, test = cfg.folder("attention", False), cfg.folder("attention", True)
    if train.resolve() == test.resolve():
        return (
            f"- Training and test traces: {_episodes(train)}, the same episodes: **not a held-out evaluation** "
            "(only the radio and compute parameters and the windows differ between training and test)."
        )
    return (
        f"- Training traces: {_episodes(train)}; held-out test traces: {_episodes(test)} (other world seeds "
        "than training)."
    )


def write_report(cfg: ReproduceCfg, rows: list[Cell], skipped: list[tuple[Cell, str]], evals: dict, meta: dict) -> Path:
    """``cfg.results`` (Markdown) and its figures; ``skipped``: the rows not run, each with the reason."""
    figs = cfg.results.parent / "results"
    lines = ["# Results: the paper's Tables III-V regenerated on agcp-mj", ""]
    cmd = ""
    if "reproduce" in sys.argv:  # agcp rl reproduce ...: the options as given
        cmd = " ".join(["agcp rl reproduce", *(shlex.quote(a) for a in sys.argv[sys.argv.index("reproduce") + 1 :])])
    m = meta["machine"]
    run_s, runs = _run_seconds(cfg, rows)
    lines += [
        f"Generated by `{cmd or 'agcp_mj.rl.reproduce.run_reproduce'}` on {m.get('cpu', 'this machine')} "
        f"({m.get('cores', '?')} cores; device `{cfg.device}`), {time.strftime('%Y-%m-%d')}, in "
        f"{meta['total_s']:.0f} s ({meta['train_s']:.0f} s of it training; runs found finished are not "
        f"retrained). The {runs} training runs behind the learned rows took {run_s / 60:.0f} min of wall time "
        "in all (their `metrics.jsonl`).",
        "",
        _traces_line(cfg),
        f"- Each learned row: {cfg.iterations} iterations of {cfg.hppo.low.train_batch_size:,} low-level decisions "
        f"(Table II PPO settings), training seeds {list(cfg.train_seeds)}.",
        f"- Each row is evaluated on {cfg.eval_seeds} evaluation seeds x {cfg.envs} test episodes of "
        f"{cfg.env.episode_slots} slots (radio and compute parameters drawn per episode from Table I; the same "
        "episodes for every row of a setting); learned policies act deterministically. Cells: per-slot mean "
        "± 95 % confidence half-width over the test episodes (Student t). Bold: the smallest Tchebycheff "
        "distance of the table. By training seed: the smallest and largest of the row's runs' own mean "
        "distances (the intervals are over test episodes and do not hold this spread). "
        "Δ to HPPO-AT: the mean and 95 % interval of the per-episode difference (each "
        "test episode scored under both rows, learned rows averaged over their training seeds), and its range "
        "over the test worlds; oracle headroom captured: (T_Full-Coop - T_row) / (T_Full-Coop - T_Oracle), the "
        "oracle being the best decision of each slot in hindsight.",
        "- The paper's columns are its published numbers (CARLA + AirSim, its own detector and radio "
        "settings): compare orderings and trends, not values.",
        '- What the numbers say, and why they differ from the paper\'s: `docs/rl.md`, section "Results".',
        "",
    ]
    by_table: dict[str, list[Cell]] = {}
    for c in rows:
        by_table.setdefault(c.table, []).append(c)
    for mr in cfg.mask_ratios:
        if "III" in by_table:
            sel = [c for c in by_table["III"] if c.mask_ratio == mr]
            data = [(NAMES[c.method], _stats(evals[c.eval_key()]), paper.TABLE_III.get(mr, {}).get(c.method),
                     evals[c.eval_key()]) for c in sel]  # fmt: skip
            lines += [f"## Table III — {POINTS.get(mr, f'mask ratio {mr:g}')}", ""]
            _table(lines, data, cfg.eval_seeds)
            outcome = _outcome(data, f"mask ratio {mr:g}")
            lines += ["", outcome, ""] if outcome else [""]
    if "IV" in by_table:
        data = [(c.label, _stats(evals[c.eval_key()]), paper.TABLE_IV.get(c.label), evals[c.eval_key()])
                for c in by_table["IV"]]  # fmt: skip
        lines += ["## Table IV — sensitivity of HPPO-AT (medium compression unless the row says otherwise)", ""]
        _table(lines, data, cfg.eval_seeds, with_t=False)
        lines += [""]
    for mr in cfg.mask_ratios:
        if "V" in by_table:
            sel = [c for c in by_table["V"] if c.mask_ratio == mr]
            data = [(NAMES[c.method], _stats(evals[c.eval_key()]), paper.TABLE_V.get(mr, {}).get(c.method),
                     evals[c.eval_key()]) for c in sel]  # fmt: skip
            lines += [f"## Table V — ablations, {POINTS.get(mr, f'mask ratio {mr:g}')}", ""]
            _table(lines, data, cfg.eval_seeds)
            lines += [""]
    lines += _findings(by_table, evals)
    if skipped:
        lines += ["## Not run", ""]
        for c, why in skipped:
            point = f"{NAMES.get(c.method, c.label)} at mask ratio {c.mask_ratio:g}"
            row = f"row {c.label}" if c.table == "IV" else point
            lines.append(f"- Table {c.table}, {row}: {why}.")
        lines += [""]
    pngs = _figures(cfg, rows, evals, figs)
    if pngs:
        lines += ["## Figures", ""]
        lines += [f"![{p.stem}](results/{p.name})" for p in pngs]
        lines += [""]
    cfg.results.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(cfg.results, "\n".join(lines))
    print(f"wrote {cfg.results}")
    return cfg.results


def _figures(cfg: ReproduceCfg, rows: list[Cell], evals: dict, folder: Path) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no figures (pip install matplotlib)")
        return []
    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        path = folder / name
        fig.tight_layout()
        fig.savefig(path, dpi=80)
        plt.close(fig)
        written.append(path)

    # Fig. 4: training curves of the learned rows of Table III
    learned = [c for c in rows if c.table == "III" and c.algo]
    if learned:
        fig, axes = plt.subplots(1, len(cfg.mask_ratios), figsize=(6 * len(cfg.mask_ratios), 4), squeeze=False)
        for ax, mr in zip(axes[0], cfg.mask_ratios, strict=True):
            for c in (c for c in learned if c.mask_ratio == mr):
                metrics = cfg.out / "runs" / c.run_key(cfg.train_seeds[0]) / "metrics.jsonl"
                if metrics.exists():
                    r = [json.loads(x) for x in metrics.read_text().splitlines()]
                    ax.plot([x["iteration"] for x in r], [100 * x["reward_per_slot"] for x in r], label=NAMES[c.method])
            ax.set(title=f"Fig. 4: training, mask ratio {mr:g}", xlabel="iteration", ylabel="reward per 100 slots")
            ax.legend()
        save(fig, "fig4_training.png")
    panels = {"ap": ("AP", 1.0), "tchebycheff": ("Tchebycheff distance", 1.0), "latency_s": ("latency (ms)", 1e3)}

    def stepwise(sel: list[Cell], keys: tuple[str, ...], label, title: str, name: str) -> None:
        """One panel per quantity of ``keys``, one line of 10-slot means per row of ``sel``."""
        fig, axes = plt.subplots(1, len(keys), figsize=(5 * len(keys), 4))
        for c in sel:
            s = evals[c.eval_key()]["stepwise_10"]
            x = [10 * i + 5 for i in range(len(s["ap"]))]
            for ax, key in zip(axes, keys, strict=True):
                ax.plot(x, [v * panels[key][1] for v in s[key]], marker="o", label=label(c))
        for ax, key in zip(axes, keys, strict=True):
            ax.set(xlabel="slot (10-slot means)", ylabel=panels[key][0])
        axes[0].legend(fontsize=7)
        fig.suptitle(title)
        save(fig, name)

    # Fig. 6: step-wise AP, Tchebycheff and latency of Table III's rows
    for mr in cfg.mask_ratios:
        sel = [c for c in rows if c.table == "III" and c.mask_ratio == mr]
        if sel:
            stepwise(sel, ("ap", "tchebycheff", "latency_s"), lambda c: NAMES[c.method],
                     f"Fig. 6: step-wise performance, mask ratio {mr:g}", f"fig6_stepwise_mr{mr:g}.png")  # fmt: skip
    # Figs. 7-9: HPPO-AT under weights, partner types, compression points
    for prefix, name in (("weights", "fig7_weights"), ("partners", "fig8_partners"), ("mask ratio", "fig9_tau")):
        sel = [c for c in rows if c.table == "IV" and c.label.startswith(prefix)]
        if sel:
            stepwise(sel, ("ap", "latency_s"), lambda c: c.label, f"HPPO-AT, {prefix}", f"{name}.png")
    return written
