"""Live mode with the shipped perception model, its exact replay from a trace, observations, the gymnasium
and rsl-rl APIs, and the non-learning policies."""

import dataclasses

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from tensordict import TensorDict

from agcp_mj.env import AgcpEnv, AgcpVecEnv, DecisionCore, FixedRulePolicy, TraceSource, load_trace_set
from tests.env.conftest import ENV, SLOTS, live_source, synthetic_trace


@pytest.mark.parametrize("delivery_delay", [pytest.param(False, marks=pytest.mark.slow), True])  # True checks both
def test_a_trace_replayed_with_the_same_actions_reproduces_the_live_episode(shipped, recorded, delivery_delay):
    folder, data = recorded
    assert data["ap"].shape == (SLOTS, 2, len(ENV.delays_s), 8) and data["num_gt"].min() > 0
    assert np.all(data["ap"][:, :, 0, 7] >= data["ap"][:, :, 0, 0] - 0.35)  # cooperation rarely hurts much
    cfg = dataclasses.replace(ENV, delivery_delay=delivery_delay)
    live = DecisionCore(cfg, live_source(shipped, cfg))
    replay = DecisionCore(cfg, TraceSource(load_trace_set(folder), cfg, 1, params="recorded", random_windows=False))
    live.slot_log, replay.slot_log = [], []
    rng = np.random.default_rng(0)
    done = torch.zeros(1, dtype=torch.bool)
    while not done.all():
        k, x = torch.tensor([int(rng.integers(5))]), torch.tensor(rng.random((1, 3)) < 0.6)
        r_live, done, _ = live.step(k, x)
        r_replay, _, _ = replay.step(k, x)
        assert torch.equal(r_live, r_replay)
    assert len(live.slot_log) == SLOTS
    for a, b in zip(live.slot_log, replay.slot_log, strict=True):
        for key in ("ap", "ap_at_once", "latency_s", "fused", "ap_max", "ap_min", "reward"):
            assert torch.equal(a[key], b[key]), key


def test_live_observations_have_the_documented_shapes_and_ranges(shipped):
    core = DecisionCore(ENV, live_source(shipped, seed=5))
    o = core.observe()
    C = 3
    assert o["F"].shape == (1, C, 9) and o["G"].shape == (1, C, 8) and o["M"].shape == (1, C, 7)
    assert o["high"].shape == (1, 27)
    assert torch.equal(o["F"][0, :, :3].sum(-1), torch.ones(C))  # one-hot type
    assert o["F"][0, :, :3].argmax(-1).tolist() == core.source.link_type.tolist()
    assert float(o["G"].min()) >= 0 and float(o["G"].max()) <= 1
    assert torch.allclose(o["M"][0, :, 1:4].sum(-1), torch.ones(C))  # LoS + NLoS + NLoSv = 1
    assert torch.equal(o["M"][0, :, 6].bool(), o["available"][0])
    speeds = o["F"][0, :, 6] * 30.0
    cav = core.source.link_type == 0
    assert bool((speeds[cav] > 5).all())  # the other CAV drives at expressway speed; the RSU stands still
    assert float(speeds[core.source.link_type == 1]) < 0.1


def test_the_gymnasium_env_passes_the_checker_and_is_seeded(tmp_path):
    from agcp_mj.env import save_trace

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=20))
    env = AgcpEnv.from_traces(tmp_path, dataclasses.replace(ENV, episode_slots=10), seed=0)
    check_env(env, skip_render_check=True)
    env.reset(seed=4)
    first = []
    for _ in range(3):
        _, r, term, _, info = env.step({"interval": 1, "partners": np.array([1, 0, 1], dtype=np.int8)})
        first.append(r)
        assert not term and set(info) >= {"ap", "latency_s", "tchebycheff", "high_done", "drop_unavailable"}
    env.reset(seed=4)
    again = [env.step({"interval": 1, "partners": np.array([1, 0, 1], dtype=np.int8)})[1] for _ in range(3)]
    assert first == again


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=pytest.mark.gpu)])
def test_the_rsl_rl_vec_env_steps_resets_and_logs(tmp_path, device):
    if device == "cuda" and not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    from agcp_mj.env import save_trace

    for s in range(2):
        save_trace(tmp_path / f"episode_{s:06d}.npz", synthetic_trace(s, slots=20))
    cfg = dataclasses.replace(ENV, episode_slots=6)
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path, device), cfg, num_envs=5, seed=1)
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and obs["low"].shape == (5, 3, 24) and obs["high"].shape == (5, 27)
    assert obs["high_turn"].shape == (5, 1) and bool((obs["high_turn"] == 1).all())
    actions = torch.zeros(5, env.num_actions, device=device)
    actions[:, 0] = 2.0  # k = 3
    actions[:, 1:] = 1.0
    obs, rew, done, extras = env.step(actions)
    assert rew.shape == (5,) and not done.any() and set(extras) >= {"time_outs", "log", "high_done", "high_turn"}
    assert "Env/ap" in extras["log"] and 0 <= extras["log"]["Env/ap"] <= 1
    obs, rew, done, extras = env.step(actions)  # 6 slots: the episodes end and restart
    assert bool(done.all()) and bool(extras["time_outs"].all())
    assert bool((obs["high_turn"] == 1).all()) and int(env.core.t.max()) == 0


