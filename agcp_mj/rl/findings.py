"""The paper's eight qualitative findings (Sec. IV), each checked on a set of Tables III-V: holds, does not
hold, or not run (a row it needs is missing), with the numbers it was decided on.

Each table is given as the paper's are in ``agcp_mj.rl.paper``: Tables III and V {mask ratio: {method:
(AP, latency in ms, Tchebycheff distance)}}, Table IV {row label: (AP, latency, None)}. Every test compares
means, and each is worded so that the paper's own numbers satisfy it (tested): where the paper's text says
more than its tables show (Table IV's latency rises from 5:1 to 3:1; HPPO loses to HSAC at 0.78), the test
is the weaker statement the tables do support.
"""

from __future__ import annotations

from dataclasses import dataclass

from agcp_mj.env.config import NOVELTY_RULE, ORACLE
from agcp_mj.rl.rows import NAMES

Point = tuple[float, float, float | None]
"""(AP, end-to-end latency in ms, Tchebycheff distance or None)."""
Table = dict[str, Point]

PPO_FAMILY = ("hppo-at", "hppo-gru", "hppo")
OFF_POLICY = ("hsac", "hddpg", "htd3")
"""The paper's off-policy actor-critic baselines (HDQN and HIMPALA are neither family)."""
NON_LEARNING = ("frequent-random", "infrequent-random", "full-coop", "no-coop", "all-random")
ABLATIONS = ("hppo", "nofusion-at", "fix-frequency")
"""Table V's rows that each remove one part of HPPO-AT (Fix-All removes two)."""
WEIGHTS = ("weights 5:1", "weights 1:1", "weights 1:5")
"""Table IV's weight rows from AP-heavy to latency-heavy (3:1 and 1:3 left out: the paper's latency rises
from 5:1 to 3:1)."""
COLLAPSE = ("weights 1:3", "weights 1:5")
COLLAPSE_LATENCY = 1.05
"""A weight row has collapsed to No-Coop when its latency is at most this factor above No-Coop's."""
PARTNER_ROWS = ("partners cav", "partners cav rsu", "partners cav uav", "partners cav rsu uav")
MASK_ROWS = ("mask ratio 0", "mask ratio 0.78", "mask ratio 0.98")


@dataclass(frozen=True)
class Finding:
    claim: str
    verdict: str
    """``holds``, ``does not hold`` or ``not run``."""
    numbers: str


def _verdict(ok: bool) -> str:
    return "holds" if ok else "does not hold"


def _missing(claim: str, what: str) -> Finding:
    return Finding(claim, "not run", f"needs {what}")


def _t(p: Point) -> float:
    if p[2] is None:
        raise ValueError("a Tchebycheff distance is needed")
    return p[2]


def _points(tables: dict[float, Table], rows: tuple[str, ...]) -> list[float]:
    """The operating points at which every one of ``rows`` was run."""
    return [mr for mr in sorted(tables, reverse=True) if all(r in tables[mr] for r in rows)]


def hppo_at_best(t3: dict[float, Table]) -> Finding:
    claim = "HPPO-AT has the smallest Tchebycheff distance of Table III at every operating point"
    mrs = [mr for mr in _points(t3, ("hppo-at",)) if len(t3[mr]) > 1]
    if not mrs:
        return _missing(claim, "Table III with HPPO-AT")
    ok, parts = True, []
    for mr in mrs:
        paper_rows = ((_t(p), m) for m, p in t3[mr].items() if m not in ("hppo-at", ORACLE, NOVELTY_RULE))
        other, t = min(paper_rows)  # the rows the paper has: not the hindsight ceiling, not the novelty rule
        ok &= _t(t3[mr]["hppo-at"]) < other
        parts.append(f"{mr:g}: HPPO-AT {_t(t3[mr]['hppo-at']):.4f}, best other {NAMES[t]} {other:.4f}")
    return Finding(claim, _verdict(ok), "; ".join(parts))


def no_coop_fastest(t3: dict[float, Table]) -> Finding:
    claim = "No-Coop has the lowest latency of Table III"
    mrs = _points(t3, ("no-coop",))
    if not mrs:
        return _missing(claim, "Table III with No-Coop")
    ok, parts = True, []
    for mr in mrs:
        latency, fastest = min((p[1], m) for m, p in t3[mr].items() if m != "no-coop")
        ok &= t3[mr]["no-coop"][1] <= latency
        parts.append(f"{mr:g}: No-Coop {t3[mr]['no-coop'][1]:.2f} ms, fastest other {NAMES[fastest]} {latency:.2f} ms")
    return Finding(claim, _verdict(ok), "; ".join(parts))


def full_coop_slowest(t3: dict[float, Table]) -> Finding:
    claim = "Full-Coop has the highest latency of the non-learning rows"
    mrs = _points(t3, NON_LEARNING)
    if not mrs:
        return _missing(claim, "Table III's non-learning rows")
    ok, parts = True, []
    for mr in mrs:
        latency, slowest = max((t3[mr][m][1], m) for m in NON_LEARNING if m != "full-coop")
        ok &= t3[mr]["full-coop"][1] >= latency
        parts.append(
            f"{mr:g}: Full-Coop {t3[mr]['full-coop'][1]:.2f} ms, slowest other {NAMES[slowest]} {latency:.2f} ms"
        )
    return Finding(claim, _verdict(ok), "; ".join(parts))


