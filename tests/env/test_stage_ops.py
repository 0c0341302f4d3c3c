"""Counting the torch operator calls of each live stage (``agcp bench env --live-ops``)."""

import torch

from agcp_mj.bench.env import stage_op_calls
from agcp_mj.env.live import StageTimer


def test_each_stage_counts_its_top_level_operator_calls_once():
    timer = StageTimer(torch.device("cpu"), enabled=True)
    x, w = torch.ones(4, 3), torch.ones(2, 3)
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        with timer("two adds"):
            y = x + 1
            y = y + 1
        with timer("one linear"):
            torch.nn.functional.linear(y, w)  # aten::linear calls aten::t and aten::matmul: one call
        torch.mul(x, 2)
    counts = stage_op_calls(prof.events())
    assert counts == {"two adds": 2, "one linear": 1, "outside the stages": 1}
    assert set(timer.seconds) == {"two adds", "one linear"}
