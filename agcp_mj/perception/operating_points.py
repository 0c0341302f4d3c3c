"""Operating points of the senders' threshold tau, each named by the mask ratio it gives on held-out data.

A detector's evaluation calibrates tau per mask ratio (``agcp_mj.perception.evaluate``); a loaded detector
and a trace set each carry theirs as ``OperatingPoints``, the one place a mask ratio is looked up.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


def operating_point(mask_ratios: Sequence[float], mask_ratio: float) -> int | None:
    """Index of ``mask_ratio`` among recorded operating points (equal within 1e-9), or None."""
    return next((i for i, r in enumerate(mask_ratios) if abs(float(r) - mask_ratio) < 1e-9), None)


@dataclass(frozen=True)
class OperatingPoints:
    """Mask ratios and the tau that gives each."""

    mask_ratios: tuple[float, ...]
    taus: tuple[float, ...]

    @classmethod
    def from_evaluation(cls, evaluation: dict | None) -> OperatingPoints:
        """The ``tau_for_mask_ratio`` table of a detector's evaluation (none without one)."""
        table = (evaluation or {}).get("tau_for_mask_ratio", {})
        return cls(tuple(float(r) for r in table), tuple(float(t) for t in table.values()))

    def index(self, mask_ratio: float) -> int:
        """The operating point of ``mask_ratio``; ``ValueError`` listing the recorded ones."""
        i = operating_point(self.mask_ratios, mask_ratio)
        if i is None:
            raise ValueError(f"no operating point for mask ratio {mask_ratio}; recorded: {list(self.mask_ratios)}")
        return i

    def tau(self, mask_ratio: float) -> float:
        """The tau that gives ``mask_ratio``."""
        return self.taus[self.index(mask_ratio)]

    def select(self, mask_ratios: Sequence[float]) -> dict[float, float]:
        """{mask ratio: tau} of the given ratios, in their order."""
        return {float(r): self.tau(r) for r in mask_ratios}
