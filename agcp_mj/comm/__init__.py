"""Radio models of the paper (Sec. II-C-2): link states, path losses, Eq. 5 received power, fair-share
bandwidth, Eq. 6 SINR and rate, payload bits, and CAV-CAV visibility from the scene geometry."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.agents": (
            "TYPE_CAV",
            "TYPE_RSU",
            "TYPE_UAV",
        ),
        "agcp_mj.comm.channel": (
            "comm_latency_s",
            "dbm_to_w",
            "expected_rate_bps",
            "expected_received_power_w",
            "fair_share_bandwidth_hz",
            "free_space_loss_db",
            "shadowed_attenuation",
            "sinr",
        ),
        "agcp_mj.comm.params": (
            "EpisodeParams",
            "sample_episode_params",
        ),
        "agcp_mj.comm.payload": (
            "mask_payload_bits",
            "payload_bits",
        ),
        "agcp_mj.comm.rate": (
            "LinkStates",
            "link_rate_bps",
            "link_states",
        ),
    },
)
