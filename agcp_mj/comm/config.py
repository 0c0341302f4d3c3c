"""Radio settings: Table I's ranges and the parameters of the channel models."""

from __future__ import annotations

from dataclasses import dataclass, field

from agcp_mj.agents import PerAgent, per_agent
from agcp_mj.checks import check, check_min, check_range


@dataclass(frozen=True, kw_only=True)
class RadioCfg:
    """Radio parameters of the paper's Table I (ranges sampled per episode) and of the channel models.

    Model parameters and their sources (see docs/models.md):
    - UAV-CAV: Al-Hourani LoS probability (Eq. 7) with the urban (a, b) = (9.61, 0.16) of Al-Hourani,
      Kandeepan and Lardner, "Optimal LAP altitude for maximum coverage", IEEE WCL 3(6), 2014 (theta in
      degrees); log-distance path loss (Eqs. 8-9) with exponents and shadowing from 3GPP TR 36.777 Table B-2
      (UMa-AV at about 50 m: LoS 22 log10 d, sigma 4.64 exp(-0.0066 h) = 3.4 dB; NLoS about 33 log10 d,
      sigma 6 dB).
    - RSU-CAV: 3GPP TR 38.901 UMi street canyon (Eqs. 10-12), shadowing 4 dB (LoS) and 7.82 dB (NLoS).
    - CAV-CAV: 3GPP TR 37.885 (Eqs. 13-15): LoS exponent 2.0 (highway LoS, sigma 3 dB), NLoS exponent 3.0
      (urban NLoS, sigma 4 dB), vehicle blockage for NLoSv 9 dB mean with 4.5 dB sigma (blocker taller than
      both antennas).
    """

    carrier_ghz: float = 5.9
    """Carrier frequency (Table I: 5.9 GHz V2X band)."""
    noise_density_w_per_hz: float = 1e-20
    """Noise power spectral density N0 (Table I)."""
    interference_w: float = 0.0
    """Interference power I of Eq. 6."""
    antenna_gain_dbi: float = 0.0
    """Transmit and receive antenna gains G_t, G_r."""
    misc_loss_db: float = 0.0
    """Miscellaneous losses L_misc of Eq. 5."""
    p_tx_dbm: PerAgent[tuple[float, float]] = field(default_factory=lambda: per_agent("p_tx_dbm"))
    """Transmit power range of each agent type (Table I: CAV 18-23, RSU 28-33, UAV 23-28 dBm)."""
    bandwidth_mhz: PerAgent[tuple[float, float]] = field(default_factory=lambda: per_agent("bandwidth_mhz"))
    """Range of the bandwidth pool shared by the transmitting agents of each type (Table I: CAV 40-100, RSU
    80-160, UAV 40-80 MHz)."""
    uav_los_a: float = 9.61
    """Al-Hourani urban a."""
    uav_los_b: float = 0.16
    """Al-Hourani urban b (1/degree)."""
    uav_exponent_los: float = 2.2
    """UAV-CAV LoS path-loss exponent n_L."""
    uav_exponent_nlos: float = 3.3
    """UAV-CAV NLoS path-loss exponent n_N."""
    uav_sigma_los_db: float = 3.4
    """UAV-CAV LoS shadowing sigma."""
    uav_sigma_nlos_db: float = 6.0
    """UAV-CAV NLoS shadowing sigma."""
    rsu_sigma_los_db: float = 4.0
    """RSU-CAV LoS shadowing sigma (TR 38.901 UMi)."""
    rsu_sigma_nlos_db: float = 7.82
    """RSU-CAV NLoS shadowing sigma (TR 38.901 UMi)."""
    cav_exponent_los: float = 2.0
    """CAV-CAV LoS path-loss exponent beta_L."""
    cav_exponent_nlos: float = 3.0
    """CAV-CAV NLoS path-loss exponent beta_N."""
    cav_sigma_los_db: float = 3.0
    """CAV-CAV LoS (and NLoSv) shadowing sigma."""
    cav_sigma_nlos_db: float = 4.0
    """CAV-CAV NLoS shadowing sigma."""
    cav_blockage_db: float = 9.0
    """Extra vehicle-blockage loss L_blk of NLoSv."""
    cav_blockage_sigma_db: float = 4.5
    """Shadowing sigma of the blockage loss (adds to the LoS sigma in quadrature)."""
    cav_antenna_height_m: float = 1.5
    """Antenna height of CAVs, h_CAV of Eq. 12."""
    comm_range_m: float = 300.0
    """A candidate farther than this from the ego is out of communication range."""

    def __post_init__(self) -> None:
        check(self.carrier_ghz > 0, self, "carrier_ghz", f"must be > 0, got {self.carrier_ghz}")
        check(
            self.noise_density_w_per_hz > 0,
            self,
            "noise_density_w_per_hz",
            f"must be > 0, got {self.noise_density_w_per_hz}",
        )
        check(self.interference_w >= 0, self, "interference_w", f"must be >= 0, got {self.interference_w}")
        for t, low_high in self.p_tx_dbm.items():
            check_range(self, f"p_tx_dbm.{t}", low_bound=-100.0, value=low_high)
        for t, low_high in self.bandwidth_mhz.items():
            check_range(self, f"bandwidth_mhz.{t}", strict=True, value=low_high)
        check_min(
            self,
            (
                "uav_los_a",
                "uav_los_b",
                "uav_exponent_los",
                "uav_exponent_nlos",
                "cav_exponent_los",
                "cav_exponent_nlos",
                "comm_range_m",
            ),
            0,
            strict=True,
        )
        check_min(
            self,
            (
                "uav_sigma_los_db",
                "uav_sigma_nlos_db",
                "rsu_sigma_los_db",
                "rsu_sigma_nlos_db",
                "cav_sigma_los_db",
                "cav_sigma_nlos_db",
                "cav_blockage_db",
                "cav_blockage_sigma_db",
            ),
            0,
        )
