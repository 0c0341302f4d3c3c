"""The paper's radio equations at hand-computed points, their monotonic properties, and link states from
the scene geometry."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agcp_mj.comm import (
    TYPE_CAV,
    TYPE_RSU,
    TYPE_UAV,
    comm_latency_s,
    expected_rate_bps,
    expected_received_power_w,
    fair_share_bandwidth_hz,
    free_space_loss_db,
    link_rate_bps,
    link_states,
    mask_payload_bits,
    payload_bits,
    sample_episode_params,
    shadowed_attenuation,
    sinr,
)
from agcp_mj.comm.config import RadioCfg
from agcp_mj.comm.links import (
    CAV_LOS,
    CAV_NLOS,
    CAV_NLOSV,
    cav_los_loss_db,
    cav_nlos_loss_db,
    cav_nlosv_loss_db,
    elevation_angle_deg,
    rsu_los_loss_db,
    rsu_los_probability,
    rsu_nlos_loss_db,
    uav_los_probability,
    uav_path_loss_db,
)
from agcp_mj.comm.visibility import cav_link_states
from agcp_mj.compute.config import ComputeCfg
from tests.lidar.scenes import caster_on

T = lambda *x: torch.tensor(x, dtype=torch.float64)  # noqa: E731


def test_shadowing_and_received_power_eq5():
    assert float(shadowed_attenuation(T(100.0), 0.0)) == pytest.approx(1e-10)
    assert float(shadowed_attenuation(T(100.0), 8.0)) == pytest.approx(
        1e-10 * math.exp(0.5 * (math.log(10) / 10 * 8) ** 2)
    )
    # 30 dBm = 1 W; half the time 100 dB, half 110 dB, no shadowing
    p = expected_received_power_w(T(30.0), T(0.5, 0.5), T(100.0, 110.0), T(0.0, 0.0))
    assert float(p) == pytest.approx(0.5e-10 + 0.5e-11)
    assert float(expected_received_power_w(T(30.0), T(1.0), T(100.0), T(0.0), 3.0, 3.0, 6.0)) == pytest.approx(1e-10)


def test_sinr_rate_and_latency_eq6():
    s = sinr(T(1e-12), T(1e6), 1e-20)
    assert float(s) == pytest.approx(100.0)
    assert float(sinr(T(1e-12), T(1e6), 1e-20, 1e-14)) == pytest.approx(50.0)
    assert float(expected_rate_bps(T(1e6), s)) == pytest.approx(1e6 * math.log2(101.0))
    assert float(comm_latency_s(T(2e6), T(1e6))) == pytest.approx(2.0)
    assert float(expected_rate_bps(T(20e6), T(3.0))) == pytest.approx(40e6)
    assert math.isinf(float(comm_latency_s(T(1.0), T(0.0))))


def test_uav_cav_eqs_7_to_9():
    cfg = RadioCfg()
    assert float(uav_los_probability(T(cfg.uav_los_a), cfg.uav_los_a, cfg.uav_los_b)) == pytest.approx(1 / 10.61)
    assert float(uav_los_probability(T(90.0), 9.61, 0.16)) == pytest.approx(1 / (1 + 9.61 * math.exp(-0.16 * 80.39)))
    assert float(elevation_angle_deg(T(51.5), T(1.5), T(50.0))) == pytest.approx(45.0)
    pl0 = free_space_loss_db(5.9)
    assert pl0 == pytest.approx(20 * math.log10(4 * math.pi * 5.9e9 / 299_792_458.0))
    assert float(uav_path_loss_db(T(100.0), 5.9, 2.2)) == pytest.approx(pl0 + 44.0)
    assert float(uav_path_loss_db(T(1000.0), 5.9, 3.3)) == pytest.approx(pl0 + 99.0)
    assert float(uav_los_probability(T(0.0), 9.61, 0.16)) == pytest.approx(1 / (1 + 9.61 * math.exp(0.16 * 9.61)))


def test_rsu_cav_eqs_10_to_12():
    assert rsu_los_probability(T(5.0, 18.0, 36.0)).tolist() == pytest.approx([1.0, 1.0, 0.5 + 0.5 * math.exp(-1)])
    assert float(rsu_los_loss_db(T(100.0), 5.9)) == pytest.approx(32.4 + 42.0 + 20 * math.log10(5.9))
    nlos = 22.4 + 35.3 * 2 + 21.3 * math.log10(5.9) - 0.3 * (2.0 - 1.5)
    assert float(rsu_nlos_loss_db(T(100.0), 5.9, 2.0)) == pytest.approx(nlos)
    assert float(rsu_nlos_loss_db(T(2.0), 5.9, 1.5)) == pytest.approx(float(rsu_los_loss_db(T(2.0), 5.9)))
    assert float(rsu_los_loss_db(T(10.0), 2.0)) == pytest.approx(32.4 + 21.0 + 20 * math.log10(2.0))
    assert float(rsu_los_probability(T(72.0))) == pytest.approx(0.25 + math.exp(-2.0) * 0.75)


def test_cav_cav_eqs_13_to_15():
    pl0 = free_space_loss_db(5.9)
    assert float(cav_los_loss_db(T(100.0), 5.9, 2.0)) == pytest.approx(pl0 + 40.0)
    assert float(cav_nlosv_loss_db(T(100.0), 5.9, 2.0, 9.0)) == pytest.approx(pl0 + 49.0)
    assert float(cav_nlos_loss_db(T(100.0), 5.9, 3.0)) == pytest.approx(pl0 + 60.0)
    assert float(cav_los_loss_db(T(10.0), 5.9, 2.0)) == pytest.approx(pl0 + 20.0)
    assert float(cav_los_loss_db(T(0.5), 5.9, 2.0)) == pytest.approx(pl0)  # clamped at d_0 = 1 m


def test_fair_share_bandwidth():
    pools = T(100e6, 160e6, 80e6)[None]  # CAV, RSU, UAV
    types = torch.tensor([TYPE_CAV, TYPE_CAV, TYPE_CAV, TYPE_RSU, TYPE_UAV, TYPE_UAV])
    tx = torch.tensor([[True, True, False, True, True, False]])
    bw = fair_share_bandwidth_hz(pools, tx, types)[0]
    assert bw.tolist() == pytest.approx([50e6, 50e6, 100e6 / 3, 160e6, 80e6, 40e6])


def test_payload_bits_choose_the_cheaper_index():
    full = payload_bits(T(704 * 200), 704, 200, 64)
    assert float(full) == pytest.approx(704 * 200 * 64 * 8 + 704 * 200 + 1)  # bitmap index; Table I's 72e6
    assert float(payload_bits(T(10.0), 704, 200, 64)) == 10 * 512 + 10 * (10 + 8) + 1  # coordinate list
    assert float(payload_bits(T(0.0), 704, 200, 64)) == 0.0
    mask = torch.zeros(2, 8, 4, dtype=torch.bool)
    mask[0, :2, :] = True
    assert mask_payload_bits(mask, 16, 8).tolist() == [8 * 128 + min(32, 8 * 5) + 1, 0.0]


def test_link_rates_of_the_three_types():
    cfg = RadioCfg()
    rx = T(0.0, 0.0, 1.5)[None]
    tx = T(50.0, 0.0, 1.5, 50.0, 0.0, 1.5, 50.0, 0.0, 1.5, 100.0, 0.0, 6.5, 20.0, 0.0, 50.0).view(1, 5, 3)
    types = torch.tensor([TYPE_CAV, TYPE_CAV, TYPE_CAV, TYPE_RSU, TYPE_UAV])
    states = link_states(cfg, types, tx, rx, torch.tensor([[CAV_LOS, CAV_NLOSV, CAV_NLOS, 0, 0]]))
    assert states.prob.sum(-1)[0].tolist() == pytest.approx([1.0] * 5)
    _, rate = link_rate_bps(cfg, states, T(20.0, 20.0, 20.0, 30.0, 25.0)[None], T(*[20e6] * 5)[None])
    assert rate[0, 0] > rate[0, 1] > rate[0, 2] > 0  # LoS > NLoSv > NLoS at the same distance


@settings(max_examples=40, deadline=None)
@given(
    d=st.floats(5.0, 400.0),
    factor=st.floats(1.05, 3.0),
    kind=st.sampled_from([TYPE_CAV, TYPE_RSU, TYPE_UAV]),
    state=st.sampled_from([CAV_LOS, CAV_NLOSV, CAV_NLOS]),
)
def test_rate_falls_with_distance(d, factor, kind, state):
    cfg = RadioCfg()
    rx = T(0.0, 0.0, 1.5)[None]
    height = {TYPE_CAV: 1.5, TYPE_RSU: 6.5, TYPE_UAV: 50.0}[kind]
    tx = T(d, 0.0, height, d * factor, 0.0, height).view(1, 2, 3)
    states = link_states(cfg, torch.tensor([kind, kind]), tx, rx, torch.tensor([[state, state]]))
    _, rate = link_rate_bps(cfg, states, T(23.0, 23.0)[None], T(20e6, 20e6)[None])
    assert rate[0, 1] < rate[0, 0]


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(-90.0, 90.0), delta=st.floats(0.1, 30.0))
def test_uav_los_probability_is_a_probability_rising_with_elevation(theta, delta):
    p, q = uav_los_probability(T(theta, min(theta + delta, 90.0)), 9.61, 0.16).tolist()
    assert 0.0 <= p <= 1.0 and 0.0 <= q <= 1.0
    assert q >= p


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 6), pool=st.floats(1e6, 2e8))
def test_more_senders_of_a_type_get_less_bandwidth_each(n, pool):
    pools = T(pool, pool, pool)[None]
    types = torch.zeros(7, dtype=torch.long)
    fewer = fair_share_bandwidth_hz(pools, torch.arange(7)[None] < n, types)[0, 0]
    more = fair_share_bandwidth_hz(pools, torch.arange(7)[None] < n + 1, types)[0, 0]
    assert more < fewer
    assert float(fewer) == pytest.approx(pool / n)


def test_episode_params_come_from_table_i_ranges():
    types = torch.tensor([TYPE_CAV] * 4 + [TYPE_UAV] * 2 + [TYPE_RSU])
    params = sample_episode_params(RadioCfg(), ComputeCfg(), types, 500, torch.Generator().manual_seed(0))
    p = params.p_tx_dbm
    assert p[:, :4].min() >= 18 and p[:, :4].max() <= 23 and p[:, 4:6].min() >= 23 and p[:, 6].min() >= 28
    assert params.pool_hz[:, 0].min() >= 40e6 and params.pool_hz[:, 1].max() <= 160e6
    assert params.tflops[:, 6].min() >= 30 and params.ego_tflops.max() <= 15
    again = sample_episode_params(RadioCfg(), ComputeCfg(), types, 500, torch.Generator().manual_seed(0))
    assert torch.equal(params.p_tx_dbm, again.p_tx_dbm)


def test_cav_link_states_from_scene_geometry():
    xml = """<mujoco><worldbody><geom name="ground" type="plane" size="0 0 1"/>
      <geom name="building" type="box" size="5 5 10" pos="0 30 10"/>
      <body name="truck" pos="0 -30 2"><freejoint/><geom type="box" size="4 1.25 2"/></body>
      <body name="ego" pos="-30 0 1"><freejoint/><geom type="box" size="2 1 0.7"/></body>
      <body name="c_building" pos="30 60 1"><freejoint/><geom type="box" size="2 1 0.7"/></body>
      <body name="c_truck" pos="30 -60 1"><freejoint/><geom type="box" size="2 1 0.7"/></body>
      <body name="c_open" pos="30 0 1"><freejoint/><geom type="box" size="2 1 0.7"/></body>
    </worldbody></mujoco>"""
    model, data, caster = caster_on(xml)
    names = ["c_building", "c_truck", "c_open"]
    partner = np.array([[data.xpos[model.body(n).id] + [0, 0, 0.8] for n in names]])
    ego = data.xpos[model.body("ego").id][None] + [0, 0, 0.8]
    roots = np.array([[model.body(n).id for n in names]])
    state = cav_link_states(caster, ego, partner, np.array([model.body("ego").id]), roots)
    assert state[0].tolist() == [CAV_NLOS, CAV_NLOSV, CAV_LOS]
