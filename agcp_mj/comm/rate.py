"""Expected rate of every candidate link to the ego: channel states and losses by link type, Eq. 5 received
power, fair-share bandwidth, Eq. 6 SINR and rate. Shapes [envs, candidates] throughout."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from agcp_mj.agents import AGENT_TYPES, TYPE_RSU, TYPE_UAV
from agcp_mj.comm import links
from agcp_mj.comm.channel import expected_rate_bps, mean_attenuation, received_from_attenuation, sinr
from agcp_mj.comm.config import RadioCfg


@dataclass(frozen=True)
class LinkStates:
    """Channel states of each link [envs, C, 3] and the shadowing of each state."""

    prob: torch.Tensor
    """State probabilities: UAV and RSU links (LoS, NLoS, -); CAV links one-hot over (LoS, NLoSv, NLoS)."""
    path_loss_db: torch.Tensor
    sigma_db: torch.Tensor


def _states_of_type(
    cfg: RadioCfg, kind: int, tx_pos: torch.Tensor, rx_pos: torch.Tensor, cav_state: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(state probabilities, path losses, shadowing) [E, K, 3] of K links of one type."""
    delta = tx_pos - rx_pos[:, None, :]
    d3 = torch.linalg.norm(delta, dim=-1)
    zero = torch.zeros_like(d3)
    f = cfg.carrier_ghz

    def sigmas(*values: float) -> torch.Tensor:
        return torch.tensor(values, dtype=d3.dtype, device=d3.device).expand(*d3.shape, 3)

    if kind == TYPE_UAV:  # Eqs. 7-9
        d2 = torch.linalg.norm(delta[..., :2], dim=-1)
        theta = links.elevation_angle_deg(tx_pos[..., 2], rx_pos[:, None, 2], d2)
        p = links.uav_los_probability(theta, cfg.uav_los_a, cfg.uav_los_b)
        loss = [
            links.uav_path_loss_db(d3, f, cfg.uav_exponent_los),
            links.uav_path_loss_db(d3, f, cfg.uav_exponent_nlos),
        ]
        return (
            torch.stack([p, 1 - p, zero], -1),
            torch.stack([*loss, zero], -1),
            sigmas(cfg.uav_sigma_los_db, cfg.uav_sigma_nlos_db, 0.0),
        )
    if kind == TYPE_RSU:  # Eqs. 10-12
        p = links.rsu_los_probability(torch.linalg.norm(delta[..., :2], dim=-1))
        loss = [links.rsu_los_loss_db(d3, f), links.rsu_nlos_loss_db(d3, f, cfg.cav_antenna_height_m)]
        return (
            torch.stack([p, 1 - p, zero], -1),
            torch.stack([*loss, zero], -1),
            sigmas(cfg.rsu_sigma_los_db, cfg.rsu_sigma_nlos_db, 0.0),
        )
    # CAV-CAV (Eqs. 13-15), state from geometry
    blk_sigma = (cfg.cav_sigma_los_db**2 + cfg.cav_blockage_sigma_db**2) ** 0.5
    loss = [
        links.cav_los_loss_db(d3, f, cfg.cav_exponent_los),
        links.cav_nlosv_loss_db(d3, f, cfg.cav_exponent_los, cfg.cav_blockage_db),
        links.cav_nlos_loss_db(d3, f, cfg.cav_exponent_nlos),
    ]
    prob = torch.nn.functional.one_hot(cav_state.long(), 3).to(d3.dtype)
    return prob, torch.stack(loss, -1), sigmas(cfg.cav_sigma_los_db, blk_sigma, cfg.cav_sigma_nlos_db)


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
    link_type = torch.as_tensor(link_type, device=tx_pos.device)
    if link_type.ndim == 1:  # one layout for every env: each model on its own columns only
        blocks, order = [], []
        for kind in range(len(AGENT_TYPES)):
            cols = torch.nonzero(link_type == kind).flatten()
            if len(cols):
                blocks.append(_states_of_type(cfg, kind, tx_pos[:, cols], rx_pos, cav_state[:, cols]))
                order.append(cols)
        inverse = torch.argsort(torch.cat(order))
        return LinkStates(*(torch.cat([b[i] for b in blocks], dim=1)[:, inverse] for i in range(3)))
    out = [torch.zeros(*tx_pos.shape[:2], 3, dtype=tx_pos.dtype, device=tx_pos.device) for _ in range(3)]
    for kind in range(len(AGENT_TYPES)):
        pick = (link_type == kind)[..., None]
        for buf, value in zip(out, _states_of_type(cfg, kind, tx_pos, rx_pos, cav_state), strict=True):
            buf += value * pick
    return LinkStates(*out)


def link_attenuation(states: LinkStates) -> torch.Tensor:
    """sum_s p_s zeta_s [E, C]: the state-averaged linear attenuation of each link (Eq. 5 without powers and
    gains); it depends on the geometry only."""
    return mean_attenuation(states.prob, states.path_loss_db, states.sigma_db)


def received_power_w(cfg: RadioCfg, attenuation: torch.Tensor, p_tx_dbm: torch.Tensor) -> torch.Tensor:
    """Eq. 5 received power [E, C] from ``link_attenuation`` and the transmit powers."""
    return received_from_attenuation(
        p_tx_dbm, attenuation, cfg.antenna_gain_dbi, cfg.antenna_gain_dbi, cfg.misc_loss_db
    )


def link_received_power_w(cfg: RadioCfg, states: LinkStates, p_tx_dbm: torch.Tensor) -> torch.Tensor:
    """Eq. 5 expected received power [E, C] of each link (it does not depend on the bandwidth)."""
    return received_power_w(cfg, link_attenuation(states), p_tx_dbm)


def rate_at_bandwidth(
    cfg: RadioCfg, received_w: torch.Tensor, bandwidth_hz: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(SINR, expected rate) [E, C] of links of received power ``received_w`` at their bandwidth (Eq. 6)."""
    s = sinr(received_w, bandwidth_hz, cfg.noise_density_w_per_hz, cfg.interference_w)
    return s, expected_rate_bps(bandwidth_hz, s)


def link_rate_bps(
    cfg: RadioCfg, states: LinkStates, p_tx_dbm: torch.Tensor, bandwidth_hz: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(SINR, expected rate) [E, C] of each link for its transmit power and allocated bandwidth."""
    return rate_at_bandwidth(cfg, link_received_power_w(cfg, states, p_tx_dbm), bandwidth_hz)
