"""Live worlds stepped in worker processes give exactly what one process gives."""

import dataclasses

import numpy as np
import torch

from agcp_mj.env import DecisionCore
from agcp_mj.env.live import LiveSource
from agcp_mj.env.live_parallel import ParallelLiveSource
from agcp_mj.paths import asset_path
from agcp_mj.perception.runtime import load_detector
from tests.env.conftest import ENV, SMALL_WORLD

MODEL = asset_path("models/perception_attention.pt")


def _episode(source, slots: int) -> list[dict]:
    core = DecisionCore(dataclasses.replace(ENV, episode_slots=slots), source)
    core.slot_log = []
    rng = np.random.default_rng(1)
    done = torch.zeros(source.num_envs, dtype=torch.bool)
    while not done.all():
        k = torch.tensor(rng.integers(2, size=source.num_envs))
        x = torch.tensor(rng.random((source.num_envs, source.num_candidates)) < 0.6)
        _, done, _ = core.step(k, x)
    return core.slot_log


def test_worker_processes_reproduce_the_single_process_live_source():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the workers' count too: CPU convolutions may depend on it
    try:
        detector = load_detector(MODEL)
        model, taus = detector.model, detector.points.select((ENV.mask_ratio,))
        one = LiveSource(ENV, model, taus, num_envs=3, seed=11, world=SMALL_WORLD, chunk=8)
        one.profile()  # timing the stages must not change what they compute
        expected = _episode(one, slots=3)
        stages_one = one.stage_seconds()
        many = ParallelLiveSource(ENV, MODEL, num_envs=3, seed=11, world=SMALL_WORLD, chunk=8, workers=2, threads=1)
        try:
            assert many.owner == [(0, 0), (1, 0), (0, 1)] and many.episode_seed == [11, 12, 13]
            assert torch.equal(many.agent_types, one.agent_types) and many.agent_names == one.agent_names
            many.profile()
            got = _episode(many, slots=3)
            stages_many = many.stage_seconds()
            for key in ("p_tx_dbm", "pool_hz", "tflops", "ego_tflops"):  # drawn by the front, same generator
                assert all(torch.equal(a[key], b[key]) for a, b in zip(many.params_of, one.params_of, strict=True))
        finally:
            many.close()
    finally:
        torch.set_num_threads(threads)
    assert len(got) == len(expected) >= 3  # a slot entry per slot stepped (decisions of 1-2 slots)
    for a, b in zip(got, expected, strict=True):
        for key in ("ap", "latency_s", "fused", "ap_max", "ap_min", "reward"):
            assert torch.equal(a[key], b[key]), key
    assert float(torch.stack([s["ap"] for s in got]).max()) > 0  # the worlds' egos detect vehicles
    stages = {"physics", "lidar scan + frame", "encode all agents", "messages", "subset fusion + AP"}
    assert stages <= set(stages_one) and set(stages_many) == set(stages_one)
    assert all(v > 0 for v in [*stages_one.values(), *stages_many.values()])
