"""FLOP counting on real modules and the latency synthesis (Sec. II-C-1, II-C-3, Eq. 16)."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agcp_mj.compute import (
    comp_latency_s,
    count_flops,
    data_ready_latency_s,
    ego_flops,
    fusion_flops_table,
    sender_flops,
    sender_task_latency_s,
    switching_latency_s,
    total_latency_s,
)

T = lambda *x: torch.tensor(x, dtype=torch.float64)  # noqa: E731


def test_flops_of_small_modules():
    assert count_flops(torch.nn.Linear(10, 20), torch.zeros(4, 10)) == 2 * 4 * 10 * 20
    conv = torch.nn.Conv2d(3, 8, 3, padding=1)
    assert count_flops(conv, torch.zeros(1, 3, 16, 16)) == 2 * 16 * 16 * 8 * 3 * 9
    # fusion of k maps with a 1x1 conv over the concatenation: cost grows with k
    table = fusion_flops_table(lambda k: lambda: torch.nn.Conv2d(4 * k, 4, 1)(torch.zeros(1, 4 * k, 8, 8)), 4)
    assert table.tolist() == [2 * 64 * 4 * 4 * k for k in range(1, 5)]


def test_workloads_and_computation_latency():
    assert float(sender_flops(T(3e9), T(1e8))) == 3.1e9
    table = T(1e9, 2e9, 3e9)  # Phi_fusion(1..3)
    assert ego_flops(T(5e9), table, torch.tensor([0, 2])).tolist() == [6e9, 8e9]
    assert float(comp_latency_s(T(6e12), T(12.0))) == pytest.approx(0.5)


def test_latency_synthesis():
    ego = T(0.02, 0.02)
    task = sender_task_latency_s(T(0.01, 0.02, 0.03), T(0.04, 0.005, 0.0))[None].expand(2, 3)
    selected = torch.tensor([[True, True, False], [False, False, False]])
    ready = data_ready_latency_s(ego, task, selected)
    assert ready.tolist() == pytest.approx([0.05, 0.02])
    switch = switching_latency_s(selected, torch.tensor([[True, True, False], [True, False, False]]), 0.01)
    assert switch.tolist() == [0.0, 0.01]
    assert total_latency_s(switch, ready, T(0.003, 0.003)).tolist() == pytest.approx([0.053, 0.033])


@settings(max_examples=60, deadline=None)
@given(
    ego=st.floats(0.0, 0.1),
    tasks=st.lists(st.floats(0.0, 0.5), min_size=1, max_size=7),
    data=st.data(),
    post=st.floats(0.0, 0.05),
)
def test_total_latency_bounds_its_parts_and_switching_needs_a_change(ego, tasks, data, post):
    n = len(tasks)
    selected = torch.tensor([data.draw(st.lists(st.booleans(), min_size=n, max_size=n))])
    previous = torch.tensor([data.draw(st.lists(st.booleans(), min_size=n, max_size=n))])
    task = torch.tensor([tasks], dtype=torch.float64)
    ready = data_ready_latency_s(T(ego), task, selected)
    switch = switching_latency_s(selected, previous, 0.01)
    total = total_latency_s(switch, ready, T(post))
    assert total >= ready and total >= switch and total >= post and ready >= ego
    assert all(total >= t for t, s in zip(tasks, selected[0].tolist(), strict=True) if s)
    assert (float(switch) > 0) == bool(torch.any(selected != previous))
    assert float(switching_latency_s(selected, selected, 0.01)) == 0.0
