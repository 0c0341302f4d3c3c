"""The slot model and the two-level decision logic on synthetic traces: the reward of a step by hand, the
constraints C3-C8, switching, the high-level period, determinism."""

import dataclasses
import types

import pytest
import torch

from agcp_mj.agents import TYPE_CAV, TYPE_RSU, TYPE_UAV
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.core import DecisionCore
from agcp_mj.env.replay import TraceSource
from agcp_mj.env.slot import allowed_subsets, c7_limits, subset_bounds
from agcp_mj.env.trace import load_trace_set, save_trace
from agcp_mj.perception.subsets import all_subsets
from tests.env.conftest import synthetic_trace

CFG = EnvCfg(episode_slots=10, l_max_s=0.1, b_min_mhz=20.0, conf_min=0.1)


def core_for(tmp_path, data=None, cfg=CFG, seed=0, **kwargs) -> DecisionCore:
    save_trace(tmp_path / "episode_000000.npz", data if data is not None else synthetic_trace())
    traces = load_trace_set(tmp_path)
    src = TraceSource(
        traces, cfg, kwargs.pop("num_envs", 1), seed=seed, params="recorded", random_windows=False, **kwargs
    )
    core = DecisionCore(cfg, src)
    core.slot_log = []
    return core


def test_reward_of_a_step_matches_a_hand_computation(tmp_path):
    data = synthetic_trace()
    core = core_for(tmp_path, data)
    core.step(torch.tensor([0]), torch.tensor([[True, False, True]]))  # k = 1: one slot
    s = core.slot_log[0]
    fused = s["fused"][0]
    code = int(fused[0]) + 4 * int(fused[2])
    ap = float(data["ap"][0, 1, 0, code])  # slot 0, tau index 1 (mask ratio 0.98), delivered at once
    assert float(s["ap"][0]) == pytest.approx(ap)
    avail = s["available"][0]
    allowed = [c for c in range(8) if all(avail[i] or not (c >> i) & 1 for i in range(3))]
    ap_max, ap_min = max(data["ap"][0, 1, 0, allowed]), min(data["ap"][0, 1, 0, allowed])
    pre, post0 = 1e9 / 10e12, 5e9 / 10e12
    n = int(fused.sum())
    post = (5e9 + 6e8 * n) / 10e12
    task = [3.6e9 / 10e12 + data["payload_bits"][0, 1, i] / float(s["rate_bps"][0, i]) for i in range(3) if fused[i]]
    latency = 0.010 * bool(s["configured"][0].any()) + max([pre, *task]) + post
    assert float(s["latency_s"][0]) == pytest.approx(latency, rel=1e-9)
    d_ap = (ap_max - ap) / (ap_max - ap_min)
    d_l = (latency - pre - post0) / (0.1 - pre - post0)
    assert float(s["reward"][0]) == pytest.approx(-max(5 / 6 * d_ap, 1 / 6 * d_l), rel=1e-6)


def test_subset_bounds_look_only_at_the_subsets_a_decision_can_end_with():
    ap = torch.tensor([[0.5, 0.9, 0.2, 0.95, 0.1, 1.0, 0.3, 0.4]])
    cavs = (TYPE_CAV,) * 3
    hi, lo = subset_bounds(ap, allowed_subsets(torch.tensor([[True, False, True]]), cavs, None))  # 0, 1, 4, 5
    assert float(hi) == pytest.approx(1.0) and float(lo) == pytest.approx(0.1)
    hi, lo = subset_bounds(ap, allowed_subsets(torch.tensor([[False, False, False]]), cavs, None))
    assert float(hi) == float(lo) == pytest.approx(0.5)
    # C7: the CAV pool gives B_min to one partner only, so {0, 2} (AP 1.0) and {0, 1, 2} are out of reach
    one_cav = torch.tensor([[1, 9, 9]])
    allowed = allowed_subsets(torch.tensor([[True, True, True]]), cavs, one_cav)
    assert torch.nonzero(allowed[0]).flatten().tolist() == [0, 1, 2, 4]
    hi, lo = subset_bounds(ap, allowed)
    assert float(hi) == pytest.approx(0.9) and float(lo) == pytest.approx(0.1)


