"""``agcp rl export``: both levels of a trained hierarchical learner as deployable deterministic policies, in
TorchScript (``torch.jit.trace``) and ONNX.

- ``low_policy.{pt,onnx}``: inputs ``low`` [N, C, 24] and ``available`` [N, C] (the ``AgcpVecEnv``
  observation groups of the same names), output ``mask`` [N, C] (1.0 = partner selected; never an
  unavailable one);
- ``high_policy.{pt,onnx}``: input ``high`` [N, 27] (``high_hist`` [N, H, 27] for HPPO-GRU), output
  ``interval`` [N, 1] (an index into ``EnvCfg.intervals``; Fix-Frequency's is a constant).

The batch dimension is dynamic in both formats. Outputs equal ``HierarchicalRunner.act`` (tested).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import torch
from torch import nn

from agcp_mj.output import write_text_atomic
from agcp_mj.rl.checkpoint import read_policy
from agcp_mj.rl.config import ExportCfg
from agcp_mj.rl.runner import HierarchicalRunner


class DeterministicPolicy(nn.Module):
    """One level's actor on plain tensors: the observation groups are passed positionally, in ``groups``
    order; the output is the actor's deterministic action."""

    def __init__(self, actor: nn.Module, groups: list[str], constant: float | None = None):
        super().__init__()
        self.actor, self.groups, self.constant = actor.eval(), groups, constant

    def forward(self, *tensors: torch.Tensor) -> torch.Tensor:
        out = self.actor(dict(zip(self.groups, tensors, strict=True)))
        return torch.full_like(out, self.constant) if self.constant is not None else out


def _groups(model: nn.Module) -> list[str]:
    """The observation groups a model reads (rsl-rl's models list them; ours read one ``group``)."""
    return list(model.obs_groups) if hasattr(model, "obs_groups") else [model.group]


def policies(runner: HierarchicalRunner) -> dict[str, tuple[DeterministicPolicy, list[str], str]]:
    """(module, input names, output name) of each level of ``runner``."""
    low_groups, high_groups = [*_groups(runner.low.actor), "available"], _groups(runner.high.actor)
    high = runner.high.actor
    constant = float(runner.cfg.fix_interval) if runner.cfg.fix_interval is not None else None
    return {
        "low_policy": (DeterministicPolicy(runner.low.actor, low_groups), low_groups, "mask"),
        "high_policy": (DeterministicPolicy(high, high_groups, constant), high_groups, "interval"),
    }


def export_policies(cfg: ExportCfg) -> dict[str, Path]:
    """Writes the TorchScript (and ONNX) files; returns them by name."""
    from agcp_mj.env.config import EnvCfg
    from agcp_mj.env.trace import load_trace_set
    from agcp_mj.env.vec_env import AgcpVecEnv

    saved = read_policy(cfg.checkpoint)  # refuses a file that is not a learner's checkpoint, by name
    traces = cfg.traces or Path(json.loads((cfg.checkpoint.parent / "config.json").read_text())["traces"])
    env_cfg = saved.get("env_cfg", EnvCfg())
    env = AgcpVecEnv.from_traces(load_trace_set(traces), env_cfg, num_envs=2)
    if not hasattr(saved["cfg"], "low_model"):
        raise ValueError(f"{cfg.checkpoint}: export covers the PPO family (hppo-at, hppo, hppo-gru, fix-frequency)")
    runner = HierarchicalRunner(env, saved["cfg"])
    runner.load(cfg.checkpoint)
    runner.low.eval_mode()
    runner.high.eval_mode()
    obs = env.get_observations()
    out = cfg.out or cfg.checkpoint.parent / "export"
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    levels = policies(runner)
    for name, (module, inputs, output) in levels.items():
        example = tuple(obs[g].float() for g in inputs)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # torch.jit.trace: still the TorchScript route
            traced = torch.jit.trace(module, example, check_trace=False)
        traced.save(str(out / f"{name}.pt"))
        written[f"{name}.pt"] = out / f"{name}.pt"
        if cfg.onnx:
            batch = torch.export.Dim("batch", min=1)
            torch.onnx.export(
                module,
                example,
                str(out / f"{name}.onnx"),
                input_names=inputs,
                output_names=[output],
                dynamic_shapes={"tensors": tuple({0: batch} for _ in inputs)},
                dynamo=True,
                external_data=False,
                verbose=False,
            )
            written[f"{name}.onnx"] = out / f"{name}.onnx"
    write_text_atomic(
        out / "policies.json",
        json.dumps(
            {name: {"inputs": inputs, "output": output} for name, (_, inputs, output) in levels.items()}
            | {"learner": runner.cfg.learner, "intervals": list(env_cfg.intervals), "checkpoint": str(cfg.checkpoint)},
            indent=2,
        ),
    )
    for path in written.values():
        print(f"wrote {path}")
    return written
