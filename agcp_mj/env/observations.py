"""Observations of Sec. III-A: the low-level state (F, G, M) per candidate and the high-level summary.

Scales (so that every entry is O(1); the one-hot and flag entries are left as they are):
- F [C, D_f = 9]: type one-hot (CAV, RSU, UAV); position relative to the ego / 100 m (x, y, z); speed /
  30 m/s; yaw relative to the ego's / pi; roll / pi.
- G [C, D_g = 8]: ``agcp_mj.env.trace.CONF_FEATURES`` of the candidate's confidence map (already in [0, 1]);
  with ``EnvCfg.observe_novelty`` D_g = 12, followed by the candidate's ``NOVELTY_FEATURES``
  (``agcp_mj.perception.novelty``: counts / 10, scores).
- M [C, D_r = 7]: computing capability / 100 TFLOPS; P(LoS), P(NLoS), P(NLoSv); the bandwidth pool of its
  type / 200 MHz; the number of partners in the current cooperation set / C; the availability flag A_n.
- high [D_h = 27, 31 with the novelty]: the means over candidates of F, G and M (24; 28), k_prev / max K,
  R^l_prev and R^h_prev (the last low-level and high-level returns, each divided by the slots they cover:
  a mean reward in [-1, 0]).
"""

from __future__ import annotations

import math

import torch

from agcp_mj.agents import AGENT_TYPES

D_F, D_G, D_R, D_N = 9, 8, 7, 4
D_HIGH = D_F + D_G + D_R + 3


def dims(observe_novelty: bool) -> tuple[int, int]:
    """(D_g, D_h) of the state with or without the candidates' novelty summaries."""
    extra = D_N if observe_novelty else 0
    return D_G + extra, D_HIGH + extra


def candidate_g(low: torch.Tensor) -> torch.Tensor:
    """G [..., C, D_g] out of the low-level state F | G | M [..., C, D_f + D_g + D_r] (the env's ``low``)."""
    return low[..., D_F : low.shape[-1] - D_R]


def wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def spatial_features(
    link_type: torch.Tensor, pos: torch.Tensor, yaw_roll: torch.Tensor, speed: torch.Tensor
) -> torch.Tensor:
    """F [E, C, D_f] from the agents' positions [E, A, 3], (yaw, roll) [E, A, 2] and speeds [E, A]."""
    E, A = pos.shape[:2]
    types = len(AGENT_TYPES)
    onehot = torch.nn.functional.one_hot(link_type, types).to(torch.float32).expand(E, A - 1, types)
    rel = (pos[:, 1:] - pos[:, :1]).float() / 100.0
    yaw = wrap(yaw_roll[:, 1:, 0] - yaw_roll[:, :1, 0]) / math.pi
    roll = yaw_roll[:, 1:, 1] / math.pi
    return torch.cat([onehot, rel, speed[:, 1:, None] / 30.0, yaw[..., None], roll[..., None]], dim=-1)


def resource_features(
    tflops: torch.Tensor,
    state_prob: torch.Tensor,
    pool_hz: torch.Tensor,
    link_type: torch.Tensor,
    partners: torch.Tensor,
    available: torch.Tensor,
) -> torch.Tensor:
    """M [E, C, D_r] (see the module docstring); ``partners`` [E] is the size of the current set."""
    E, C = tflops.shape
    pool = pool_hz[:, link_type] / 200e6
    count = (partners.float() / max(C, 1))[:, None].expand(E, C)
    return torch.cat(
        [(tflops / 100.0)[..., None], state_prob, pool[..., None], count[..., None], available[..., None]], dim=-1
    ).float()


def high_level_features(
    low_f: torch.Tensor,
    low_g: torch.Tensor,
    low_m: torch.Tensor,
    k_prev: torch.Tensor,
    max_k: int,
    r_low_prev: torch.Tensor,
    r_high_prev: torch.Tensor,
) -> torch.Tensor:
    """s^h [E, D_high] = (mean F, mean G, mean M, k_prev, R^l_prev, R^h_prev) (Sec. III-A-2-a)."""
    means = [x.mean(dim=1) for x in (low_f, low_g, low_m)]
    hist = torch.stack([k_prev.float() / max_k, r_low_prev.float(), r_high_prev.float()], dim=-1)
    return torch.cat([*means, hist], dim=-1)
