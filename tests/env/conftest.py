"""Fixtures of the env tests: the shipped attention model in a small expressway world (2 CAVs, 1 UAV,
1 RSU: C = 3 candidates, 8 subsets), a trace recorded from it, and synthetic traces."""

import numpy as np
import pytest
import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.live import LiveSource
from agcp_mj.env.record import record_episode
from agcp_mj.env.trace import save_trace, synthetic_trace  # noqa: F401 (tests import it from here)
from agcp_mj.paths import asset_path
from agcp_mj.perception.runtime import load_detector
from agcp_mj.scene.config import TrafficCfg, UavCfg, WorldCfg

SMALL_WORLD = WorldCfg(traffic=TrafficCfg(num_cavs=2, num_background=10), uav=UavCfg(num_uavs=1))
SLOTS = 6
ENV = EnvCfg(episode_slots=SLOTS, delays_s=(0.0, 0.1, 0.3))  # fewer delivery delays than the default: faster


@pytest.fixture(scope="session")
def shipped():
    torch.set_num_threads(2)
    detector = load_detector(asset_path("models/perception_attention.pt"))
    return detector.model, detector.points.select((0.78, 0.98))


def live_source(shipped, cfg: EnvCfg = ENV, seed: int = 3, chunk: int = 8, delays: bool | None = None) -> LiveSource:
    model, taus = shipped
    return LiveSource(cfg, model, taus, seed=seed, world=SMALL_WORLD, chunk=chunk, delays=delays)


@pytest.fixture(scope="session")
def recorded(shipped, tmp_path_factory):
    """(folder, trace arrays) of one recorded episode of SLOTS slots, world seed 3."""
    data = record_episode(live_source(shipped, delays=True), SLOTS, chunk=8)
    data.update(fusion=np.array("attention"), model_sha256=np.array("test"))
    folder = tmp_path_factory.mktemp("traces")
    save_trace(folder / "episode_000003.npz", data)
    return folder, data
