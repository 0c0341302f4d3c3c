"""Data-parallel training (rsl-rl's multi-GPU path) with the gloo backend and two CPU processes."""

import os
import socket
import subprocess
import sys

import pytest
import torch
import torch.multiprocessing as mp

from agcp_mj.env import AgcpVecEnv, EnvCfg, load_trace_set, save_trace
from agcp_mj.env.trace import synthetic_trace
from tests.rl.tiny import TINY


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, port: int, folder: str) -> None:
    import torch.distributed as dist

    from agcp_mj.rl.distributed import DistInfo, setup
    from agcp_mj.rl.runner import HierarchicalRunner

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    info = DistInfo(rank=rank, local_rank=rank, world_size=2)
    device = setup(info, "cpu")
    torch.manual_seed(rank)  # different initial weights: the broadcast must make them equal
    env = AgcpVecEnv.from_traces(load_trace_set(folder), EnvCfg(episode_slots=20), num_envs=4, seed=100 * rank)
    runner = HierarchicalRunner(env, TINY, device=device, dist=info)
    start = {k: v.clone() for k, v in runner.low.actor.state_dict().items()}
    runner.learn(2, log_every=0)
    torch.save({"start": start, "low": runner.low.actor.state_dict(), "high": runner.high.actor.state_dict()},
               f"{folder}/rank{rank}.pt")  # fmt: skip
    dist.destroy_process_group()


def test_two_processes_start_equal_and_stay_equal(tmp_path):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    mp.spawn(_worker, args=(free_port(), str(tmp_path)), nprocs=2, join=True)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1))
    for key in r0["start"]:
        assert torch.equal(r0["start"][key], r1["start"][key])  # rank 0's weights were broadcast
    moved = False
    for level in ("low", "high"):
        for key in r0[level]:
            assert torch.equal(r0[level][key], r1[level][key]), (level, key)  # averaged gradients: same updates
    for key in r0["low"]:
        moved |= not torch.equal(r0["low"][key], r0["start"][key])
    assert moved  # they did train (each on its own envs' data)


@pytest.mark.slow  # the default suite stays under 5 minutes on the 2-core CPU
def test_agcp_train_runs_under_torchrun(tmp_path):
    save_trace(tmp_path / "episode_000000.npz", synthetic_trace(0, slots=40, candidates=7, taus=3))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", f"--master_port={free_port()}",
           "-m", "agcp_mj.cli", "rl", "train", "--traces", str(tmp_path), "--out", str(out), "--iterations", "2",
           "--threads", "1", "--no-progress", "--env.episode-slots", "20",
           "--hppo.low.train-batch-size", "64", "--hppo.low.minibatch-size", "16",
           "--hppo.low.rollout-fragment-length", "16", "--hppo.high.train-batch-size", "16",
           "--hppo.high.minibatch-size", "4", "--hppo.high.rollout-fragment-length", "4",
           "--hppo.attention.hidden", "16", "--hppo.attention.heads", "2", "--hppo.attention.layers", "1"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    lines = (out / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 2  # rank 0 alone logs (the means over both processes)
    assert torch.load(out / "last.pt", weights_only=True)["iteration"] == 2
