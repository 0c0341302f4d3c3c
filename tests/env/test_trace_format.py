"""Trace files: round trip, and bad traces rejected with a clear error."""

import numpy as np
import pytest

from agcp_mj.env.trace import TraceError, load_trace, load_trace_set, save_trace
from tests.env.conftest import synthetic_trace


def test_round_trip_and_stacking(tmp_path):
    for seed in (0, 1):
        save_trace(tmp_path / f"episode_{seed:06d}.npz", synthetic_trace(seed))
    back = load_trace(tmp_path / "episode_000001.npz")
    assert np.array_equal(back["ap"], synthetic_trace(1)["ap"])
    traces = load_trace_set(tmp_path)
    assert traces.num_episodes == 2 and traces.num_slots == 12 and traces.num_candidates == 3
    assert tuple(traces.ap.shape) == (2, 12, 2, 3, 8)  # slots, taus, delays, subsets
    assert traces.tau_index(0.98) == 1
    with pytest.raises(ValueError, match=r"no operating point for mask ratio 0\.5"):
        traces.tau_index(0.5)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(version=np.array(99)), "trace version 99"),
        (lambda d: d.pop("ap"), r"missing fields \['ap'\]"),
        (lambda d: d.update(ap=d["ap"][:, :, :, :4]), "field 'ap' has shape"),
        (lambda d: d.update(delays_s=np.array([0.1, 0.2, 0.3])), "must ascend from 0"),
        (lambda d: d.update(ap=d["ap"] + 2.0), "outside \\[0, 1\\]"),
        (lambda d: d.update(agent_types=np.array([2, 0, 2, 1], dtype=np.int8)), "must be a CAV"),
    ],
)
def test_bad_traces_are_rejected(tmp_path, change, message):
    data = synthetic_trace()
    change(data)
    with pytest.raises(TraceError, match=message):
        save_trace(tmp_path / "bad.npz", data)
    np.savez(tmp_path / "bad.npz", **data)  # written past the validation: loading rejects it too
    with pytest.raises(TraceError, match=message):
        load_trace(tmp_path / "bad.npz")


def test_a_set_must_share_its_layout(tmp_path):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0))
    save_trace(tmp_path / "episode_000001.npz", synthetic_trace(1, slots=10))
    with pytest.raises(TraceError, match="slots"):
        load_trace_set(tmp_path)
    (tmp_path / "other").mkdir()
    with pytest.raises(FileNotFoundError):
        load_trace_set(tmp_path / "other")
    (tmp_path / "other" / "episode_000000.npz").write_bytes(b"not a zip")
    with pytest.raises(TraceError, match="cannot be read"):
        load_trace_set(tmp_path / "other")


def test_a_first_version_trace_reads_as_delivered_at_once_with_exact_poses(tmp_path):
    data = synthetic_trace()
    old = {k: v for k, v in data.items() if k not in ("delays_s", "pose_error")}
    old.update(version=np.array(1), ap=data["ap"][:, :, 0])
    np.savez_compressed(tmp_path / "episode_000000.npz", **old)
    back = load_trace(tmp_path / "episode_000000.npz")
    assert back["delays_s"].tolist() == [0.0] and back["pose_error"].tolist() == [0.0, 0.0]
    assert np.array_equal(back["ap"][:, :, 0], data["ap"][:, :, 0])


def test_recording_needs_its_env_at_a_recorded_operating_point():
    """The live env that drives a recording runs at one of the recorded mask ratios, else it says which flag to pass."""
    from agcp_mj.env.config import EnvCfg, TraceGenCfg

    with pytest.raises(ValueError, match=r"--env\.mask-ratio"):
        TraceGenCfg(mask_ratios=(0.0,), env=EnvCfg(mask_ratio=0.98))
    assert TraceGenCfg(mask_ratios=(0.0,), env=EnvCfg(mask_ratio=0.0)).mask_ratios == (0.0,)


def _split(trace: dict, points: list[int]) -> dict:
    """The part of a trace at some of its operating points (as if recorded at those only)."""
    part = dict(trace)
    for key in ("taus", "mask_ratios"):
        part[key] = trace[key][points]
    for key in ("payload_bits", "ap"):
        part[key] = trace[key][:, points]
    return part