def test_c7_subset_mask_counts_each_type_against_its_limit():
    link_type = torch.tensor([TYPE_CAV, TYPE_CAV, TYPE_CAV, TYPE_UAV, TYPE_UAV, TYPE_RSU])
    gen = torch.Generator().manual_seed(3)
    limit = torch.randint(0, 5, (64, 3), generator=gen)
    available = torch.ones(64, 6, dtype=torch.bool)
    members = all_subsets(6, "cpu").long()  # [S, C]
    per_type = torch.stack([members[:, link_type == t].sum(-1) for t in range(3)], dim=-1)  # [S, types]
    expect = (per_type[None] <= limit[:, None, :]).all(-1)
    assert torch.equal(allowed_subsets(available, tuple(link_type.tolist()), limit), expect)


def test_c7_limits_come_from_the_pools_and_b_min():
    inp = types.SimpleNamespace(pool_hz=torch.tensor([[60e6, 100e6, 45e6]]))
    assert c7_limits(CFG, inp).tolist() == [[3, 5, 2]]  # B_min 20 MHz
    assert c7_limits(dataclasses.replace(CFG, b_min_mhz=0.0), inp) is None


def test_unavailable_partners_are_dropped_and_reported(tmp_path):
    data = synthetic_trace()
    data["conf_peak"][:, 1] = 0.01  # candidate 1 sees nothing confidently: C6 fails
    core = core_for(tmp_path, data)
    _, _, info = core.step(torch.tensor([4]), torch.ones(1, 3, dtype=torch.bool))  # k = 5
    assert not any(bool(s["fused"][0, 1]) for s in core.slot_log)
    assert not any(bool(s["available"][0, 1]) for s in core.slot_log)
    assert int(info["drop_unavailable"][0]) >= 5  # once per slot


def test_bandwidth_limit_keeps_the_fastest_partners_of_a_type(tmp_path):
    data = synthetic_trace(candidates=4)  # candidate types: CAV, UAV, RSU, CAV
    data["cav_state"][:] = 0  # both CAV links LoS: the nearer one has the higher rate
    data["pool_hz"][0] = 50e6  # with B_min = 30 MHz the CAV pool serves floor(50 / 30) = 1 partner
    data["conf_peak"][:] = 0.9
    core = core_for(tmp_path, data, cfg=dataclasses.replace(CFG, b_min_mhz=30.0, sinr_min_db=-100.0))
    _, _, info = core.step(torch.tensor([0]), torch.ones(1, 4, dtype=torch.bool))
    s = core.slot_log[0]
    assert bool(s["available"][0, 0]) and bool(s["available"][0, 3])
    assert int(s["configured"][0, [0, 3]].sum()) == 1 and int(info["drop_bandwidth"][0]) == 1
    rates = [float(r) for r in s["rate_bps"][0, [0, 3]]]
    assert max(rates) > 0
    assert bool(s["configured"][0, 0])


def test_a_late_partner_is_dropped_and_the_ego_waits_until_the_deadline(tmp_path):
    data = synthetic_trace()
    data["payload_bits"][:] = 5e8  # seconds on any link
    core = core_for(tmp_path, data)
    _, _, info = core.step(torch.tensor([0]), torch.ones(1, 3, dtype=torch.bool))
    s = core.slot_log[0]
    assert bool(s["configured"][0].any()) and not bool(s["fused"][0].any())
    assert float(s["latency_s"][0]) == pytest.approx(0.1)
    assert int(info["drop_late"][0]) == int(s["configured"][0].sum())