def test_non_learning_policies(recorded):
    folder, data = recorded
    traces = load_trace_set(folder)
    results = {}
    for name in ("no-coop", "full-coop", "frequent-random", "infrequent-random", "all-random", "fix-all"):
        core = DecisionCore(ENV, TraceSource(traces, ENV, 1, params="recorded", random_windows=False))
        core.slot_log = []
        policy = FixedRulePolicy(name, ENV, 3, seed=0)
        done = torch.zeros(1, dtype=torch.bool)
        while not done.all():
            _, done, _ = core.step(*policy(core.observe()))
        results[name] = core.slot_log
    ego_alone = data["ap"][:, 1, 0, 0]
    assert [float(s["ap"][0]) for s in results["no-coop"]] == pytest.approx(ego_alone.tolist())
    assert all(not s["fused"].any() for s in results["no-coop"])
    assert all(torch.equal(s["selection"], s["available"]) for s in results["full-coop"])
    assert all(torch.equal(s["selection"][0], torch.ones(3, dtype=torch.bool)) for s in results["fix-all"])
    assert len({int(s["t"][0]) for s in results["infrequent-random"]}) == SLOTS
    with pytest.raises(ValueError, match="unknown policy"):
        FixedRulePolicy("greedy", ENV, 3)


def test_the_shipped_trace_replays_and_cooperation_pays():
    from agcp_mj.paths import asset_path

    traces = load_trace_set(asset_path("traces/attention"))
    assert traces.fusion == "attention" and traces.num_candidates == 7 and traces.num_slots >= 100
    assert traces.mask_ratios.tolist() == [0.0, 0.78, 0.98]
    cfg = dataclasses.replace(ENV, episode_slots=100)
    means = {}
    for name in ("no-coop", "full-coop"):
        core = DecisionCore(cfg, TraceSource(traces, cfg, 8, seed=0))  # windows of all eight worlds
        policy = FixedRulePolicy(name, cfg, 7)
        finished, ap, latency, slots = torch.zeros(8, dtype=torch.bool), 0.0, 0.0, 0
        while not finished.all():
            _, done, info = core.step(*policy(core.observe()))
            live = ~finished
            ap += float(info["ap"][live].sum())
            latency += float(info["latency_s"][live].sum())
            slots += int(info["slots"][live].sum())
            finished |= done
        means[name] = (ap / slots, latency / slots)
    assert means["full-coop"][0] > means["no-coop"][0] + 0.05  # partners add what the ego misses
    assert means["full-coop"][1] > means["no-coop"][1]  # and cost latency


def test_the_high_level_history_keeps_the_states_of_past_decision_points(tmp_path):
    from agcp_mj.env import save_trace

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=30))
    # P = 1: every decision is a high-level one; k = 1: 12 decisions per episode
    cfg = dataclasses.replace(ENV, episode_slots=12, high_level_period=1, high_history=3)
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), cfg, num_envs=2, seed=0)
    actions = torch.zeros(2, env.num_actions)
    seen = [env.get_observations()]
    assert seen[0]["high_hist"].shape == (2, 3, 27)
    assert bool((seen[0]["high_hist"][:, :2] == 0).all()) and torch.equal(seen[0]["high_hist"][:, 2], seen[0]["high"])
    for _ in range(3):
        seen.append(env.step(actions)[0])
    h = seen[3]["high_hist"]  # oldest first: the states at decisions 1 and 2, then the current one
    assert torch.equal(h[:, 0], seen[1]["high"]) and torch.equal(h[:, 1], seen[2]["high"])
    assert torch.equal(h[:, 2], seen[3]["high"])
    for _ in range(9):
        obs, _, done, _ = env.step(actions)
    assert bool(done.all()) and bool((obs["high_hist"][:, :2] == 0).all())  # a new episode starts empty


