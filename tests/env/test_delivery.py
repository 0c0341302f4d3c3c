"""Latency that costs AP: the interpolation between the delays of the grid, and what it does in the env."""

import dataclasses

import pytest
import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.core import DecisionCore
from agcp_mj.env.delivery import delivered_ap
from agcp_mj.env.replay import TraceSource
from agcp_mj.env.trace import load_trace_set, save_trace, synthetic_trace

DELAYS = torch.tensor([0.0, 0.1, 0.3], dtype=torch.float64)


def test_an_ap_delivered_between_two_delays_of_the_grid_lies_between_their_aps():
    ap = torch.tensor([[0.9, 0.7, 0.1]], dtype=torch.float64).expand(5, 3)
    latency = torch.tensor([0.0, 0.05, 0.1, 0.2, 0.6], dtype=torch.float64)
    got = delivered_ap(ap, DELAYS, latency)
    assert got.tolist() == pytest.approx([0.9, 0.8, 0.7, 0.4, 0.1])  # beyond the grid: its last point
    assert delivered_ap(ap[:, :1], DELAYS[:1], latency).tolist() == pytest.approx([0.9] * 5)


def test_with_delivery_delay_the_env_scores_the_ap_at_the_slots_latency(tmp_path):
    data = synthetic_trace(slots=12)
    save_trace(tmp_path / "episode_000000.npz", data)
    traces = load_trace_set(tmp_path)
    results = {}
    for on in (False, True):
        cfg = EnvCfg(episode_slots=10, delivery_delay=on, l_max_s=0.3)
        core = DecisionCore(cfg, TraceSource(traces, cfg, 1, params="recorded", random_windows=False))
        core.slot_log = []
        core.step(torch.tensor([0]), torch.tensor([[True, True, True]]))
        results[on] = core.slot_log[0]
    code = int(sum(1 << i for i in range(3) if results[True]["fused"][0, i]))
    grid = torch.as_tensor(data["ap"][0, 1, :, code]).double()[None]
    latency = results[True]["latency_s"]
    assert float(results[False]["ap"][0]) == pytest.approx(float(grid[0, 0]))  # off: delivered at once
    assert float(results[True]["ap"][0]) == pytest.approx(float(delivered_ap(grid, DELAYS, latency)[0]))
    assert float(results[True]["ap_at_once"][0]) == float(results[False]["ap"][0])


def test_delivery_delay_needs_traces_recorded_at_several_delays(tmp_path):
    data = synthetic_trace(slots=12)
    data.update(delays_s=data["delays_s"][:1], ap=data["ap"][:, :, :1])
    save_trace(tmp_path / "episode_000000.npz", data)
    cfg = EnvCfg(episode_slots=10, delivery_delay=True)
    source = TraceSource(load_trace_set(tmp_path), cfg, 1)
    with pytest.raises(ValueError, match="record the traces again"):
        DecisionCore(cfg, source)
    DecisionCore(dataclasses.replace(cfg, delivery_delay=False), source)
