"""Does training several seeds of a learner as one batch of independent models pay on this machine?

Times one PPO minibatch step's forward and backward pass (Table II: 128 decisions of C = 7 candidates) of
the low-level networks, for one model, for K models one after another, and for K models stacked and run
as one batch with ``torch.func.vmap``. Batching pays only where a step is bound by per-operation overhead
(small networks, a GPU); where the arithmetic itself dominates, K batched models cost K single ones.

    python tools/probe_batched_seeds.py --threads 1 --models 5 [--device cuda]
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import torch
from torch.func import functional_call, stack_module_state, vmap
from torch.nn.attention import SDPBackend, sdpa_kernel

from agcp_mj.rl.models import CandidateEncoder, mlp

CANDIDATES, FEATURES, BATCH = 7, 24, 128


class AttentionActor(torch.nn.Module):
    """The HPPO-AT low-level actor's layers (Eqs. 19-22, Table II sizes)."""

    def __init__(self):
        super().__init__()
        self.encoder = CandidateEncoder(FEATURES, 128, 2, 4, 2, 0.05)
        self.head = mlp([CANDIDATES * 128, 128, CANDIDATES])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(x).flatten(1))


class MlpActor(torch.nn.Module):
    """The HPPO baseline's MLP low level."""

    def __init__(self):
        super().__init__()
        self.net = mlp([CANDIDATES * FEATURES, 256, 256, CANDIDATES])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x.flatten(1))


def timed(fn, repeats: int, device: str) -> float:
    fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - t) / repeats


def probe(cls: type[torch.nn.Module], k: int, repeats: int, device: str) -> dict[str, float]:
    torch.manual_seed(0)
    nets = [cls().to(device) for _ in range(k)]
    x = torch.randn(k, BATCH, CANDIDATES, FEATURES, device=device)
    params, buffers = stack_module_state(nets)
    template = copy.deepcopy(nets[0]).to("meta")

    def one():
        nets[0](x[0]).square().mean().backward()

    def sequential():
        sum(net(x[i]).square().mean() for i, net in enumerate(nets)).backward()

    def batched():
        call = vmap(lambda p, b, xx: functional_call(template, (p, b), (xx,)), randomness="different")
        # the plain (math) attention kernel: CUDA's memory-efficient one fails its backward pass under vmap
        # ("LSE is not correctly aligned")
        with sdpa_kernel(SDPBackend.MATH):
            out = call(params, buffers, x)
        out.square().mean(dim=(1, 2)).sum().backward()

    one_s, seq_s, bat_s = (timed(f, repeats, device) for f in (one, sequential, batched))
    return {"one_ms": one_s * 1e3, "sequential_ms": seq_s * 1e3, "batched_ms": bat_s * 1e3,
            "batched_vs_sequential": seq_s / bat_s}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default=None, help="JSON file for the results")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rows = {name: probe(cls, args.models, args.repeats, args.device)
            for name, cls in (("attention", AttentionActor), ("mlp", MlpActor))}  # fmt: skip
    print(f"{'network':10s} {'one':>9s} {f'{args.models} in turn':>12s} {f'{args.models} batched':>12s} {'gain':>6s}")
    for name, r in rows.items():
        print(f"{name:10s} {r['one_ms']:7.1f}ms {r['sequential_ms']:10.1f}ms {r['batched_ms']:10.1f}ms "
              f"{r['batched_vs_sequential']:5.2f}x")  # fmt: skip
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"models": args.models, "threads": args.threads, "device": args.device, **rows}, f, indent=2)


if __name__ == "__main__":
    main()
