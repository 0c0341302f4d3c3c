"""One slot of the decision problem, batched over envs [E, C]: availability (C3, C5-C7), the cooperation set,
latency (Sec. II-C) with the deadline C8, and the partner set whose messages are fused.

Shared by live and trace mode: both hand ``SlotInputs`` to ``availability`` and ``apply_selection``.

Order of the checks (docs/env.md):
1. A_n(k) = in communication range AND C6 (peak confidence >= Conf_min) AND C7 (the type's pool can give
   B_min to one partner) AND C5 (SINR >= SINR_min at the fair-share bandwidth the candidate would get with
   the previous slot's cooperation set). Selected but unavailable candidates are dropped (``drop_unavailable``).
2. C7 for the set: at most floor(B_total,type / B_min) partners of a type; the excess, lowest expected
   rate first, is dropped (``drop_bandwidth``).
3. C5 again at the bandwidth the final set really shares (``drop_sinr``). What remains is the cooperation
   set C_AP(n); a change of it from the previous slot costs L_switch.
4. Latency: L_task,k = Phi_send,k / F_k + S_k / R_k; L_data_ready = max(L_ego,preproc, max_k L_task,k)
   (Eq. 16); L_total = L_switch + L_data_ready + L_ego,postproc with L_ego,postproc = Phi_fusion(n + 1) / F_ego
   for the n fused partners.
5. C8: a partner whose message would make L_total exceed L_max is late: the ego waits until L_max, fuses
   the others (``drop_late``) and the slot's latency is L_max.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import torch

from agcp_mj.agents import AGENT_NAMES, TYPE_CAV
from agcp_mj.comm import fair_share_bandwidth_hz, link_states
from agcp_mj.comm.channel import comm_latency_s
from agcp_mj.comm.links import CAV_LOS, CAV_NLOS, CAV_NLOSV
from agcp_mj.comm.rate import link_attenuation, rate_at_bandwidth, received_power_w
from agcp_mj.compute import comp_latency_s, data_ready_latency_s, switching_latency_s, total_latency_s
from agcp_mj.env.config import EnvCfg
from agcp_mj.perception.subsets import all_subsets, subset_codes


@dataclass
class SlotInputs:
    """What a slot source provides for E envs with C candidates (A = C + 1 agents, agent 0 the ego)."""

    link_type: torch.Tensor  # [C] TYPE_* of the candidates
    pos: torch.Tensor  # [E, A, 3] antenna positions, world frame, m
    state_prob: torch.Tensor  # [E, C, 3] P(LoS), P(NLoS), P(NLoSv) of each link (``link_geometry``)
    attenuation: torch.Tensor  # [E, C] sum_s p_s zeta_s of Eq. 5 (``link_geometry``)
    conf_peak: torch.Tensor  # [E, C]
    payload_bits: torch.Tensor  # [E, C] at the env's tau
    p_tx_dbm: torch.Tensor  # [E, C]
    pool_hz: torch.Tensor  # [E, 3]
    tflops: torch.Tensor  # [E, C]
    ego_tflops: torch.Tensor  # [E]
    flops_light: torch.Tensor  # [E]
    flops_send: torch.Tensor  # [E, C] the candidates'
    fusion_flops: torch.Tensor  # [E, A] Phi_fusion(k), k = 1..A


@dataclass
class Availability:
    available: torch.Tensor  # [E, C] bool, A_n(k)
    received_w: torch.Tensor  # [E, C] Eq. 5 expected received power (independent of the bandwidth)


@dataclass
class SlotOutcome:
    configured: torch.Tensor  # [E, C] bool: the cooperation set C_AP(n)
    fused: torch.Tensor  # [E, C] bool: the partners whose messages are fused (C_AP minus the late)
    drop_unavailable: torch.Tensor  # [E, C] bool
    drop_bandwidth: torch.Tensor
    drop_sinr: torch.Tensor
    drop_late: torch.Tensor
    rate_bps: torch.Tensor  # [E, C] of the configured partners (0 elsewhere)
    latency_s: torch.Tensor  # [E] L_total
    latency_min_s: torch.Tensor  # [E] the ego alone, no switch
    switch_s: torch.Tensor  # [E]
    data_ready_s: torch.Tensor  # [E]
    postproc_s: torch.Tensor  # [E]
    comm_s: torch.Tensor  # [E] the slowest fused partner's communication latency (0 without partners)
    c8_violated: torch.Tensor  # [E] bool: even the ego alone misses L_max


def state_probabilities(states, link_type: torch.Tensor) -> torch.Tensor:
    """(P(LoS), P(NLoS), P(NLoSv)) [E, C, 3] of the links, the order of the resource metrics M."""
    prob = states.prob  # UAV/RSU: (LoS, NLoS, 0); CAV: one-hot over (LoS, NLoSv, NLoS)
    cav = torch.stack([prob[..., CAV_LOS], prob[..., CAV_NLOS], prob[..., CAV_NLOSV]], dim=-1)
    return torch.where((link_type == TYPE_CAV)[None, :, None], cav, prob)


def _sinr_db(cfg: EnvCfg, received_w: torch.Tensor, inp: SlotInputs, transmitting: torch.Tensor):
    """(SINR in dB, expected rate) [E, C] at the fair-share bandwidth of ``transmitting`` (Eq. 6)."""
    bandwidth = fair_share_bandwidth_hz(inp.pool_hz, transmitting, inp.link_type)
    s, rate = rate_at_bandwidth(cfg.radio, received_w, bandwidth)
    return 10.0 * torch.log10(torch.clamp(s, min=1e-30)), rate


def link_geometry(
    cfg: EnvCfg, link_type: torch.Tensor, pos: torch.Tensor, cav_state: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(state probabilities [E, C, 3] in the order of M, mean attenuation [E, C]) of the links from the
    candidates to the ego (agent 0 of ``pos`` [E, A, 3]): everything of Eqs. 5 and 7-15 that depends on the
    geometry only. Trace replays compute it once per recorded slot, live mode every slot."""
    states = link_states(cfg.radio, link_type, pos[:, 1:], pos[:, 0], cav_state)
    return state_probabilities(states, link_type), link_attenuation(states)


