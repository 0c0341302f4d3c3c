"""The decision problem as an rsl-rl 5.5.1 ``VecEnv``: batched trace replay (or live worlds) in torch, on CPU
or CUDA.

Actions [N, 1 + C] (float, as rsl-rl stores them): column 0 is the interval index into ``EnvCfg.intervals``
(used only where the previous observation's ``high_turn`` was 1), columns 1.. the partner mask (> 0.5 =
selected). One ``step`` is one low-level decision of k slots (see ``agcp_mj.env.core``).

Observation groups (TensorDict, batch [N]):
- ``low`` [N, C, D_f + D_g + D_r = 24]: F | G | M per candidate (the attention policy's input);
- ``available`` [N, C]: A_n (1.0 / 0.0), for masking;
- ``high`` [N, 27]: the high-level state;
- ``high_turn`` [N, 1]: 1.0 where the next step's interval is taken from the action;
- ``high_hist`` [N, H, 27]: ``high`` at this episode's last H - 1 high-level decision points, oldest first,
  then the current ``high`` (zeros before the episode's first decision; H = ``EnvCfg.high_history``).

Extras: ``time_outs`` (every episode ends by its time limit), ``high_done`` / ``high_reward`` (R^h of the
periods that ended), ``high_turn`` of the new observation, ``slots`` (slots each decision covered), and
``log`` with per-slot means over the step (``Env/ap``, ``Env/latency_ms``, ``Env/tchebycheff``,
``Env/partners``) and dropped-partner rates. Done envs are reset inside ``step``; the returned observation
is the new episode's first. ``init_at_random_ep_len`` is not supported: trace windows already start at
random slots.
"""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.core import INFO_COUNTS, DecisionCore
from agcp_mj.env.replay import TraceSource
from agcp_mj.env.trace import TraceSet


class AgcpVecEnv(VecEnv):
    def __init__(self, cfg: EnvCfg, source):
        self.cfg = cfg
        self.source = source
        self.core = DecisionCore(cfg, source)
        self.num_envs = source.num_envs
        self.num_candidates = source.num_candidates
        self.num_actions = 1 + self.num_candidates
        self.max_episode_length = cfg.episode_slots  # decisions per episode are at most this many (k = 1)
        self.device = source.device
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._hist: torch.Tensor | None = None  # [N, H - 1, 27]: high at the past decision points
        self._high: torch.Tensor | None = None  # the last observation's high
        self.last_info: dict[str, torch.Tensor] | None = None
        """The core's per-env ``info`` of the last ``step`` (sums over the decision's slots)."""

    @classmethod
    def from_traces(cls, traces: TraceSet, cfg: EnvCfg | None = None, num_envs: int = 1, seed: int = 0, **kwargs):
        """Trace mode on the trace set's device (``TraceSource`` keywords)."""
        cfg = cfg or EnvCfg()
        return cls(cfg, TraceSource(traces, cfg, num_envs, seed=seed, **kwargs))

    def get_observations(self) -> TensorDict:
        o = self.core.observe()
        low = torch.cat([o["F"], o["G"], o["M"]], dim=-1)
        if self._hist is None:
            self._hist = o["high"].new_zeros(self.num_envs, self.cfg.high_history - 1, o["high"].shape[-1])
        self._high = o["high"]
        return TensorDict(
            {
                "low": low,
                "available": o["available"].float(),
                "high": o["high"],
                "high_turn": o["high_turn"].float()[:, None],
                "high_hist": torch.cat([self._hist, o["high"][:, None]], dim=1),
            },
            batch_size=[self.num_envs],
            device=self.device,
        )

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        actions = actions.to(self.device)
        k_index = torch.clamp(torch.round(actions[:, 0]).long(), 0, len(self.cfg.intervals) - 1)
        if self._high is None:
            self.get_observations()
        turn = self.core.high_turn.clone()
        reward, done, info = self.core.step(k_index, actions[:, 1:] > 0.5)
        self.last_info = info
        self._push_history(turn, done)
        self.episode_length_buf += 1
        slots = torch.clamp(info["slots"].sum(), min=1).double()
        log = {
            "Env/ap": info["ap"].sum() / slots,
            "Env/latency_ms": 1e3 * info["latency_s"].sum() / slots,
            "Env/tchebycheff": info["tchebycheff"].sum() / slots,
            "Env/partners": info["partners"].sum() / slots,
            **{f"Env/{k}_per_slot": info[k].sum() / slots for k in INFO_COUNTS},
        }
        ids = torch.nonzero(done).flatten()
        self.core.reset(ids)
        self.episode_length_buf[ids] = 0
        obs = self.get_observations()
        extras = {
            "time_outs": done.clone(),
            "high_done": info["high_done"],
            "high_reward": info["high_reward"].float(),
            "high_turn": self.core.high_turn.clone(),
            "slots": info["slots"],
            "log": {k: float(v) for k, v in log.items()},
        }
        return obs, reward.float(), done, extras

    def _push_history(self, turn: torch.Tensor, done: torch.Tensor) -> None:
        """Appends the high-level state of the envs that were at a decision point; clears ended episodes."""
        if self._hist.shape[1] > 0:
            pushed = torch.cat([self._hist[:, 1:], self._high[:, None]], dim=1)
            self._hist = torch.where(turn[:, None, None], pushed, self._hist)
        self._hist = torch.where(done[:, None, None], torch.zeros_like(self._hist), self._hist)
