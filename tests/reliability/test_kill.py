"""Killed at any point, a training run loses nothing: rerun on the same folder, it ends with the curve of a run
never stopped. And a long replay holds its memory flat. (Slow: ``pytest -m slow tests/reliability``.)"""

import json
import os
import random
import resource
import signal
import subprocess
import sys
import time

import pytest
import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.trace import load_trace_set, save_trace, synthetic_trace
from agcp_mj.env.vec_env import AgcpVecEnv
from agcp_mj.rl.config import TrainCfg
from agcp_mj.rl.evaluate import rule_policy, run_episodes
from agcp_mj.rl.train import train_hierarchical
from tests.rl.tiny import TINY

TINY_FLAGS = ["--hppo.low.train-batch-size", "64", "--hppo.low.minibatch-size", "16",
              "--hppo.low.rollout-fragment-length", "16", "--hppo.high.train-batch-size", "16",
              "--hppo.high.minibatch-size", "4", "--hppo.high.rollout-fragment-length", "4",
              "--hppo.attention.hidden", "16", "--hppo.attention.heads", "2",
              "--hppo.attention.layers", "1"]  # fmt: skip


def _curve(folder) -> list[dict]:
    rows = [json.loads(line) for line in (folder / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k != "time_s"} for r in rows]


@pytest.mark.slow
def test_a_run_killed_again_and_again_ends_with_the_uninterrupted_curve(tmp_path):
    for s in range(2):
        save_trace(tmp_path / "traces" / f"episode_{s:06d}.npz", synthetic_trace(s, slots=40, candidates=7, taus=3))
    iterations = 12
    argv = [sys.executable, "-m", "agcp_mj.cli", "rl", "train", "--traces", str(tmp_path / "traces"),
            "--iterations", str(iterations), "--checkpoint-every", "1", "--env.episode-slots", "30",
            "--no-progress", "--threads", "1", *TINY_FLAGS]  # fmt: skip
    whole = TrainCfg(traces=tmp_path / "traces", out=tmp_path / "whole", iterations=iterations, hppo=TINY,
                     env=EnvCfg(episode_slots=30), threads=1, progress=False)  # fmt: skip
    train_hierarchical(whole)
    rng, kills = random.Random(7), 0
    env = dict(os.environ, OMP_NUM_THREADS="1")
    while True:
        proc = subprocess.Popen([*argv, "--out", str(tmp_path / "killed")], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)  # fmt: skip
        try:
            # startup takes a few seconds, then any point of the run (a save included); the fifth start runs on
            proc.wait(timeout=rng.uniform(3.0, 9.0) if kills < 4 else None)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            kills += 1
            continue
        assert proc.returncode == 0, proc.stderr.read().decode()[-2000:]
        break
    assert kills == 4
    assert _curve(tmp_path / "killed") == _curve(tmp_path / "whole")
    last = torch.load(tmp_path / "killed" / "last.pt", weights_only=True)
    assert last["iteration"] == iterations and not list((tmp_path / "killed").glob("*.tmp"))


@pytest.mark.slow
def test_a_thousand_trace_episodes_in_one_process_keep_memory_flat(tmp_path):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    traces = load_trace_set(tmp_path)
    cfg = EnvCfg(episode_slots=30)

    def episodes(n: int) -> None:
        for e in range(n // 50):
            env = AgcpVecEnv.from_traces(traces, cfg, num_envs=50, seed=e)
            run_episodes(env, rule_policy("all-random", env, e))

    episodes(100)  # warm-up: allocator and caches settle
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.monotonic()
    episodes(1000)
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert after <= 1.05 * before, (before, after, time.monotonic() - t0)
