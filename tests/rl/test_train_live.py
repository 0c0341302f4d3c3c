"""``agcp rl train --mode live``: the learner steps live worlds (physics, LiDAR, perception every slot)."""

import json

import pytest
import torch

from agcp_mj.env import EnvCfg
from agcp_mj.rl import train
from agcp_mj.rl.config import AttentionCfg, HppoTrainCfg, LiveTrainCfg, PPOCfg, TrainCfg
from agcp_mj.rl.train import make_env, train_hierarchical
from tests.env.conftest import SMALL_WORLD  # 2 CAVs, 1 UAV, 1 RSU: 3 candidates

LIVE = HppoTrainCfg(
    low=PPOCfg(train_batch_size=4, minibatch_size=2, rollout_fragment_length=2),
    high=PPOCfg(train_batch_size=2, minibatch_size=1, rollout_fragment_length=1),
    attention=AttentionCfg(hidden=16, heads=2, layers=1),
)
"""2 live worlds x 2 decisions per iteration."""
ENV = EnvCfg(episode_slots=8, intervals=(1, 2), ap_bounds="anchors")
"""Episodes longer than an iteration's slots (2 decisions of at most 2): no reset inside the test."""


def test_live_training_steps_live_worlds_and_logs_a_real_ap(tmp_path, monkeypatch):
    torch.set_num_threads(2)
    cfg = TrainCfg(mode="live", live=LiveTrainCfg(world=SMALL_WORLD), out=tmp_path / "run", iterations=1, hppo=LIVE,
                   env=ENV, seed=4, progress=False)  # fmt: skip
    made = []
    monkeypatch.setattr(train, "make_env", lambda *a: made.append(make_env(*a)) or made[-1])
    rows = train_hierarchical(cfg)
    assert len(rows) == 1
    env = made[0]
    assert env.source.episode_seed == [4, 5]  # one world per env, seeded from the run's seed
    assert env.num_candidates == 3 and env.get_observations()["low"].shape[:2] == (2, 3)
    row = json.loads((tmp_path / "run" / "metrics.jsonl").read_text())
    # 4 decisions of 1-2 slots in worlds whose ego sees vehicles: a detection AP, a latency of at least the
    # ego's own processing, a distance in [0, 1]
    assert 0.0 < row["ap"] <= 1.0 and row["latency_ms"] > 0.0 and 0.0 <= row["tchebycheff"] <= 1.0
    assert json.loads((tmp_path / "run" / "config.json").read_text())["mode"] == "live"
    assert (tmp_path / "run" / "last.pt").exists()


def test_live_mode_rejects_a_gpu_learner():
    with pytest.raises(ValueError, match="live mode trains on the CPU"):
        TrainCfg(mode="live", device="cuda")
    with pytest.raises(ValueError, match="'trace' or 'live'"):
        TrainCfg(mode="replay")
