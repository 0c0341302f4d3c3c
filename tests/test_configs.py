"""The ground floor of the configs: the agent-type registry, plain-data round trips, one-line checks."""

from __future__ import annotations

import dataclasses
import json

import pytest

from agcp_mj.agents import AGENT_NAMES, AGENT_TYPES, TYPE_CAV, TYPE_RSU, TYPE_UAV, PerAgent, agent_type, type_code
from agcp_mj.comm.config import RadioCfg
from agcp_mj.compute.config import ComputeCfg
from agcp_mj.env.config import EnvCfg
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.perception.config import PerceptionTrainCfg
from agcp_mj.plain import from_plain, to_plain
from agcp_mj.presets import world_preset
from agcp_mj.rl.config import TrainCfg


def test_type_codes_follow_the_papers_one_hot_order():
    # recorded datasets and traces store these codes: the order may never change
    assert AGENT_NAMES == ("cav", "rsu", "uav")
    assert (TYPE_CAV, TYPE_RSU, TYPE_UAV) == (0, 1, 2) == tuple(type_code(n) for n in AGENT_NAMES)
    assert tuple(f.name for f in dataclasses.fields(PerAgent)) == AGENT_NAMES
    assert [t.name for t in AGENT_TYPES if t.static] == ["rsu"]


def test_per_type_settings_default_to_table_one():
    radio, compute, lidar = RadioCfg(), ComputeCfg(), LidarCfg()
    assert radio.p_tx_dbm["uav"] == (23.0, 28.0) and radio.bandwidth_mhz.rsu == (80.0, 160.0)
    assert compute.tflops["rsu"] == (30.0, 80.0) and compute.tflops.cav == (6.0, 15.0)
    assert lidar.pattern_of("uav") == "uav_down32" and lidar.pattern_of("cav") == "vlp32"
    with pytest.raises(ValueError, match="unknown agent type 'boat'; known: cav, rsu, uav"):
        agent_type("boat")


def test_a_bad_per_type_range_is_named_with_its_type():
    bad = dataclasses.replace(RadioCfg().bandwidth_mhz, uav=(80.0, 40.0))
    with pytest.raises(ValueError, match=r"RadioCfg\.bandwidth_mhz\.uav: needs 0.0 < low <= high"):
        RadioCfg(bandwidth_mhz=bad)


@pytest.mark.parametrize(
    "cfg",
    [
        world_preset("urban", seed=3),
        LidarCfg(device="cuda:0"),
        RadioCfg(),
        ComputeCfg(),
        EnvCfg(weights=(1.0, 3.0)),
        PerceptionTrainCfg(init=None),
        TrainCfg(algo="hppo"),
    ],
    ids=lambda c: type(c).__name__,
)
def test_every_config_survives_plain_data_and_json(cfg):
    plain = json.loads(json.dumps(to_plain(cfg)))
    assert from_plain(type(cfg), plain) == cfg


def test_plain_data_with_an_unknown_field_is_refused_by_name():
    with pytest.raises(ValueError, match="ComputeCfg: unknown fields flux"):
        from_plain(ComputeCfg, {"flux": 1})