def test_merging_two_recordings_of_an_episode_restores_all_operating_points(tmp_path):
    """A 3-point episode split into its 0 % point and the other two, then merged (in either order) is the
    episode again; a folder merge does the same per episode and keeps the sources in its meta.json."""
    from agcp_mj.env.config import TraceMergeCfg
    from agcp_mj.env.record import merge_trace_sets
    from agcp_mj.env.trace import merge_traces

    full = synthetic_trace(3, taus=3)  # mask ratios 0, 0.49, 0.98
    zero, rest = _split(full, [0]), _split(full, [1, 2])
    rest["conf_feat"] = rest["conf_feat"] + 1e-5  # another device's rounding
    for a, b in ((zero, rest), (rest, zero)):
        merged = merge_traces(a, b)
        assert merged["mask_ratios"].tolist() == full["mask_ratios"].tolist()
        for key in ("taus", "payload_bits", "ap", "pos", "num_gt"):
            assert np.array_equal(merged[key], full[key]), key
    for folder, part in (("zero", zero), ("rest", rest)):
        save_trace(tmp_path / folder / "episode_000003.npz", part)
    merge_trace_sets(TraceMergeCfg(sets=(tmp_path / "rest", tmp_path / "zero"), out=tmp_path / "all"))
    traces = load_trace_set(tmp_path / "all")
    assert traces.tau_index(0.0) == 0 and traces.tau_index(0.98) == 2
    assert np.array_equal(traces.ap[0].numpy(), full["ap"])
    assert "merged_from" in (tmp_path / "all" / "meta.json").read_text()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(pos=d["pos"] + 0.01), "'pos' differs"),
        (lambda d: d.update(num_gt=d["num_gt"] + 1), "'num_gt' differs"),
        (lambda d: d.update(conf_feat=d["conf_feat"] + 0.01), "'conf_feat' differs"),
        (lambda d: d.update(model_sha256=np.array("other")), "'model_sha256' differs"),
        (lambda d: d.update(mask_ratios=np.array([0.98])), r"both traces record mask ratios \[0\.98\]"),
    ],
)
def test_merging_other_episodes_or_the_same_point_is_refused(change, message):
    from agcp_mj.env.trace import merge_traces

    full = synthetic_trace(3, taus=3)
    zero, rest = _split(full, [0]), _split(full, [1, 2])
    change(zero)
    with pytest.raises(TraceError, match=message):
        merge_traces(rest, zero)


def test_merging_folders_of_different_episodes_is_refused(tmp_path):
    from agcp_mj.env.config import TraceMergeCfg
    from agcp_mj.env.record import merge_trace_sets

    save_trace(tmp_path / "a" / "episode_000000.npz", synthetic_trace(0))
    save_trace(tmp_path / "b" / "episode_000001.npz", synthetic_trace(1))
    with pytest.raises(TraceError, match="not the same episodes"):
        merge_trace_sets(TraceMergeCfg(sets=(tmp_path / "a", tmp_path / "b"), out=tmp_path / "c"))
    with pytest.raises(ValueError, match="at least two"):
        TraceMergeCfg(sets=(tmp_path / "a",), out=tmp_path / "c")


def test_a_trace_before_the_novelty_summaries_replays_but_cannot_be_observed_with_them(tmp_path):
    import torch

    from agcp_mj.env.config import EnvCfg
    from agcp_mj.env.core import DecisionCore
    from agcp_mj.env.replay import TraceSource

    data = synthetic_trace(slots=12)
    old = {k: v for k, v in data.items() if k != "novelty"}
    old.update(version=np.array(3))
    np.savez_compressed(tmp_path / "episode_000000.npz", **old)
    assert np.isnan(load_trace(tmp_path / "episode_000000.npz")["novelty"]).all()
    traces = load_trace_set(tmp_path)
    cfg = EnvCfg(episode_slots=10, mask_ratio=0.78)
    assert DecisionCore(cfg, TraceSource(traces, cfg, num_envs=2)).observe()["G"].shape[-1] == 8
    with pytest.raises(ValueError, match="recorded without the novelty summaries"):
        TraceSource(traces, EnvCfg(episode_slots=10, mask_ratio=0.78, observe_novelty=True), num_envs=2)

    save_trace(tmp_path / "new" / "episode_000000.npz", data)
    observing = EnvCfg(episode_slots=10, mask_ratio=0.78, observe_novelty=True)
    source = TraceSource(load_trace_set(tmp_path / "new"), observing, num_envs=2)
    g = DecisionCore(observing, source).observe()["G"]
    ep, n = source._slot()
    assert g.shape[-1] == 12
    assert torch.equal(g[..., 8:], torch.as_tensor(data["novelty"])[n])
    assert torch.equal(g[..., :8], source.traces.conf_feat[ep, n])