def compression_trade_off(t4: Table) -> Finding:
    claim = "Less compression gives more AP and more latency (Table IV, mask ratio 0 / 0.78 / 0.98)"
    if not all(r in t4 for r in MASK_ROWS):
        return _missing(claim, "Table IV's mask-ratio rows")
    ap, latency = [t4[r][0] for r in MASK_ROWS], [t4[r][1] for r in MASK_ROWS]
    ok = ap[0] > ap[1] > ap[2] and latency[0] > latency[1] > latency[2]
    numbers = "AP " + " / ".join(f"{a:.4f}" for a in ap) + ", latency " + " / ".join(f"{x:.2f}" for x in latency)
    return Finding(claim, _verdict(ok), numbers + " ms")


def latency_weight(t4: Table, t3: dict[float, Table]) -> Finding:
    claim = "A heavier latency weight gives less AP and less latency; at 1:3 and 1:5 HPPO-AT falls back to No-Coop"
    if not all(r in t4 for r in (*WEIGHTS, *COLLAPSE)):
        return _missing(claim, "Table IV's weight rows")
    no_coop = t3.get(0.78, {}).get("no-coop")
    if no_coop is None:
        return _missing(claim, "Table III's No-Coop at mask ratio 0.78")
    ap, latency = [t4[r][0] for r in WEIGHTS], [t4[r][1] for r in WEIGHTS]
    falls = ap[0] >= ap[1] >= ap[2] and latency[0] >= latency[1] >= latency[2]
    collapsed = all(t4[r][1] <= COLLAPSE_LATENCY * no_coop[1] for r in COLLAPSE)
    numbers = (f"5:1 / 1:1 / 1:5: AP {' / '.join(f'{a:.4f}' for a in ap)}, latency "
               f"{' / '.join(f'{x:.2f}' for x in latency)} ms; 1:3 and 1:5 at {t4[COLLAPSE[0]][1]:.2f} and "
               f"{t4[COLLAPSE[1]][1]:.2f} ms against No-Coop's {no_coop[1]:.2f} ms")  # fmt: skip
    return Finding(claim, _verdict(falls and collapsed), numbers)


def partner_types(t4: Table) -> Finding:
    claim = "Partner sets with UAVs give the highest AP, CAVs with the RSU the lowest latency (Table IV)"
    if not all(r in t4 for r in PARTNER_ROWS):
        return _missing(claim, "Table IV's partner rows")
    best_ap = max(PARTNER_ROWS, key=lambda r: t4[r][0])
    fastest = min(PARTNER_ROWS, key=lambda r: t4[r][1])
    ok = "uav" in best_ap and fastest == "partners cav rsu"
    numbers = ", ".join(f"{r.removeprefix('partners ')} {t4[r][0]:.4f} @ {t4[r][1]:.2f} ms" for r in PARTNER_ROWS)
    return Finding(claim, _verdict(ok), numbers)


def ablations(t5: dict[float, Table]) -> Finding:
    claim = ("Fix-All is the worst of Table V, Fix-Frequency is worse than HPPO-AT, and NoFusionAT loses the "
             "most AP of the single ablations")  # fmt: skip
    mrs = _points(t5, ("hppo-at", "fix-all", *ABLATIONS))
    if not mrs:
        return _missing(claim, "every row of Table V (NoFusionAT needs max-fusion traces)")
    ok, parts = True, []
    for mr in mrs:
        t = t5[mr]
        worst = max(t, key=lambda m: _t(t[m]))
        drops = {m: t["hppo-at"][0] - t[m][0] for m in ABLATIONS}
        ok &= (
            worst == "fix-all"
            and _t(t["fix-frequency"]) > _t(t["hppo-at"])
            and max(drops, key=drops.get) == "nofusion-at"
        )
        ap = ", ".join(f"{NAMES[m]} {-d:+.4f}" for m, d in drops.items())
        ff, ours = _t(t["fix-frequency"]), _t(t["hppo-at"])
        parts.append(f"{mr:g}: largest distance {NAMES[worst]} {_t(t[worst]):.4f}; Fix-Frequency {ff:.4f} vs "
                     f"HPPO-AT {ours:.4f}; AP against HPPO-AT {ap}")  # fmt: skip
    return Finding(claim, _verdict(ok), "; ".join(parts))


def ppo_beats_off_policy(t3: dict[float, Table]) -> Finding:
    claim = "The PPO family (HPPO-AT, HPPO-GRU, HPPO) beats the off-policy learners (HSAC, HDDPG, HTD3) on average"
    mrs = _points(t3, (*PPO_FAMILY, *OFF_POLICY))
    if not mrs:
        return _missing(claim, "Table III's PPO-family and off-policy rows")
    ok, parts = True, []
    for mr in mrs:
        ppo = sum(_t(t3[mr][m]) for m in PPO_FAMILY) / len(PPO_FAMILY)
        off = sum(_t(t3[mr][m]) for m in OFF_POLICY) / len(OFF_POLICY)
        ok &= ppo < off
        parts.append(f"{mr:g}: mean Tchebycheff {ppo:.4f} vs {off:.4f}")
    return Finding(claim, _verdict(ok), "; ".join(parts))


def paper_findings(t3: dict[float, Table], t4: Table, t5: dict[float, Table]) -> list[Finding]:
    """The eight findings, in the paper's order."""
    return [hppo_at_best(t3), no_coop_fastest(t3), full_coop_slowest(t3), compression_trade_off(t4),
            latency_weight(t4, t3), partner_types(t4), ablations(t5), ppo_beats_off_policy(t3)]  # fmt: skip
