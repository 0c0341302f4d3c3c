"""Computing settings: Table I's capability ranges and the latency constants."""

from __future__ import annotations

from dataclasses import dataclass, field

from agcp_mj.agents import PerAgent, per_agent
from agcp_mj.checks import check, check_range


@dataclass(frozen=True, kw_only=True)
class ComputeCfg:
    """Computing capabilities (Table I, sampled per episode) and the latency synthesis constants."""

    tflops: PerAgent[tuple[float, float]] = field(default_factory=lambda: per_agent("tflops"))
    """Computing capability range of each agent type (Table I: CAV 6-15, RSU 30-80, UAV 6-12 TFLOPS)."""
    switch_latency_s: float = 0.010
    """Switching latency when the partner set changes (Table I: 10 ms)."""
    slot_s: float = 0.2
    """Decision slot (Table I: 200 ms)."""

    def __post_init__(self) -> None:
        for t, low_high in self.tflops.items():
            check_range(self, f"tflops.{t}", strict=True, value=low_high)
        check(self.switch_latency_s >= 0, self, "switch_latency_s", f"must be >= 0, got {self.switch_latency_s}")
        check(self.slot_s > 0, self, "slot_s", f"must be > 0, got {self.slot_s}")
