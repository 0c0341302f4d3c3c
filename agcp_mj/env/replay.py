"""Trace mode: a batched slot source that replays recorded episodes (``agcp_mj.env.trace``).

Each env replays a window of ``EnvCfg.episode_slots`` slots of a trace episode, both drawn at random at
every reset from the source's generator, with radio and compute parameters drawn afresh from Table I's
ranges (``params="sampled"``) or those of the recording live run (``params="recorded"``, for an exact
replay). Radio and compute are evaluated online from the recorded geometry (``agcp_mj.env.slot``).
"""

from __future__ import annotations

import torch

from agcp_mj.comm import sample_episode_params
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.slot import SlotInputs, link_geometry, subset_bounds
from agcp_mj.env.trace import TraceSet
from agcp_mj.perception.subsets import subset_codes

PARAMS = ("sampled", "recorded")


class TraceSource:
    """Replays a ``TraceSet`` in ``num_envs`` envs on the trace set's device."""

    DERIVED = ("link_type", "delays_s", "state_prob", "attenuation")
    """Tensors made from the traces when the source is built (left out of a training checkpoint's state)."""

    def __init__(
        self,
        traces: TraceSet,
        cfg: EnvCfg,
        num_envs: int,
        seed: int = 0,
        params: str = "sampled",
        random_windows: bool = True,
        episodes: torch.Tensor | None = None,
    ):
        if params not in PARAMS:
            raise ValueError(f"params must be one of {PARAMS}, got {params!r}")
        if traces.num_slots < cfg.episode_slots:
            raise ValueError(
                f"trace episodes have {traces.num_slots} slots, fewer than EnvCfg.episode_slots={cfg.episode_slots}"
            )
        if cfg.observe_novelty and bool(torch.isnan(traces.novelty).any()):
            raise ValueError(
                "EnvCfg.observe_novelty: these traces were recorded without the novelty summaries (trace version "
                "< 4); record them again, or pass --env.no-observe-novelty"
            )
        self.traces, self.cfg, self.num_envs = traces, cfg, num_envs
        self.device = traces.pos.device
        self.num_candidates = traces.num_candidates
        self.link_type = traces.agent_types[1:]
        self.delays_s = traces.delays_s
        self.tau = traces.tau_index(cfg.mask_ratio)
        self.params, self.random_windows = params, random_windows
        self.generator = torch.Generator(device="cpu").manual_seed(seed)
        self.episodes = episodes  # optional fixed episode order (evaluation): env e plays episodes[e]
        E, C = num_envs, self.num_candidates
        self.episode = torch.zeros(E, dtype=torch.long, device=self.device)
        self.start = torch.zeros(E, dtype=torch.long, device=self.device)
        self.t = torch.zeros(E, dtype=torch.long, device=self.device)
        f64 = dict(dtype=torch.float64, device=self.device)
        self.p_tx_dbm = torch.zeros(E, C, **f64)
        self.pool_hz = torch.zeros(E, 3, **f64)
        self.tflops = torch.zeros(E, C, **f64)
        self.ego_tflops = torch.zeros(E, **f64)
        # the geometry's part of the radio model, once per recorded slot (in one-slot batches, as live mode
        # computes it, so that a replay of a live run agrees with it bit for bit)
        prob, att = [], []
        for ep in range(traces.num_episodes):
            for n in range(traces.num_slots):
                p, a = link_geometry(cfg, self.link_type, traces.pos[ep, n][None], traces.cav_state[ep, n][None])
                prob.append(p[0])
                att.append(a[0])
        shape = (traces.num_episodes, traces.num_slots)
        self.state_prob = torch.stack(prob).view(*shape, -1, 3)
        self.attenuation = torch.stack(att).view(*shape, -1)
        self.reset(torch.arange(E, device=self.device))

    def reseed(self, seed: int) -> None:
        """Restarts the episode and parameter draws from ``seed`` (takes effect at the next reset)."""
        self.generator.manual_seed(seed)

    def reset(self, env_ids: torch.Tensor) -> None:
        n, tr = len(env_ids), self.traces
        if self.episodes is not None:
            ep = self.episodes.to(self.device)[env_ids.to(self.device) % len(self.episodes)]
        else:
            ep = torch.randint(tr.num_episodes, (n,), generator=self.generator).to(self.device)
        span = tr.num_slots - self.cfg.episode_slots
        start = (
            torch.randint(span + 1, (n,), generator=self.generator) if self.random_windows and span else torch.zeros(n)
        )
        self.episode[env_ids] = ep
        self.start[env_ids] = start.long().to(self.device)
        self.t[env_ids] = 0
        if self.params == "recorded":
            self.p_tx_dbm[env_ids] = tr.p_tx_dbm[ep]
            self.pool_hz[env_ids] = tr.pool_hz[ep]
            self.tflops[env_ids] = tr.tflops[ep]
            self.ego_tflops[env_ids] = tr.ego_tflops[ep]
        else:
            p = sample_episode_params(self.cfg.radio, self.cfg.compute, self.link_type.cpu(), n, self.generator)
            self.p_tx_dbm[env_ids] = p.p_tx_dbm.to(self.device)
            self.pool_hz[env_ids] = p.pool_hz.to(self.device)
            self.tflops[env_ids] = p.tflops.to(self.device)
            self.ego_tflops[env_ids] = p.ego_tflops.to(self.device)

    def _slot(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.episode, torch.clamp(self.start + self.t, max=self.traces.num_slots - 1)

    def inputs(self) -> SlotInputs:
        tr, (ep, n) = self.traces, self._slot()
        return SlotInputs(
            link_type=self.link_type,
            pos=tr.pos[ep, n],
            state_prob=self.state_prob[ep, n],
            attenuation=self.attenuation[ep, n],
            conf_peak=tr.conf_peak[ep, n],
            payload_bits=tr.payload_bits[ep, n, self.tau],
            p_tx_dbm=self.p_tx_dbm,
            pool_hz=self.pool_hz,
            tflops=self.tflops,
            ego_tflops=self.ego_tflops,
            flops_light=tr.flops_light[ep],
            flops_send=tr.flops_send[ep, 1:],
            fusion_flops=tr.fusion_flops[ep],
        )

    def kinematics(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        tr, (ep, n) = self.traces, self._slot()
        return tr.pos[ep, n], tr.yaw_roll[ep, n], tr.speed[ep, n]

    def conf_features(self) -> torch.Tensor:
        ep, n = self._slot()
        return self.traces.conf_feat[ep, n]

    def novelty(self) -> torch.Tensor:
        ep, n = self._slot()
        return self.traces.novelty[ep, n]

    def ap(self, codes: torch.Tensor) -> torch.Tensor:
        ep, n = self._slot()
        return self.traces.ap[ep, n, self.tau, :, codes]  # [E, D]

    def ap_bounds(self, available: torch.Tensor, allowed: torch.Tensor, mode: str) -> tuple[torch.Tensor, torch.Tensor]:
        ep, n = self._slot()
        if mode == "subsets":
            return subset_bounds(self.traces.ap[ep, n, self.tau, 0], allowed)  # at delay 0
        ends = torch.stack([torch.zeros_like(ep), subset_codes(available)], dim=1)  # ego alone, all available
        pair = self.traces.ap[ep[:, None], n[:, None], self.tau, 0, ends]
        return pair.amax(1), pair.amin(1)

    def advance(self, active: torch.Tensor) -> None:
        self.t += active.long()
