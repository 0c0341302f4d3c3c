"""The Tchebycheff reward of the paper (Sec. II-D-2 and III-A-1-c), batched over envs.

Normalisation bounds (documented in docs/env.md):
- AP_max, AP_min: per slot, the largest and smallest AP over the subsets of available candidates
  (``EnvCfg.ap_bounds``); when they coincide (e.g. nothing to detect) d_AP is 0: no choice is worse than
  another.
- L_min: the ego-alone latency of the slot (its own preprocessing and detection head, no switch);
  L_max: ``EnvCfg.l_max_s`` (C8). d_L is clipped to [0, 1].
"""

from __future__ import annotations

import torch


def ap_distance(ap: torch.Tensor, ap_max: torch.Tensor, ap_min: torch.Tensor) -> torch.Tensor:
    """d_AP = (AP_max - AP) / (AP_max - AP_min) (Sec. II-D-2), 0 where AP_max == AP_min, clipped to [0, 1]."""
    span = ap_max - ap_min
    d = torch.where(span > 1e-12, (ap_max - ap) / torch.clamp(span, min=1e-12), torch.zeros_like(ap))
    return torch.clamp(d, 0.0, 1.0)


def latency_distance(latency_s: torch.Tensor, l_min_s: torch.Tensor, l_max_s: float) -> torch.Tensor:
    """d_L = (L_total - L_min) / (L_max - L_min) (Sec. II-D-2), clipped to [0, 1]."""
    span = torch.clamp(l_max_s - l_min_s, min=1e-12)
    return torch.clamp((latency_s - l_min_s) / span, 0.0, 1.0)


def tchebycheff_distance(d_ap: torch.Tensor, d_l: torch.Tensor, lambda_ap: float, lambda_l: float) -> torch.Tensor:
    """max(lambda_AP d_AP, lambda_L d_L): the per-slot term of the objective (Eq. 17)."""
    return torch.maximum(lambda_ap * d_ap, lambda_l * d_l)


def slot_reward(d_ap: torch.Tensor, d_l: torch.Tensor, lambda_ap: float, lambda_l: float) -> torch.Tensor:
    """r = -max(lambda_AP d_AP, lambda_L d_L) (Sec. III-A-1-c, with the weights of Eq. 17)."""
    return -tchebycheff_distance(d_ap, d_l, lambda_ap, lambda_l)
