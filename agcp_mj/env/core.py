"""The two-level decision logic of Sec. III-A over a batched slot source (trace replay or live simulation).

One ``step`` is one low-level decision: the partner mask x is held for k slots (fewer at the episode's end),
and k, the interval, is taken from the action only where the env is at a high-level decision point (every
``EnvCfg.high_level_period`` low-level decisions, and at the first decision of an episode). The step returns
the low-level return R^l = sum of the k slot rewards; when a high-level period ends, ``info["high_done"]``
is set and ``info["high_reward"]`` holds R^h, the sum over the period's slots.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import torch

from agcp_mj.env import observations as obs_lib
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.delivery import delivered_ap
from agcp_mj.env.reward import ap_distance, latency_distance, slot_reward, tchebycheff_distance
from agcp_mj.env.slot import SlotInputs, allowed_subsets, apply_selection, availability, c7_limits
from agcp_mj.perception.subsets import subset_codes

INFO_SUMS = ("ap", "ap_at_once", "latency_s", "tchebycheff", "d_ap", "d_l", "partners", "comm_s", "switches")
"""Per-slot quantities summed over a decision's slots in ``info`` (divide by ``info['slots']``)."""
INFO_COUNTS = ("drop_unavailable", "drop_bandwidth", "drop_sinr", "drop_late", "c8_violated")


