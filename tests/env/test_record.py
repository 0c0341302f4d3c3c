"""``agcp traces record``: one recorded episode carries the fingerprint of its detector; a rerun resumes, and
a folder of other settings is refused naming them; a box-merged trace replays its live episode."""

import dataclasses

import numpy as np
import pytest
import torch

from agcp_mj.env.config import EnvCfg, TraceGenCfg
from agcp_mj.env.record import generate_traces
from agcp_mj.env.trace import load_trace
from agcp_mj.perception.runtime import weights_sha256
from tests.env.conftest import SMALL_WORLD


def test_a_recorded_trace_names_its_detector_and_a_rerun_keeps_it(tmp_path):
    cfg = TraceGenCfg(out=tmp_path, episodes=1, seed=5, slots=2, mask_ratios=(0.98,), env=EnvCfg(episode_slots=2),
                      world=SMALL_WORLD, device="cpu", progress=False)  # fmt: skip
    (path,) = generate_traces(cfg)
    assert path.name == "episode_000005.npz"
    data = load_trace(path)
    assert str(data["model_sha256"]) == weights_sha256(cfg.model) and data["ap"].shape[:2] == (2, 1)
    stamp = path.stat().st_mtime_ns
    generate_traces(cfg)
    assert path.stat().st_mtime_ns == stamp  # finished episodes are kept
    other = dataclasses.replace(cfg, mask_ratios=(0.78, 0.98), env=EnvCfg(episode_slots=2))
    with pytest.raises(ValueError, match=r"other settings \(.*config\.mask_ratios"):
        generate_traces(other)
    assert np.array_equal(load_trace(path)["ap"], data["ap"])


def test_the_suite_records_held_out_sets_first_on_each_presets_world_and_env(tmp_path):
    from agcp_mj.env.config import TraceSuiteCfg
    from agcp_mj.env.record import suite_sets
    from agcp_mj.presets import env_preset
    from agcp_mj.rl.config import ReproduceCfg

    cfg = TraceSuiteCfg(out=tmp_path, models=tmp_path / "m", train_episodes=(16, 8), test_episodes=(8, 4))
    sets = suite_sets(cfg)
    names = [s.out.name for s in sets]
    assert names == ["urban_attention_test", "urban_max_test", "expressway-dense_attention_test",
                     "expressway-dense_max_test", "urban_attention", "urban_max", "expressway-dense_attention",
                     "expressway-dense_max"]  # fmt: skip
    assert [s.episodes for s in sets] == [8, 8, 4, 4, 16, 16, 8, 8]
    assert {s.seed for s in sets[:4]} == {2000} and {s.seed for s in sets[4:]} == {1000}
    assert sets[0].world.preset == "urban" and sets[0].env == env_preset("urban")
    assert sets[1].model == tmp_path / "m" / "perception_mixed_axis_max.pt"  # the preset's detectors
    # agcp rl reproduce finds the suite's other three sets from the attention training set
    rep = ReproduceCfg(traces=tmp_path / "urban_attention")
    assert [rep.folder(f, t).name for f, t in [("attention", True), ("max", False), ("max", True)]] == [
        "urban_attention_test", "urban_max", "urban_max_test"]  # fmt: skip
    assert ReproduceCfg(traces=tmp_path / "mine").folder("max", True).name == "max_test"
    with pytest.raises(ValueError, match="overlap"):
        TraceSuiteCfg(out=tmp_path, train_seed=1995)
    with pytest.raises(ValueError, match="one count per preset"):
        TraceSuiteCfg(out=tmp_path, test_episodes=(8,))


def test_a_box_merged_trace_replays_its_live_episode(shipped, tmp_path):
    from agcp_mj.env import DecisionCore, TraceSource, load_trace_set
    from agcp_mj.env.record import record_episode
    from agcp_mj.env.trace import save_trace
    from tests.env.conftest import ENV, live_source

    # box merging, delivery delays and pose errors on together: what the urban preset runs
    cfg = dataclasses.replace(ENV, merge="boxes", delivery_delay=True, episode_slots=3, pose_error_m=0.2)
    data = record_episode(live_source(shipped, cfg, delays=True), 3, chunk=8)
    data.update(fusion=np.array("attention"), model_sha256=np.array("test"))
    assert str(data["merge"]) == "boxes"
    save_trace(tmp_path / "episode_000003.npz", data)
    traces = load_trace_set(tmp_path)
    assert traces.merge == "boxes"
    live = DecisionCore(cfg, live_source(shipped, cfg))
    replay = DecisionCore(cfg, TraceSource(traces, cfg, 1, params="recorded", random_windows=False))
    rng = np.random.default_rng(1)
    for _ in range(3):
        k, x = torch.tensor([int(rng.integers(5))]), torch.tensor(rng.random((1, 3)) < 0.6)
        r_live, _, _ = live.step(k, x)
        r_replay, _, _ = replay.step(k, x)
        assert torch.equal(r_live, r_replay)
