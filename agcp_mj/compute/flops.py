"""FLOPs of perception modules, counted on the real torch modules with ``FlopCounterMode``."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch.utils.flop_counter import FlopCounterMode


def count_flops(fn: Callable[..., object], *inputs: torch.Tensor) -> int:
    """FLOPs of one call ``fn(*inputs)`` (a module or any callable), as counted by PyTorch's
    ``FlopCounterMode`` (matrix products and convolutions: 2 per multiply-add), without gradients."""
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        fn(*inputs)
    return int(counter.get_total_flops())


def fusion_flops_table(fuse: Callable[[int], Callable[[], object]], max_inputs: int) -> torch.Tensor:
    """Phi_fusion(k) for k = 1..max_inputs: ``fuse(k)`` returns a no-argument callable that fuses k feature
    maps (the ego's and k - 1 partners'); entry k - 1 of the result is its FLOP count."""
    return torch.tensor([count_flops(fuse(k)) for k in range(1, max_inputs + 1)], dtype=torch.float64)


def workload_flops(modules: Sequence[tuple[Callable[..., object], Sequence[torch.Tensor]]]) -> int:
    """Total FLOPs of several (callable, inputs) stages run one after another."""
    return sum(count_flops(fn, *inputs) for fn, inputs in modules)
