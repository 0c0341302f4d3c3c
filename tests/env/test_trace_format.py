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
    assert tuple(traces.ap.shape) == (2, 12, 2, 8)
    assert traces.tau_index(0.98) == 1
    with pytest.raises(ValueError, match=r"no operating point for mask ratio 0\.5"):
        traces.tau_index(0.5)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(version=np.array(99)), "trace version 99"),
        (lambda d: d.pop("ap"), r"missing fields \['ap'\]"),
        (lambda d: d.update(ap=d["ap"][:, :, :4]), "field 'ap' has shape"),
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


def test_recording_needs_its_env_at_a_recorded_operating_point():
    """The live env that drives a recording runs at one of the recorded mask ratios, else it says which flag to pass."""
    from agcp_mj.env.config import EnvCfg
    from agcp_mj.env.record import TraceGenCfg

    with pytest.raises(ValueError, match=r"--env\.mask-ratio"):
        TraceGenCfg(mask_ratios=(0.0,), env=EnvCfg(mask_ratio=0.98))
    assert TraceGenCfg(mask_ratios=(0.0,), env=EnvCfg(mask_ratio=0.0)).mask_ratios == (0.0,)
