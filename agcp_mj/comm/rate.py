"""Expected rate of every candidate link to the ego: channel states and losses by link type, Eq. 5 received
power, fair-share bandwidth, Eq. 6 SINR and rate. Shapes [envs, candidates] throughout."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from agcp_mj.comm import links
from agcp_mj.comm.channel import expected_rate_bps, expected_received_power_w, sinr
from agcp_mj.config import RadioCfg

TYPE_CAV, TYPE_RSU, TYPE_UAV = 0, 1, 2
"""Candidate types, in the order of the paper's one-hot o_i = (CAV, RSU, UAV)."""
TYPE_NAMES = ("cav", "rsu", "uav")


@dataclass(frozen=True)
class LinkStates:
    """Channel states of each link [envs, C, 3] and the shadowing of each state."""

    prob: torch.Tensor
    """State probabilities: UAV and RSU links (LoS, NLoS, -); CAV links one-hot over (LoS, NLoSv, NLoS)."""
    path_loss_db: torch.Tensor
    sigma_db: torch.Tensor


def link_states(
    cfg: RadioCfg, link_type: torch.Tensor, tx_pos: torch.Tensor, rx_pos: torch.Tensor, cav_state: torch.Tensor
) -> LinkStates:
    """States, losses and shadowing of links from transmitters at ``tx_pos`` [E, C, 3] to the ego at
    ``rx_pos`` [E, 3] (antenna positions, world frame).

    Args:
        link_type: TYPE_* of each candidate [C] or [E, C].
        cav_state: CAV-CAV visibility (links.CAV_LOS / CAV_NLOSV / CAV_NLOS) [E, C], from the scene geometry
            (``agcp_mj.comm.visibility``); ignored for other types.
    """
    delta = tx_pos - rx_pos[:, None, :]
    d3 = torch.linalg.norm(delta, dim=-1)
    d2 = torch.linalg.norm(delta[..., :2], dim=-1)
    link_type = torch.broadcast_to(torch.as_tensor(link_type, device=d3.device), d3.shape)
    zero = torch.zeros_like(d3)
    f = cfg.carrier_ghz
    # UAV-CAV (Eqs. 7-9)
    theta = links.elevation_angle_deg(tx_pos[..., 2], rx_pos[:, None, 2], d2)
    p_uav = links.uav_los_probability(theta, cfg.uav_los_a, cfg.uav_los_b)
    uav = (
        torch.stack([p_uav, 1 - p_uav, zero], -1),
        torch.stack(
            [
                links.uav_path_loss_db(d3, f, cfg.uav_exponent_los),
                links.uav_path_loss_db(d3, f, cfg.uav_exponent_nlos),
                zero,
            ],
            -1,
        ),
        torch.tensor([cfg.uav_sigma_los_db, cfg.uav_sigma_nlos_db, 0.0], dtype=d3.dtype, device=d3.device),
    )
    # RSU-CAV (Eqs. 10-12)
    p_rsu = links.rsu_los_probability(d2)
    rsu = (
        torch.stack([p_rsu, 1 - p_rsu, zero], -1),
        torch.stack([links.rsu_los_loss_db(d3, f), links.rsu_nlos_loss_db(d3, f, cfg.cav_antenna_height_m), zero], -1),
        torch.tensor([cfg.rsu_sigma_los_db, cfg.rsu_sigma_nlos_db, 0.0], dtype=d3.dtype, device=d3.device),
    )
    # CAV-CAV (Eqs. 13-15), state from geometry
    blk_sigma = (cfg.cav_sigma_los_db**2 + cfg.cav_blockage_sigma_db**2) ** 0.5
    cav = (
        torch.nn.functional.one_hot(cav_state.long(), 3).to(d3.dtype),
        torch.stack(
            [
                links.cav_los_loss_db(d3, f, cfg.cav_exponent_los),
                links.cav_nlosv_loss_db(d3, f, cfg.cav_exponent_los, cfg.cav_blockage_db),
                links.cav_nlos_loss_db(d3, f, cfg.cav_exponent_nlos),
            ],
            -1,
        ),
        torch.tensor([cfg.cav_sigma_los_db, blk_sigma, cfg.cav_sigma_nlos_db], dtype=d3.dtype, device=d3.device),
    )
    pick = [(link_type == t)[..., None] for t in (TYPE_CAV, TYPE_RSU, TYPE_UAV)]
    prob = sum(p * m for p, m in zip((cav[0], rsu[0], uav[0]), pick, strict=True))
    loss = sum(p * m for p, m in zip((cav[1], rsu[1], uav[1]), pick, strict=True))
    sigma = sum(s * m for s, m in zip((cav[2], rsu[2], uav[2]), pick, strict=True))
    return LinkStates(prob, loss, sigma)


def link_rate_bps(
    cfg: RadioCfg, states: LinkStates, p_tx_dbm: torch.Tensor, bandwidth_hz: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(SINR, expected rate) [E, C] of each link for its transmit power and allocated bandwidth."""
    received = expected_received_power_w(
        p_tx_dbm,
        states.prob,
        states.path_loss_db,
        states.sigma_db,
        cfg.antenna_gain_dbi,
        cfg.antenna_gain_dbi,
        cfg.misc_loss_db,
    )
    s = sinr(received, bandwidth_hz, cfg.noise_density_w_per_hz, cfg.interference_w)
    return s, expected_rate_bps(bandwidth_hz, s)