def availability(cfg: EnvCfg, inp: SlotInputs, previous: torch.Tensor) -> Availability:
    """A_n(k) of every candidate, given the previous slot's cooperation set ``previous`` [E, C]."""
    in_range = torch.linalg.norm(inp.pos[:, 1:] - inp.pos[:, :1], dim=-1) <= cfg.radio.comm_range_m
    received = received_power_w(cfg.radio, inp.attenuation, inp.p_tx_dbm)
    sinr_db, _ = _sinr_db(cfg, received, inp, previous)
    pool = inp.pool_hz[:, inp.link_type]  # [E, C]
    ok = in_range & (inp.conf_peak >= cfg.conf_min) & (pool >= cfg.b_min_mhz * 1e6) & (sinr_db >= cfg.sinr_min_db)
    if set(cfg.partners) != set(AGENT_NAMES):
        ok = ok & _allowed_types(cfg.partners, str(ok.device))[inp.link_type]
    return Availability(ok, received)


@functools.lru_cache(maxsize=16)
def _allowed_types(partners: tuple[str, ...], device: str) -> torch.Tensor:
    """[number of types] bool: which candidate types ``EnvCfg.partners`` admits."""
    return torch.tensor([name in partners for name in AGENT_NAMES], device=device)


def c7_limits(cfg: EnvCfg, inp: SlotInputs) -> torch.Tensor | None:
    """[E, types] floor(B_total,type / B_min): how many partners of each type C7 admits (None: B_min = 0,
    no limit)."""
    if cfg.b_min_mhz <= 0:
        return None
    return torch.floor(inp.pool_hz / (cfg.b_min_mhz * 1e6)).long()


def _bandwidth_limit(cfg: EnvCfg, inp: SlotInputs, chosen: torch.Tensor, rate: torch.Tensor) -> torch.Tensor:
    """C7 for the set: per type keep the floor(pool / B_min) chosen candidates of highest rate."""
    per_type = c7_limits(cfg, inp)
    if per_type is None:
        return chosen
    limit = per_type[:, inp.link_type]  # [E, C]
    same = inp.link_type[:, None] == inp.link_type[None, :]  # [C, C]
    score = torch.where(chosen, rate, torch.full_like(rate, -1.0))
    idx = torch.arange(len(inp.link_type), device=rate.device)
    # rank of each candidate among the chosen of its type: how many beat it (higher rate, ties by index)
    better = (score[:, None, :] > score[:, :, None]) | (
        (score[:, None, :] == score[:, :, None]) & (idx[None, :] < idx[:, None])
    )
    rank = (better & same[None] & chosen[:, None, :]).sum(-1)
    return chosen & (rank < limit)


