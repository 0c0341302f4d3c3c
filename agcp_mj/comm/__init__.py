"""Radio models of the paper (Sec. II-C-2): link states, path losses, Eq. 5 received power, fair-share
bandwidth, Eq. 6 SINR and rate, payload bits, and CAV-CAV visibility from the scene geometry."""

from agcp_mj.agents import TYPE_CAV, TYPE_RSU, TYPE_UAV
from agcp_mj.comm.channel import (
    comm_latency_s,
    dbm_to_w,
    expected_rate_bps,
    expected_received_power_w,
    fair_share_bandwidth_hz,
    free_space_loss_db,
    shadowed_attenuation,
    sinr,
)
from agcp_mj.comm.params import EpisodeParams, sample_episode_params
from agcp_mj.comm.payload import mask_payload_bits, payload_bits
from agcp_mj.comm.rate import LinkStates, link_rate_bps, link_states

__all__ = [
    "TYPE_CAV",
    "TYPE_RSU",
    "TYPE_UAV",
    "EpisodeParams",
    "LinkStates",
    "comm_latency_s",
    "dbm_to_w",
    "expected_rate_bps",
    "expected_received_power_w",
    "fair_share_bandwidth_hz",
    "free_space_loss_db",
    "link_rate_bps",
    "link_states",
    "mask_payload_bits",
    "payload_bits",
    "sample_episode_params",
    "shadowed_attenuation",
    "sinr",
]
