"""``agcp bench power`` on the shipped traces: the measures of how much the partner choice can matter."""

import torch

from agcp_mj.bench.config import PowerBenchCfg
from agcp_mj.bench.power import power_of, run_power_bench, subset_of
from agcp_mj.env.trace import load_trace_set
from agcp_mj.paths import asset_path


def test_subset_codes_name_the_candidates_of_each_type():
    link_type = torch.tensor([0, 0, 1, 2, 2])  # CAV, CAV, RSU, UAV, UAV
    assert subset_of(link_type, (0,)) == 0b00011 and subset_of(link_type, (2,)) == 0b11000
    assert subset_of(link_type, (0, 1, 2)) == 0b11111


def test_power_of_the_shipped_held_out_set(tmp_path):
    traces = load_trace_set(asset_path("traces", "attention_test"))
    p = power_of(traces, traces.tau_index(0.78), near_best=0.01)
    assert p["ego_only_ap"] < p["all_partner_ap"] <= p["best_subset_ap"] <= 1.0
    assert 0.0 < p["median_share_near_best"] <= 1.0 and 0.0 <= p["all_partner_best_share"] <= 1.0
    # a tolerance as wide as AP itself puts every subset near the best
    assert power_of(traces, 0, near_best=1.0)["median_share_near_best"] == 1.0
    out = run_power_bench(PowerBenchCfg(traces=(asset_path("traces", "max_test"),), envs=2, out=tmp_path / "p.json"))
    (row_78, row_98) = out["results"]
    assert row_78["mask_ratio"] == 0.78 and row_98["mask_ratio"] == 0.98
    assert row_78["uav_adds_to_cavs"] < 0  # max fusion: the UAVs' blind maps take AP from the CAVs
    assert out["config"]["traces"] == ["assets/traces/max_test"]  # no path of the machine