def apply_selection(
    cfg: EnvCfg, inp: SlotInputs, avail: Availability, selection: torch.Tensor, previous: torch.Tensor
) -> SlotOutcome:
    """The slot's cooperation set, latency and fused partners for the chosen ``selection`` [E, C] (bool),
    ``previous`` the previous slot's cooperation set."""
    chosen = selection & avail.available
    _, rate = _sinr_db(cfg, avail.received_w, inp, chosen)
    kept = _bandwidth_limit(cfg, inp, chosen, rate)
    sinr_db, rate = _sinr_db(cfg, avail.received_w, inp, kept)
    configured = kept & (sinr_db >= cfg.sinr_min_db)
    _, rate = _sinr_db(cfg, avail.received_w, inp, configured)
    rate = torch.where(configured, rate, torch.zeros_like(rate))

    comm = torch.where(configured, comm_latency_s(inp.payload_bits, rate), torch.zeros_like(rate))
    task = comp_latency_s(inp.flops_send, inp.tflops) + comm
    pre = comp_latency_s(inp.flops_light, inp.ego_tflops)
    switch = switching_latency_s(configured, previous, cfg.compute.switch_latency_s)
    n = configured.sum(-1)
    post_all = comp_latency_s(torch.gather(inp.fusion_flops, 1, n[:, None])[:, 0], inp.ego_tflops)
    late = configured & (switch[:, None] + torch.maximum(task, pre[:, None]) + post_all[:, None] > cfg.l_max_s)
    fused = configured & ~late
    n_fused = fused.sum(-1)
    post = comp_latency_s(torch.gather(inp.fusion_flops, 1, n_fused[:, None])[:, 0], inp.ego_tflops)
    ready = data_ready_latency_s(pre, task, fused)
    latency = total_latency_s(switch, ready, post)
    latency = torch.where(late.any(-1), torch.full_like(latency, cfg.l_max_s), latency)
    latency_min = pre + comp_latency_s(inp.fusion_flops[:, 0], inp.ego_tflops)
    slowest = torch.where(fused, comm, torch.zeros_like(comm)).amax(-1) if comm.shape[-1] else torch.zeros_like(pre)
    return SlotOutcome(
        configured=configured,
        fused=fused,
        drop_unavailable=selection & ~avail.available,
        drop_bandwidth=chosen & ~kept,
        drop_sinr=kept & ~configured,
        drop_late=late,
        rate_bps=rate,
        latency_s=latency,
        latency_min_s=latency_min,
        switch_s=switch,
        data_ready_s=ready,
        postproc_s=post,
        comm_s=slowest,
        c8_violated=latency_min + switch > cfg.l_max_s,
    )


@functools.lru_cache(maxsize=16)
def _c7_table(link_type: tuple[int, ...], device: str) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(candidates of each type [types], strides [types], table [combinations, 2^C] bool) for C7 on subsets:
    row ``sum_t min(limit_t, n_t) * stride_t`` of the table marks the subsets holding at most ``limit_t``
    partners of each type t. A few dozen rows (prod_t (n_t + 1)), built once per candidate layout."""
    types = len(AGENT_NAMES)
    onehot = (torch.tensor(link_type, device=device)[:, None] == torch.arange(types, device=device)).long()
    totals = onehot.sum(0)  # [types]
    strides = torch.cumprod(torch.cat([totals.new_ones(1), totals[:-1] + 1]), 0)
    # counted in float32 (exact for these small integers): CUDA has no integer matmul
    counts = (all_subsets(len(link_type), device).float() @ onehot.float()).long()  # [S, types]
    grid = torch.cartesian_prod(*[torch.arange(int(n) + 1, device=device) for n in totals]).reshape(-1, types)
    order = (grid * strides).sum(-1).argsort()  # rows in the order of their index
    table = (counts[None] <= grid[order][:, None, :]).all(-1)
    return totals, strides, table


def allowed_subsets(available: torch.Tensor, link_type: tuple[int, ...], limit: torch.Tensor | None) -> torch.Tensor:
    """[E, 2^C] bool: the subsets a decision can end with: subsets of the available candidates ``available``
    [E, C] holding at most ``limit`` [E, types] partners of a type (C7; ``c7_limits``, None: any number).
    The ego alone (code 0) is always among them. ``link_type``: each candidate's type (a tuple: no device
    sync)."""
    codes = torch.arange(2 ** available.shape[-1], device=available.device)
    allowed = (codes[None, :] & ~subset_codes(available)[:, None]) == 0  # [E, S]
    if limit is not None:
        totals, strides, table = _c7_table(link_type, str(available.device))
        row = (torch.minimum(limit.to(totals), totals) * strides).sum(-1)  # [E]
        allowed &= table[row]
    return allowed


def subset_bounds(ap: torch.Tensor, allowed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(AP_max, AP_min) [E] over the subsets ``allowed`` [E, 2^C] (``allowed_subsets``), from the AP of every
    subset ``ap`` [E, 2^C]."""
    hi = torch.where(allowed, ap, torch.full_like(ap, -1.0)).amax(-1)
    lo = torch.where(allowed, ap, torch.full_like(ap, 2.0)).amin(-1)
    return hi, lo
