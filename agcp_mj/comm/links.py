"""Channel-state probabilities and path losses of the three link types (paper Eqs. 7-15).

Tensors broadcast, typically [envs, candidates]; distances in m, angles as noted, losses in dB.
"""

from __future__ import annotations

import math

import torch

from agcp_mj.comm.channel import free_space_loss_db, log_distance_loss_db

# ---------------------------------------------------------------- UAV-CAV


def elevation_angle_deg(h_uav_m: torch.Tensor, h_cav_m: torch.Tensor, horizontal_m: torch.Tensor) -> torch.Tensor:
    """theta = arctan((h_UAV - h_CAV) / d_h) in degrees (before Eq. 7)."""
    return torch.rad2deg(torch.atan2(h_uav_m - h_cav_m, horizontal_m))


def uav_los_probability(theta_deg: torch.Tensor, a: float, b: float) -> torch.Tensor:
    """Eq. 7, Al-Hourani: p_LoS = 1 / (1 + a exp(-b (theta - a))), theta in degrees."""
    return 1.0 / (1.0 + a * torch.exp(-b * (theta_deg - a)))


def uav_path_loss_db(distance_3d_m: torch.Tensor, carrier_ghz: float, exponent: float) -> torch.Tensor:
    """Eqs. 8 (LoS, n_L) and 9 (NLoS, n_N): PL_0 + 10 n log10(d / 1 m), PL_0 the free-space loss at 1 m."""
    return log_distance_loss_db(distance_3d_m, free_space_loss_db(carrier_ghz), exponent)


# ---------------------------------------------------------------- RSU-CAV


def rsu_los_probability(distance_2d_m: torch.Tensor) -> torch.Tensor:
    """Eq. 10, 3GPP UMi street canyon: 1 up to 18 m, else 18/d + exp(-d/36) (1 - 18/d)."""
    d = torch.clamp(distance_2d_m, min=1e-6)
    far = 18.0 / d + torch.exp(-d / 36.0) * (1.0 - 18.0 / d)
    return torch.where(distance_2d_m <= 18.0, torch.ones_like(d), far)


def rsu_los_loss_db(distance_3d_m: torch.Tensor, carrier_ghz: float) -> torch.Tensor:
    """Eq. 11: 32.4 + 21 log10(d_3D) + 20 log10(f_c / GHz)."""
    return 32.4 + 21.0 * torch.log10(torch.clamp(distance_3d_m, min=1.0)) + 20.0 * math.log10(carrier_ghz)


def rsu_nlos_loss_db(distance_3d_m: torch.Tensor, carrier_ghz: float, h_cav_m: float) -> torch.Tensor:
    """Eq. 12: 22.4 + 35.3 log10(d_3D) + 21.3 log10(f_c / GHz) - 0.3 (h_CAV - 1.5). As in TR 38.901, the
    NLoS loss is never below the LoS loss."""
    nlos = (
        22.4
        + 35.3 * torch.log10(torch.clamp(distance_3d_m, min=1.0))
        + 21.3 * math.log10(carrier_ghz)
        - 0.3 * (h_cav_m - 1.5)
    )
    return torch.maximum(nlos, rsu_los_loss_db(distance_3d_m, carrier_ghz))


# ---------------------------------------------------------------- CAV-CAV

CAV_LOS, CAV_NLOSV, CAV_NLOS = 0, 1, 2
"""CAV-CAV link states (TR 37.885): clear, blocked only by vehicles, blocked by static structure."""


def cav_los_loss_db(distance_m: torch.Tensor, carrier_ghz: float, exponent: float) -> torch.Tensor:
    """Eq. 13: PL_0 + 10 beta_L log10(d / 1 m)."""
    return log_distance_loss_db(distance_m, free_space_loss_db(carrier_ghz), exponent)


def cav_nlosv_loss_db(
    distance_m: torch.Tensor, carrier_ghz: float, exponent: float, blockage_db: float
) -> torch.Tensor:
    """Eq. 14: PL_LoS(d) + L_blk."""
    return cav_los_loss_db(distance_m, carrier_ghz, exponent) + blockage_db


def cav_nlos_loss_db(distance_m: torch.Tensor, carrier_ghz: float, exponent: float) -> torch.Tensor:
    """Eq. 15: PL_0 + 10 beta_N log10(d / 1 m)."""
    return log_distance_loss_db(distance_m, free_space_loss_db(carrier_ghz), exponent)
