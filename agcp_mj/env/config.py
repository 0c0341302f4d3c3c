"""Configuration of the decision environment (paper Sec. II-D and III-A).

The paper gives no values for SINR_min, Conf_min, B_min and L_max; the defaults below are this testbed's,
chosen so that each constraint binds sometimes on the default expressway (see docs/env.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from agcp_mj.checks import check, check_min
from agcp_mj.comm.config import RadioCfg
from agcp_mj.compute.config import ComputeCfg

AP_BOUNDS = ("subsets", "anchors")


@dataclass(frozen=True, kw_only=True)
class EnvCfg:
    """The two-level decision problem: intervals, episode, constraints C3-C8, reward weights."""

    intervals: tuple[int, ...] = (1, 2, 3, 4, 5)
    """The admissible cooperation update intervals K (slots), the high level's actions."""
    high_level_period: int = 4
    """P: low-level decisions per high-level decision."""
    episode_slots: int = 100
    """Slots per episode (100 x 200 ms = 20 s)."""
    weights: tuple[float, float] = (5.0, 1.0)
    """lambda_AP : lambda_L of the Tchebycheff reward (paper default 5:1), normalised to sum to 1."""
    mask_ratio: float = 0.98
    """Operating point of the senders' threshold tau, named by its mask ratio on held-out data (the trace
    holds tau for each recorded ratio; the paper's two are 0.78 and 0.98)."""
    sinr_min_db: float = 0.0
    """C5: a candidate whose SINR at its fair-share bandwidth is below this is unavailable."""
    conf_min: float = 0.1
    """C6: a candidate whose peak confidence max C_k is below this is unavailable (it sees no vehicle)."""
    b_min_mhz: float = 20.0
    """C7: each partner needs at least this bandwidth; at most floor(B_total,type / B_min) partners of a type
    (the excess, lowest rate first, is dropped)."""
    l_max_s: float = 0.1
    """C8: the ego waits at most this long; a partner whose message would come later is dropped from the
    fusion and the slot's latency is L_max."""
    high_history: int = 8
    """H: the ``high_hist`` observation group holds the high-level state at this episode's last H - 1
    high-level decision points and the current one (zeros before the first; the HPPO-GRU high level reads
    it)."""
    partners: tuple[str, ...] = ("cav", "rsu", "uav")
    """Candidate types the ego may cooperate with (the paper's collaborator types, Table IV: ``cav``;
    ``cav rsu``; ``cav uav``; ``cav rsu uav``): the others are never available."""
    ap_bounds: str = "subsets"
    """Per-slot AP_max / AP_min of d_AP: ``subsets`` = over every subset of the available candidates
    (exact; trace mode, or live mode at 2^C fusions per slot); ``anchors`` = over the ego alone and all
    available candidates (two fusions; fast live mode)."""
    radio: RadioCfg = field(default_factory=RadioCfg)
    compute: ComputeCfg = field(default_factory=ComputeCfg)

    def __post_init__(self) -> None:
        check(
            len(self.intervals) > 0 and all(k >= 1 for k in self.intervals),
            self,
            "intervals",
            f"needs positive slot counts, got {self.intervals}",
        )
        check(len(set(self.intervals)) == len(self.intervals), self, "intervals", f"repeats values: {self.intervals}")
        check_min(self, ("high_level_period", "episode_slots", "high_history"), 1)
        check(
            len(self.weights) == 2 and min(self.weights) >= 0 and sum(self.weights) > 0,
            self,
            "weights",
            f"needs two non-negative weights, not both 0, got {self.weights}",
        )
        check(0.0 <= self.mask_ratio <= 1.0, self, "mask_ratio", f"must be in [0, 1], got {self.mask_ratio}")
        check_min(self, ("conf_min", "b_min_mhz"), 0.0)
        check_min(self, ("l_max_s",), 0.0, strict=True)
        check(
            len(self.partners) > 0 and set(self.partners) <= {"cav", "rsu", "uav"},
            self,
            "partners",
            f"must name some of cav, rsu, uav, got {self.partners}",
        )
        check(self.ap_bounds in AP_BOUNDS, self, "ap_bounds", f"must be one of {AP_BOUNDS}, got {self.ap_bounds!r}")

    @property
    def lambdas(self) -> tuple[float, float]:
        """(lambda_AP, lambda_L), normalised to sum to 1."""
        total = sum(self.weights)
        return self.weights[0] / total, self.weights[1] / total