class SlotSource(Protocol):
    """Where the slots come from: ``TraceSource`` (replay) or ``LiveSource`` (simulation)."""

    num_envs: int
    num_candidates: int
    link_type: torch.Tensor  # [C]
    device: torch.device

    def reset(self, env_ids: torch.Tensor) -> None: ...

    def inputs(self) -> SlotInputs: ...

    def kinematics(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(pos [E, A, 3], yaw_roll [E, A, 2], speed [E, A]) of the current slot."""
        ...

    def conf_features(self) -> torch.Tensor:
        """The confidence summaries [E, C, D_g] of the current slot."""
        ...

    def novelty(self) -> torch.Tensor:
        """The candidates' novelty summaries [E, C, D_n] of the current slot (``agcp_mj.perception.novelty``)."""
        ...

    delays_s: torch.Tensor  # [D] the delivery delays its APs are given at (``agcp_mj.env.delivery``)

    def ap(self, codes: torch.Tensor) -> torch.Tensor:
        """AP [E, D] of the ego fused with the subsets ``codes`` [E] at the current slot, delivered at each of
        ``delays_s``."""
        ...

    def ap_bounds(self, available: torch.Tensor, allowed: torch.Tensor, mode: str) -> tuple[torch.Tensor, torch.Tensor]:
        """(AP_max, AP_min) [E] at delay 0 (``EnvCfg.ap_bounds``): over the subsets ``allowed`` [E, 2^C]
        (``subsets``), or the ego alone and all of ``available`` [E, C] (``anchors``)."""
        ...

    def advance(self, active: torch.Tensor) -> None:
        """Moves the envs of ``active`` [E] to their next slot."""
        ...


class DecisionCore:
    """Batched state of the two levels: slot index, interval in effect, position in the high-level period,
    the previous cooperation set and the history features of the high-level state."""

    DERIVED = ("intervals",)
    """Tensors made from the config (left out of a training checkpoint's state)."""

    def __init__(self, cfg: EnvCfg, source: SlotSource):
        self.cfg = cfg
        self.source = source
        E, C, dev = source.num_envs, source.num_candidates, source.device
        self.num_envs, self.num_candidates, self.device = E, C, dev
        self.intervals = torch.tensor(cfg.intervals, dtype=torch.long, device=dev)
        self.link_types = tuple(int(t) for t in source.link_type.tolist())  # fixed: C7's subset table, no sync
        if cfg.delivery_delay and len(source.delays_s) < 2:
            raise ValueError(
                "EnvCfg.delivery_delay: the slot source gives AP at delay 0 only (traces recorded without delivery "
                "delays); record the traces again, or pass --env.no-delivery-delay"
            )
        self.lambda_ap, self.lambda_l = cfg.lambdas
        self.t = torch.zeros(E, dtype=torch.long, device=dev)
        self.k = torch.ones(E, dtype=torch.long, device=dev)
        self.k_index = torch.zeros(E, dtype=torch.long, device=dev)
        self.decisions = torch.zeros(E, dtype=torch.long, device=dev)  # low-level decisions in this period
        self.previous = torch.zeros(E, C, dtype=torch.bool, device=dev)
        self.r_low_prev = torch.zeros(E, dtype=torch.float64, device=dev)
        self.r_high_prev = torch.zeros(E, dtype=torch.float64, device=dev)
        self.r_high_acc = torch.zeros(E, dtype=torch.float64, device=dev)
        self.high_slots = torch.zeros(E, dtype=torch.long, device=dev)
        self._cache = None
        self._bounds = None
        self.slot_log: list[dict[str, torch.Tensor]] | None = None
        """Set to a list to collect every slot's details (evaluation, tests, visualisation)."""
        self.on_slot: Callable[[dict[str, torch.Tensor]], None] | None = None
        """Called with each slot's details (those of ``slot_log``) before the source advances past it."""
        self._reset_state(torch.arange(E, device=dev))

    # ------------------------------------------------------------------ episodes
    def reset(self, env_ids: torch.Tensor) -> None:
        """New episodes for ``env_ids``: both countdowns and the history start afresh. (A source starts at its
        first episodes: a new core needs no reset.)"""
        if len(env_ids) == 0:
            return
        self.source.reset(env_ids)
        self._reset_state(env_ids)

    def _reset_state(self, env_ids: torch.Tensor) -> None:
        self._cache = None
        for buf in (self.t, self.decisions, self.high_slots):
            buf[env_ids] = 0
        self.k[env_ids] = self.intervals[0]
        self.k_index[env_ids] = 0
        self.previous[env_ids] = False
        for buf in (self.r_low_prev, self.r_high_prev, self.r_high_acc):
            buf[env_ids] = 0.0

    @property
    def high_turn(self) -> torch.Tensor:
        """[E] bool: the next step's interval comes from the action."""
        return self.decisions == 0

    # ------------------------------------------------------------------ observation
    def _slot_state(self):
        """(inputs, availability) of the current slot, computed once per slot and cooperation set
        (``observe`` and the first slot of the next ``step`` share them)."""
        if self._cache is None:
            inp = self.source.inputs()
            self._cache = (inp, availability(self.cfg, inp, self.previous))
            self._bounds = None
        return self._cache

    def observe(self) -> dict[str, torch.Tensor]:
        """The low-level state (F, G, M, availability), the high-level state and the decision flags."""
        src = self.source
        inp, avail = self._slot_state()
        pos, yaw_roll, speed = src.kinematics()
        f = obs_lib.spatial_features(src.link_type, pos, yaw_roll, speed)
        g = src.conf_features()
        if self.cfg.observe_novelty:
            g = torch.cat([g, src.novelty()], -1)
        m = obs_lib.resource_features(
            inp.tflops, inp.state_prob, inp.pool_hz, src.link_type, self.previous.sum(-1), avail.available
        )
        high = obs_lib.high_level_features(
            f, g, m, self.k, int(self.intervals.max()), self.r_low_prev, self.r_high_prev
        )
        return {
            "F": f,
            "G": g.float(),
            "M": m,
            "available": avail.available,
            "high": high.float(),
            "high_turn": self.high_turn,
            "k": self.k.clone(),
            "t": self.t.clone(),
        }

    # ------------------------------------------------------------------ step
    def score(self, selection: torch.Tensor):
        """What ``selection`` [E, C] (bool) would give at the current slot, changing nothing: (outcome, AP [E]
        as delivered, AP [E, D] at the source's delays, (AP_max, AP_min) [E], d_AP [E], d_L [E]). ``step``
        scores its slots with it; an oracle may score every selection."""
        cfg, src = self.cfg, self.source
        inp, avail = self._slot_state()
        out = apply_selection(cfg, inp, avail, selection, self.previous)
        ap_delays = src.ap(subset_codes(out.fused)).double()
        ap = delivered_ap(ap_delays, src.delays_s, out.latency_s) if cfg.delivery_delay else ap_delays[:, 0]
        if self._bounds is None:  # the same for every selection of the slot
            allowed = allowed_subsets(avail.available, self.link_types, c7_limits(cfg, inp))
            self._bounds = tuple(b.double() for b in src.ap_bounds(avail.available, allowed, cfg.ap_bounds))
        ap_max, ap_min = self._bounds
        d_ap = ap_distance(ap, ap_max, ap_min)
        d_l = latency_distance(out.latency_s, out.latency_min_s, cfg.l_max_s)
        return out, ap, ap_delays, (ap_max, ap_min), d_ap, d_l

    def step(self, k_index: torch.Tensor, selection: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """One low-level decision for every env.

        Args:
            k_index: [E] index into ``EnvCfg.intervals``, used where ``high_turn``.
            selection: [E, C] bool partner mask x.

        Returns:
            (R^l [E] float64, done [E] bool, info): ``info`` holds, per env, ``slots`` (slots this decision
            covered), the sums of ``INFO_SUMS`` and counts of ``INFO_COUNTS`` over them, ``high_done`` and
            ``high_reward`` (R^h where a period ended), ``k`` (the interval in effect).
        """
        cfg, src, E = self.cfg, self.source, self.num_envs
        k_index = torch.as_tensor(k_index, device=self.device).long().reshape(E)
        if torch.any((k_index < 0) | (k_index >= len(self.intervals))):
            raise ValueError(f"interval index must be in 0..{len(self.intervals) - 1}, got {k_index.tolist()}")
        selection = torch.as_tensor(selection, device=self.device).bool().reshape(E, self.num_candidates)
        turn = self.high_turn
        self.k_index = torch.where(turn, k_index, self.k_index)
        self.k = self.intervals[self.k_index]
        slots = torch.minimum(self.k, cfg.episode_slots - self.t)
        reward = torch.zeros(E, dtype=torch.float64, device=self.device)
        sums = {key: torch.zeros(E, dtype=torch.float64, device=self.device) for key in INFO_SUMS + INFO_COUNTS}
        for j in range(int(slots.max())):
            active = j < slots
            inp, avail = self._slot_state()
            out, ap, ap_delays, (ap_max, ap_min), d_ap, d_l = self.score(selection)
            r = slot_reward(d_ap, d_l, self.lambda_ap, self.lambda_l)
            w = active.double()
            reward += w * r
            values = {
                "ap": ap,
                "ap_at_once": ap_delays[:, 0],
                "latency_s": out.latency_s,
                "tchebycheff": tchebycheff_distance(d_ap, d_l, self.lambda_ap, self.lambda_l),
                "d_ap": d_ap,
                "d_l": d_l,
                "partners": out.fused.sum(-1).double(),
                "comm_s": out.comm_s,
                "switches": (out.switch_s > 0).double(),
                "c8_violated": out.c8_violated.double(),
            }
            for key in ("drop_unavailable", "drop_bandwidth", "drop_sinr", "drop_late"):
                values[key] = getattr(out, key).sum(-1).double()
            for key, v in values.items():
                sums[key] += w * v
            if self.slot_log is not None or self.on_slot is not None:
                entry = (
                    {"t": self.t.clone(), "active": active, "selection": selection, "fused": out.fused,
                     "configured": out.configured, "ap_max": ap_max, "ap_min": ap_min,
                     "latency_min_s": out.latency_min_s, "switch_s": out.switch_s, "data_ready_s": out.data_ready_s,
                     "postproc_s": out.postproc_s, "rate_bps": out.rate_bps, "available": avail.available,
                     "k": self.k.clone(), "payload_bits": inp.payload_bits, "reward": r, **values}
                )  # fmt: skip
                if self.slot_log is not None:
                    self.slot_log.append(entry)
                if self.on_slot is not None:
                    self.on_slot(entry)
            self.previous = torch.where(active[:, None], out.configured, self.previous)
            src.advance(active)
            self.t += active.long()
            self._cache = None
        done = self.t >= cfg.episode_slots
        self.r_low_prev = reward / torch.clamp(slots, min=1)
        self.decisions += 1
        self.r_high_acc += reward
        self.high_slots += slots
        high_done = (self.decisions >= cfg.high_level_period) | done
        high_reward = torch.where(high_done, self.r_high_acc, torch.zeros_like(reward))
        self.r_high_prev = torch.where(
            high_done, self.r_high_acc / torch.clamp(self.high_slots, min=1), self.r_high_prev
        )
        self.r_high_acc = torch.where(high_done, torch.zeros_like(reward), self.r_high_acc)
        self.high_slots = torch.where(high_done, torch.zeros_like(self.high_slots), self.high_slots)
        self.decisions = torch.where(high_done, torch.zeros_like(self.decisions), self.decisions)
        info = {"slots": slots, "k": self.k.clone(), "high_done": high_done, "high_reward": high_reward, **sums}
        return reward, done, info
