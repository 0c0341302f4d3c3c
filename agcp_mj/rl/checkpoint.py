"""A decision learner's checkpoint (``last.pt`` of ``agcp rl train``): both levels' networks and optimizers,
the iteration, and the learner's and the env's configs as plain data (``agcp_mj.checkpoints``)."""

from __future__ import annotations

from pathlib import Path

import torch

from agcp_mj.checkpoints import CheckpointError, read_checkpoint, save_checkpoint
from agcp_mj.env.config import EnvCfg
from agcp_mj.plain import from_plain
from agcp_mj.rl.config import HppoTrainCfg, OffPolicyCfg

POLICY_KIND = "agcp-policy"
POLICY_VERSION = 1
LEARNER_CFGS = {cls.__name__: cls for cls in (HppoTrainCfg, OffPolicyCfg)}
"""The configs a runner is built from, by the name a checkpoint records."""


def save_policy(path: str | Path, cfg: HppoTrainCfg | OffPolicyCfg, env_cfg: EnvCfg, **state: object) -> Path:
    """Writes a learner's ``state`` with its configs; the checkpoint it replaces is kept as the backup."""
    return save_checkpoint(path, POLICY_KIND, POLICY_VERSION, backup=True, learner_cfg=type(cfg).__name__,
                           cfg=cfg, env_cfg=env_cfg, **state)  # fmt: skip


def read_policy(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """A learner's checkpoint, ``cfg`` and ``env_cfg`` rebuilt as configs; ``CheckpointError`` naming the
    file if it is not one (a perception checkpoint, say)."""
    ckpt = read_checkpoint(path, POLICY_KIND, (POLICY_VERSION,), map_location)
    try:
        ckpt["cfg"] = from_plain(LEARNER_CFGS[ckpt["learner_cfg"]], ckpt["cfg"])
        ckpt["env_cfg"] = from_plain(EnvCfg, ckpt["env_cfg"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: its configs do not load ({exc})") from None
    return ckpt


def env_state(env: object) -> dict:
    """What a trace-mode training run needs to continue exactly where it stopped: every tensor and generator
    of the vec env, its decision core and its slot source, and torch's global generator (the policies'
    sampling)."""
    return {"torch_rng": torch.get_rng_state(), **{name: _tensors(obj) for name, obj in _parts(env).items()}}


def load_env_state(env: object, state: dict) -> None:
    """Puts ``env`` (and torch's global generator) back into a state of ``env_state``."""
    torch.set_rng_state(state["torch_rng"])
    for name, obj in _parts(env).items():
        for key, value in state[name].items():
            current = getattr(obj, key)
            if isinstance(current, torch.Generator):
                current.set_state(value["generator_state"])
            else:
                setattr(obj, key, value.to(current.device))
    env.core._cache = None  # recomputed from the restored state


def _parts(env: object) -> dict[str, object]:
    return {"env": env, "core": env.core, "source": env.source}


def _tensors(obj: object) -> dict:
    """Every tensor and generator of ``obj`` but those its class names ``DERIVED`` (made from the traces or
    the config, not changed by stepping)."""
    derived = getattr(type(obj), "DERIVED", ())
    out = {}
    for key, value in vars(obj).items():
        if key in derived:
            continue
        if isinstance(value, torch.Tensor):
            out[key] = value
        elif isinstance(value, torch.Generator):
            out[key] = {"generator_state": value.get_state()}
    return out
