"""Export of both levels (TorchScript and ONNX) gives the runner's deterministic actions."""

import numpy as np
import pytest
import torch

from agcp_mj.env import AgcpVecEnv, EnvCfg, load_trace_set, save_trace
from agcp_mj.env.trace import synthetic_trace
from tests.rl.tiny import TINY


@pytest.mark.parametrize(
    "algo",  # the GRU export takes 11 s and Fix-Frequency's networks are HPPO-AT's: both in the slow run
    [
        "hppo-at",
        pytest.param("hppo-gru", marks=pytest.mark.slow),
        "himpala",
        pytest.param("fix-frequency", marks=pytest.mark.slow),
    ],
)
def test_exported_policies_act_like_the_runner(tmp_path, algo):
    from onnx.reference import ReferenceEvaluator

    from agcp_mj.rl.config import ExportCfg, TrainCfg
    from agcp_mj.rl.export import export_policies
    from agcp_mj.rl.runner import HierarchicalRunner
    from agcp_mj.rl.train import algo_cfg, train_hierarchical

    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    cfg = TrainCfg(algo=algo, traces=tmp_path, out=tmp_path / "run", iterations=1, hppo=TINY,
                   env=EnvCfg(episode_slots=20), progress=False)  # fmt: skip
    train_hierarchical(cfg)
    files = export_policies(ExportCfg(checkpoint=tmp_path / "run" / "last.pt"))
    env = AgcpVecEnv.from_traces(load_trace_set(tmp_path), cfg.env, num_envs=5, seed=3)
    runner = HierarchicalRunner(env, algo_cfg(cfg))
    runner.load(tmp_path / "run" / "last.pt")
    obs = env.get_observations()
    expected = runner.act(obs)
    low_in = (obs["low"], obs["available"])
    high_in = (obs["high_hist"],) if algo == "hppo-gru" else (obs["high"],)
    low = torch.jit.load(str(files["low_policy.pt"]))
    high = torch.jit.load(str(files["high_policy.pt"]))
    assert torch.equal(low(*low_in), expected[:, 1:]) and torch.equal(high(*high_in)[:, 0], expected[:, 0])
    # ONNX at another batch size than the export's (2): the batch dimension is dynamic
    names = {"low": low_in, "high": high_in}
    for level, inputs in names.items():
        sess = ReferenceEvaluator(str(files[f"{level}_policy.onnx"]))
        feeds = {name: t.numpy() for name, t in zip(sess.input_names, inputs, strict=True)}
        (got,) = sess.run(None, feeds)
        want = expected[:, 1:] if level == "low" else expected[:, :1]
        np.testing.assert_array_equal(got, want.numpy())
