"""Link-budget equations shared by all link types (paper Sec. II-C-2, Eqs. 5-6).

Every function takes and returns torch tensors that broadcast, typically shaped [envs, candidates].
Powers in W unless the name says dBm; path losses in dB; bandwidth in Hz; rates in bit/s.
"""

from __future__ import annotations

import math

import torch

SPEED_OF_LIGHT_MPS = 299_792_458.0
_LN10_OVER_10 = math.log(10.0) / 10.0


def dbm_to_w(p_dbm: torch.Tensor) -> torch.Tensor:
    """Power in W of a power in dBm."""
    return 10.0 ** ((p_dbm - 30.0) / 10.0)


def free_space_loss_db(carrier_ghz: float, distance_m: float = 1.0) -> float:
    """Free-space path loss 20 log10(4 pi d f / c), the reference loss PL_0 at d_0 = 1 m of Eqs. 8, 13, 15."""
    return 20.0 * math.log10(4.0 * math.pi * distance_m * carrier_ghz * 1e9 / SPEED_OF_LIGHT_MPS)


def log_distance_loss_db(distance_m: torch.Tensor, pl0_db: float, exponent: float) -> torch.Tensor:
    """Log-distance path loss PL_0 + 10 n log10(d / d_0) with d_0 = 1 m (Eqs. 8, 9, 13, 15 without the
    shadowing term, which Eq. 5 averages over); distances below 1 m are clamped to 1 m."""
    return pl0_db + 10.0 * exponent * torch.log10(torch.clamp(distance_m, min=1.0))


def shadowed_attenuation(path_loss_db: torch.Tensor, sigma_db: torch.Tensor | float) -> torch.Tensor:
    """zeta_s = 10^(-PL_s / 10) exp((ln 10 / 10)^2 sigma_s^2 / 2): the mean linear attenuation of a state
    whose loss is PL_s plus zero-mean Gaussian shadowing of sigma_s dB (Sec. II-C-2, before Eq. 5)."""
    sigma = torch.as_tensor(sigma_db, dtype=path_loss_db.dtype, device=path_loss_db.device)
    return 10.0 ** (-path_loss_db / 10.0) * torch.exp(0.5 * (_LN10_OVER_10 * sigma) ** 2)


def expected_received_power_w(
    p_tx_dbm: torch.Tensor,
    state_prob: torch.Tensor,
    path_loss_db: torch.Tensor,
    sigma_db: torch.Tensor,
    gain_tx_dbi: float = 0.0,
    gain_rx_dbi: float = 0.0,
    misc_loss_db: float = 0.0,
) -> torch.Tensor:
    """Eq. 5: P_r = P_t G_t G_r 10^(-L_misc / 10) sum_s p_s zeta_s.

    Args:
        p_tx_dbm: transmit power [...].
        state_prob: probability of each channel state [..., n_states] (sums to 1 over the last axis).
        path_loss_db: path loss of each state [..., n_states].
        sigma_db: shadowing of each state [n_states] or [..., n_states].
    """
    attenuation = mean_attenuation(state_prob, path_loss_db, sigma_db)
    return received_from_attenuation(p_tx_dbm, attenuation, gain_tx_dbi, gain_rx_dbi, misc_loss_db)


def mean_attenuation(state_prob: torch.Tensor, path_loss_db: torch.Tensor, sigma_db: torch.Tensor) -> torch.Tensor:
    """sum_s p_s zeta_s of Eq. 5 [...]: the state-averaged linear attenuation (the geometry's part)."""
    return torch.sum(state_prob * shadowed_attenuation(path_loss_db, sigma_db), dim=-1)


def received_from_attenuation(
    p_tx_dbm: torch.Tensor,
    attenuation: torch.Tensor,
    gain_tx_dbi: float = 0.0,
    gain_rx_dbi: float = 0.0,
    misc_loss_db: float = 0.0,
) -> torch.Tensor:
    """Eq. 5 from its geometric part: P_t G_t G_r 10^(-L_misc / 10) * ``mean_attenuation``."""
    gains = 10.0 ** ((gain_tx_dbi + gain_rx_dbi - misc_loss_db) / 10.0)
    return dbm_to_w(p_tx_dbm) * gains * attenuation


def sinr(
    received_w: torch.Tensor, bandwidth_hz: torch.Tensor, noise_density_w_per_hz: float, interference_w: float = 0.0
) -> torch.Tensor:
    """Eq. 6 (left): SINR = P_r / (N_0 B + I)."""
    return received_w / (noise_density_w_per_hz * bandwidth_hz + interference_w)


def expected_rate_bps(bandwidth_hz: torch.Tensor, sinr_linear: torch.Tensor) -> torch.Tensor:
    """Eq. 6 (right): R_exp = B log2(1 + SINR)."""
    return bandwidth_hz * torch.log2(1.0 + sinr_linear)


def comm_latency_s(payload_bits: torch.Tensor, rate_bps: torch.Tensor) -> torch.Tensor:
    """Communication latency S / R_exp (Sec. II-C-2, after Eq. 6); infinite where the rate is zero."""
    return torch.where(rate_bps > 0, payload_bits / torch.clamp(rate_bps, min=1e-30), torch.inf)


def fair_share_bandwidth_hz(
    pool_hz: torch.Tensor, transmitting: torch.Tensor, link_type: torch.Tensor, num_types: int = 3
) -> torch.Tensor:
    """B_k->ego = B_total,type(k) / N_tx,type(k) (Sec. II-C-2): each type's pool shared fairly among that
    type's transmitting partners.

    Args:
        pool_hz: bandwidth pool of each type [envs, num_types].
        transmitting: which candidates transmit [envs, C] (bool).
        link_type: type index of each candidate [C] or [envs, C].

    Returns:
        Bandwidth of each candidate [envs, C]; a non-transmitting candidate gets what it would get if it
        joined (pool / (N_tx + 1)), so that rates can be compared before a decision.
    """
    link_type = torch.as_tensor(link_type, device=transmitting.device).long()
    tx = transmitting.to(pool_hz.dtype)
    if link_type.ndim == 1:  # one layout for every env: count per type with a [C, T] one-hot
        n_tx = tx @ torch.nn.functional.one_hot(link_type, num_types).to(pool_hz.dtype)  # [envs, T]
        n_own = n_tx[:, link_type] + (1.0 - tx)
        return pool_hz[:, link_type] / torch.clamp(n_own, min=1.0)
    link_type = torch.broadcast_to(link_type, transmitting.shape)
    onehot = torch.nn.functional.one_hot(link_type, num_types).to(pool_hz.dtype)  # [envs, C, T]
    n_tx = torch.einsum("ect,ec->et", onehot, tx)  # [envs, T]
    n_own = torch.gather(n_tx, 1, link_type) + (1.0 - tx)
    return torch.gather(pool_hz, 1, link_type) / torch.clamp(n_own, min=1.0)
