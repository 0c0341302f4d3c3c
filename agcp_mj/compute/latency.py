"""Computation latency and the end-to-end latency synthesis (paper Sec. II-C-1 and II-C-3, Eq. 16).

Tensors broadcast, typically [envs, candidates]; FLOPs as counts, capabilities in TFLOPS, times in s.
"""

from __future__ import annotations

import torch


def comp_latency_s(flops: torch.Tensor, tflops: torch.Tensor) -> torch.Tensor:
    """L^comp = Phi / C_c (Sec. II-C-1)."""
    return flops / (tflops * 1e12)


def sender_flops(preproc_full: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Send-only role: Phi_k^send = Phi_k^preproc_full + Phi^mask (Sec. II-C-1)."""
    return preproc_full + mask


def ego_flops(preproc_light: torch.Tensor, fusion_table: torch.Tensor, num_partners: torch.Tensor) -> torch.Tensor:
    """Receive-only and no-cooperation roles: Phi_ego = Phi^preproc_light + Phi_fusion(|C_AP| + 1)
    (Sec. II-C-1; with no partner, Phi_fusion(1) is the detection head on the ego's own features).

    ``fusion_table[k - 1]`` = Phi_fusion(k); ``num_partners`` [envs] integer."""
    return preproc_light + fusion_table[num_partners.long()]


def sender_task_latency_s(comp_send_s: torch.Tensor, comm_s: torch.Tensor) -> torch.Tensor:
    """L_k,task = L_k,send^comp + L_k->ego^comm (Sec. II-C-3)."""
    return comp_send_s + comm_s


def data_ready_latency_s(ego_preproc_s: torch.Tensor, task_s: torch.Tensor, selected: torch.Tensor) -> torch.Tensor:
    """Eq. 16: max(L_ego,preproc^comp, max over selected partners of L_k,task); [envs] from task_s and
    selected [envs, C] (bool)."""
    partners = torch.where(selected, task_s, torch.zeros_like(task_s)).amax(dim=-1) if task_s.shape[-1] else 0
    return torch.maximum(ego_preproc_s, torch.as_tensor(partners, dtype=ego_preproc_s.dtype))


def switching_latency_s(selected: torch.Tensor, previous: torch.Tensor, switch_s: float) -> torch.Tensor:
    """L_switch = L_switch^const * I(C_AP(n) != C_AP(n-1)) (Sec. II-C-3); [envs]."""
    changed = torch.any(selected != previous, dim=-1)
    return changed.to(torch.float64) * switch_s


def total_latency_s(switch_s: torch.Tensor, data_ready_s: torch.Tensor, ego_postproc_s: torch.Tensor) -> torch.Tensor:
    """L_total = L_switch + L_data_ready + L_ego,postproc^comp (Sec. II-C-3)."""
    return switch_s + data_ready_s + ego_postproc_s
