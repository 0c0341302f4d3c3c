"""``agcp traces record``: one recorded episode carries the fingerprint of its detector; a rerun resumes, and
a folder of other settings is refused naming them."""

import dataclasses

import numpy as np
import pytest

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