SHIPPED_TRACE_SETS = [
    ("attention", "attention", [0.0, 0.78, 0.98], 8, "perception_attention"),
    ("attention_test", "attention", [0.0, 0.78, 0.98], 4, "perception_attention"),
    ("max", "max", [0.78, 0.98], 8, "perception_max"),
    ("max_test", "max", [0.78, 0.98], 4, "perception_max"),
    ("urban_boxes_attention_test", "attention", [0.0, 0.78, 0.98], 8, "perception_mixed_axis_attention"),
    ("urban_axis_attention_test", "attention", [0.0, 0.78, 0.98], 7, "perception_mixed_axis_attention"),
]
"""The expressway's training and held-out set per fusion and the urban held-out set: (folder, fusion,
operating points, worlds, the shipped model that recorded it)."""


def test_the_shipped_trace_sets_are_all_checked():
    from agcp_mj.paths import asset_path

    shipped = {p.name for p in asset_path("traces").iterdir() if p.is_dir()}
    assert shipped == {folder for folder, *_ in SHIPPED_TRACE_SETS}
    urban = load_trace_set(asset_path("traces", "urban_boxes_attention_test"))
    assert urban.delays_s.tolist() == [0.0, 0.05, 0.1, 0.2, 0.3] and urban.merge == "boxes"
    assert not bool(urban.novelty.isnan().any())  # version 4: the preset's env observes it
    assert load_trace_set(asset_path("traces", "urban_axis_attention_test")).merge == "features"  # version 2


@pytest.mark.parametrize("folder, fusion, ratios, worlds, model", SHIPPED_TRACE_SETS)
def test_every_shipped_trace_set_was_made_with_its_shipped_model(folder, fusion, ratios, worlds, model):
    import numpy as np

    from agcp_mj.paths import asset_path
    from agcp_mj.perception.runtime import weights_sha256

    traces = load_trace_set(asset_path("traces", folder))
    assert traces.fusion == fusion and traces.mask_ratios.tolist() == ratios and traces.num_slots >= 100
    assert traces.num_episodes == worlds
    sha = weights_sha256(asset_path("models", f"{model}.pt"))
    for path in sorted(asset_path("traces", folder).glob("episode_*.npz")):
        assert str(np.load(path)["model_sha256"]) == sha, path.name
    # Cooperation helps: the best subset of a slot beats the ego alone (subset 0) on average.
    assert float(traces.ap[..., 0, :].amax(-1).mean()) > float(traces.ap[..., 0, 0].mean()) + 0.05


def test_a_trace_set_recorded_at_another_operating_point_merges_with_its_worlds(tmp_path):
    from agcp_mj.env.config import TraceMergeCfg
    from agcp_mj.env.record import merge_trace_sets
    from agcp_mj.env.trace import PER_TAU, load_trace, save_trace
    from agcp_mj.paths import asset_path

    # the shipped held-out set split into its 0 % point and the two others, then merged back
    full = asset_path("traces", "attention_test")
    for path in sorted(full.glob("episode_*.npz")):
        data = load_trace(path)
        for name, keep in (("high", [1, 2]), ("zero", [0])):
            part = {k: np.take(v, keep, axis=PER_TAU[k]) if k in PER_TAU else v for k, v in data.items()}
            save_trace(tmp_path / name / path.name, part)
    merge_trace_sets(TraceMergeCfg(sets=(tmp_path / "high", tmp_path / "zero"), out=tmp_path / "merged"))
    merged, shipped = load_trace_set(tmp_path / "merged"), load_trace_set(full)
    assert merged.mask_ratios.tolist() == [0.0, 0.78, 0.98]
    assert torch.equal(merged.ap, shipped.ap) and torch.equal(merged.taus, shipped.taus)
