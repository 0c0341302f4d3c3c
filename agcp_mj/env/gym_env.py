"""The decision problem as a gymnasium ``Env`` (one env; ``AgcpVecEnv`` is the batched rsl-rl form).

Both levels are exposed in one step: the action is ``{"interval": i, "partners": x}``; ``interval`` (an
index into ``EnvCfg.intervals``) is used only when the observation's ``high_turn`` is 1, i.e. at the first
decision of an episode and after every ``EnvCfg.high_level_period`` low-level decisions; ``partners`` (the
mask x over the C candidates) is held for the k slots of the interval in effect. The reward is the
low-level return R^l (sum of the k slot rewards); ``info["high_done"]`` marks the end of a high-level
period and ``info["high_reward"]`` then holds R^h. Episodes end by time limit (``truncated``) after
``EnvCfg.episode_slots`` slots. ``info`` also holds the per-slot means of AP, latency (s), Tchebycheff
distance and number of fused partners over the step's slots, and the dropped-partner counts.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.core import INFO_COUNTS, INFO_SUMS, DecisionCore
from agcp_mj.env.observations import D_F, D_R, dims
from agcp_mj.env.replay import TraceSource
from agcp_mj.env.trace import TraceSet, load_trace_set


class AgcpEnv(gym.Env):
    """One ego-CAV's two-level decision problem over a slot source (trace replay or live)."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, cfg: EnvCfg, source):
        if source.num_envs != 1:
            raise ValueError(f"AgcpEnv runs one env; the source has {source.num_envs} (use AgcpVecEnv)")
        self.cfg, self.source = cfg, source
        self.core = DecisionCore(cfg, source)
        C = source.num_candidates
        d_g, d_high = dims(cfg.observe_novelty)
        box = lambda low, high, shape: gym.spaces.Box(low, high, shape, dtype=np.float32)  # noqa: E731
        self.observation_space = gym.spaces.Dict(
            {
                "F": box(-1e3, 1e3, (C, D_F)),  # positions / 100 m: 100 km either way
                "G": box(0.0, 1e3, (C, d_g)),  # the novelty's counts / 10 may pass 1
                "M": box(0.0, 1e3, (C, D_R)),
                "available": gym.spaces.MultiBinary(C),
                "high": box(-1e3, 1e3, (d_high,)),
                "high_turn": gym.spaces.Discrete(2),
                "k": gym.spaces.Discrete(max(cfg.intervals) + 1),
            }
        )
        self.action_space = gym.spaces.Dict(
            {"interval": gym.spaces.Discrete(len(cfg.intervals)), "partners": gym.spaces.MultiBinary(C)}
        )

    @classmethod
    def from_traces(cls, traces: TraceSet | str | Path, cfg: EnvCfg | None = None, seed: int = 0, **kwargs) -> AgcpEnv:
        """Trace mode: replays random windows of the trace set's episodes (``TraceSource`` keywords)."""
        cfg = cfg or EnvCfg()
        traces = traces if isinstance(traces, TraceSet) else load_trace_set(traces)
        return cls(cfg, TraceSource(traces, cfg, 1, seed=seed, **kwargs))

    def _obs(self) -> dict:
        o = self.core.observe()
        return {
            "F": o["F"][0].numpy().astype(np.float32),
            "G": o["G"][0].numpy().astype(np.float32),
            "M": o["M"][0].numpy().astype(np.float32),
            "available": o["available"][0].numpy().astype(np.int8),
            "high": o["high"][0].numpy().astype(np.float32),
            "high_turn": int(o["high_turn"][0]),
            "k": int(o["k"][0]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.source.reseed(seed)
        self.core.reset(torch.zeros(1, dtype=torch.long))
        return self._obs(), {"t": 0}

    def step(self, action: dict):
        interval = torch.tensor([int(action["interval"])])
        partners = torch.as_tensor(np.asarray(action["partners"]).reshape(1, -1)).bool()
        reward, done, info = self.core.step(interval, partners)
        slots = max(int(info["slots"][0]), 1)
        out = {k: float(info[k][0]) / slots for k in INFO_SUMS}
        out.update({k: int(info[k][0]) for k in INFO_COUNTS})
        out.update(
            slots=int(info["slots"][0]),
            k=int(info["k"][0]),
            high_done=bool(info["high_done"][0]),
            high_reward=float(info["high_reward"][0]),
            t=int(self.core.t[0]),
        )
        return self._obs(), float(reward[0]), False, bool(done[0]), out