def test_switching_costs_only_when_the_set_changes(tmp_path):
    data = synthetic_trace()
    data["conf_peak"][:] = 0.9
    data["pos"][:, 1:, :] = data["pos"][:1, 1:, :]  # candidates parked near the ego: always available
    data["pos"][:, 0, :] = data["pos"][0, 0, :]
    core = core_for(tmp_path, data)
    x = torch.tensor([[True, False, False]])
    core.step(torch.tensor([2]), x)  # k = 3
    core.step(torch.tensor([0]), x)  # not a high turn: k stays 3
    switches = [float(s["switch_s"][0]) for s in core.slot_log]
    assert len(switches) == 6 and switches[0] == pytest.approx(0.010) and switches[1:] == [0.0] * 5
    core.step(torch.tensor([0]), torch.tensor([[False, True, False]]))
    assert float(core.slot_log[6]["switch_s"][0]) == pytest.approx(0.010)


def test_high_level_period_and_its_reward(tmp_path):
    core = core_for(tmp_path, cfg=dataclasses.replace(CFG, episode_slots=12, high_level_period=2))
    x = torch.tensor([[True, True, False]])
    assert bool(core.observe()["high_turn"][0])
    r1, _, i1 = core.step(torch.tensor([1]), x)  # k = 2
    assert int(i1["k"][0]) == 2 and not bool(i1["high_done"][0]) and not bool(core.high_turn[0])
    r2, _, i2 = core.step(torch.tensor([4]), x)  # ignored: still k = 2
    assert int(i2["k"][0]) == 2 and bool(i2["high_done"][0])
    assert float(i2["high_reward"][0]) == pytest.approx(float(r1 + r2))
    assert bool(core.high_turn[0])
    high = core.observe()["high"][0]
    assert float(high[-3]) == pytest.approx(2 / 5)  # k_prev / max K
    assert float(high[-1]) == pytest.approx(float(r1 + r2) / 4)  # R^h_prev per slot
    _, _, i3 = core.step(torch.tensor([4]), x)  # high turn: k = 5
    assert int(i3["slots"][0]) == 5
    _, done, i4 = core.step(torch.tensor([0]), x)  # 3 slots left: the interval is cut at the episode end
    assert int(i4["slots"][0]) == 3 and bool(done[0]) and bool(i4["high_done"][0])
    with pytest.raises(ValueError, match="interval index"):
        core.step(torch.tensor([7]), x)


def test_reruns_with_one_seed_are_identical(tmp_path):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=30))
    save_trace(tmp_path / "episode_000001.npz", synthetic_trace(1, slots=30))
    traces = load_trace_set(tmp_path)

    def run(seed: int) -> list[float]:
        core = DecisionCore(CFG, TraceSource(traces, CFG, 4, seed=seed))
        gen = torch.Generator().manual_seed(0)
        out = []
        for _ in range(12):
            r, done, _ = core.step(torch.randint(5, (4,), generator=gen), torch.rand(4, 3, generator=gen) < 0.5)
            out += r.tolist()
            core.reset(torch.nonzero(done).flatten())
        return out

    assert run(1) == run(1)
    assert run(1) != run(2)


def test_partner_types_outside_the_configured_ones_are_never_available(tmp_path):
    import dataclasses

    from agcp_mj.agents import AGENT_NAMES
    from agcp_mj.env import AgcpVecEnv, load_trace_set, save_trace
    from agcp_mj.env.trace import synthetic_trace

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=100, candidates=7, taus=3))
    traces = load_trace_set(tmp_path)
    base = AgcpVecEnv.from_traces(traces, EnvCfg(), num_envs=16, seed=0)
    types = [AGENT_NAMES[t] for t in base.source.link_type.tolist()]
    assert {"cav", "rsu", "uav"} <= set(types)
    open_all = base.get_observations()["available"]
    for partners in (("cav",), ("cav", "uav"), ("cav", "rsu")):
        env = AgcpVecEnv.from_traces(traces, dataclasses.replace(EnvCfg(), partners=partners), num_envs=16, seed=0)
        avail = env.get_observations()["available"]
        for c, name in enumerate(types):
            if name in partners:
                assert torch.equal(avail[:, c], open_all[:, c])  # the others' rules are unchanged
            else:
                assert not avail[:, c].any()
    with pytest.raises(ValueError, match="partners"):
        EnvCfg(partners=("bus",))
