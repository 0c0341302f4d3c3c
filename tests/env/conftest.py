"""Fixtures of the env tests: the shipped attention model in a small expressway world (2 CAVs, 1 UAV,
1 RSU: C = 3 candidates, 8 subsets), a trace recorded from it, and synthetic traces."""

import numpy as np
import pytest
import torch

from agcp_mj.config import TrafficCfg, UavCfg, WorldCfg
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.live import LiveSource, model_taus
from agcp_mj.env.record import record_episode
from agcp_mj.env.trace import CONF_FEATURES, TRACE_VERSION, save_trace
from agcp_mj.paths import asset_path
from agcp_mj.perception.training import load_model

SMALL_WORLD = WorldCfg(traffic=TrafficCfg(num_cavs=2, num_background=10), uav=UavCfg(num_uavs=1))
SLOTS = 8
ENV = EnvCfg(episode_slots=SLOTS)


@pytest.fixture(scope="session")
def shipped():
    path = asset_path("models/perception_attention.pt")
    torch.set_num_threads(2)
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    return load_model(path), model_taus(ckpt["evaluation"], (0.78, 0.98))


def live_source(shipped, cfg: EnvCfg = ENV, seed: int = 3, chunk: int = 8) -> LiveSource:
    model, taus = shipped
    return LiveSource(cfg, model, taus, seed=seed, world=SMALL_WORLD, chunk=chunk)


@pytest.fixture(scope="session")
def recorded(shipped, tmp_path_factory):
    """(folder, trace arrays) of one recorded episode of SLOTS slots, world seed 3."""
    data = record_episode(live_source(shipped), SLOTS, chunk=8)
    data.update(fusion=np.array("attention"), model_sha256=np.array("test"))
    folder = tmp_path_factory.mktemp("traces")
    save_trace(folder / "episode_000003.npz", data)
    return folder, data


def synthetic_trace(seed: int = 0, slots: int = 12, candidates: int = 3, taus: int = 2) -> dict[str, np.ndarray]:
    """A valid trace with random contents (for the format and replay-mechanics tests)."""
    rng = np.random.default_rng(seed)
    A, N, T, S = candidates + 1, slots, taus, 2**candidates
    types = np.array([0] + [(0, 2, 1)[i % 3] for i in range(candidates)], dtype=np.int8)
    base = np.array(
        [[0.0, 0.0, 2.0]] + [[20.0 * (i + 1), 3.0 * i, 2.0 + 30.0 * (types[i + 1] == 2)] for i in range(candidates)]
    )
    pos = base[None] + np.arange(N)[:, None, None] * np.array([4.0, 0.0, 0.0]) + rng.normal(0, 0.5, (N, A, 3))
    return {
        "version": np.array(TRACE_VERSION),
        "fusion": np.array("attention"),
        "seed": np.array(seed),
        "slot_s": np.array(0.2),
        "model_sha256": np.array("synthetic"),
        "agent_names": np.array([f"agent{i}" for i in range(A)]),
        "agent_types": types,
        "taus": np.linspace(0.01, 0.06, T),
        "mask_ratios": np.array([0.78, 0.98][:T] if T <= 2 else np.linspace(0.0, 0.98, T)),
        "pos": pos.astype(np.float32),
        "yaw_roll": rng.uniform(-0.1, 0.1, (N, A, 2)).astype(np.float32),
        "speed": rng.uniform(15, 25, (N, A)).astype(np.float32),
        "cav_state": rng.integers(0, 3, (N, candidates)).astype(np.int8),
        "conf_feat": rng.uniform(0, 1, (N, candidates, len(CONF_FEATURES))).astype(np.float32),
        "conf_peak": rng.uniform(0.05, 0.9, (N, candidates)).astype(np.float32),
        "payload_bits": rng.uniform(1e5, 5e6, (N, T, candidates)),
        "ap": rng.uniform(0.2, 1.0, (N, T, S)).astype(np.float32),
        "num_gt": rng.integers(1, 20, N).astype(np.int32),
        "flops_light": np.array(1e9),
        "flops_send": np.full(A, 3.6e9),
        "fusion_flops": 5e9 + 6e8 * np.arange(A),
        "p_tx_dbm": np.full(candidates, 20.0),
        "pool_hz": np.array([60e6, 100e6, 60e6]),
        "tflops": np.full(candidates, 10.0),
        "ego_tflops": np.array(10.0),
    }
