"""Plots the expected rate vs distance of the three link types at Table I's mid values (docs/models.md).

python tools/plot_rates.py [--out docs/img/rate_vs_distance.png]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch
import tyro

from agcp_mj.comm import TYPE_CAV, TYPE_RSU, TYPE_UAV, link_rate_bps, link_states
from agcp_mj.comm.config import RadioCfg
from agcp_mj.comm.links import CAV_LOS, CAV_NLOS, CAV_NLOSV


@dataclass(frozen=True)
class PlotCfg:
    out: Path = Path("docs/img/rate_vs_distance.png")
    uav_altitude_m: float = 50.0
    rsu_height_m: float = 6.5


def mid(r: tuple[float, float]) -> float:
    return 0.5 * (r[0] + r[1])


def main(cfg: PlotCfg) -> None:
    radio = RadioCfg()
    d = torch.linspace(5.0, 400.0, 400, dtype=torch.float64)
    rx = torch.tensor([[0.0, 0.0, radio.cav_antenna_height_m]], dtype=torch.float64)
    curves = [  # (label, type, height, CAV state, power, bandwidth)
        (
            f"UAV-CAV (altitude {cfg.uav_altitude_m:.0f} m)",
            TYPE_UAV,
            cfg.uav_altitude_m,
            CAV_LOS,
            mid(radio.p_tx_dbm.uav),
            mid(radio.bandwidth_mhz.uav),
        ),
        (
            f"RSU-CAV (pole {cfg.rsu_height_m:.1f} m)",
            TYPE_RSU,
            cfg.rsu_height_m,
            CAV_LOS,
            mid(radio.p_tx_dbm.rsu),
            mid(radio.bandwidth_mhz.rsu),
        ),
        (
            "CAV-CAV LoS",
            TYPE_CAV,
            radio.cav_antenna_height_m,
            CAV_LOS,
            mid(radio.p_tx_dbm.cav),
            mid(radio.bandwidth_mhz.cav),
        ),
        (
            "CAV-CAV NLoSv",
            TYPE_CAV,
            radio.cav_antenna_height_m,
            CAV_NLOSV,
            mid(radio.p_tx_dbm.cav),
            mid(radio.bandwidth_mhz.cav),
        ),
        (
            "CAV-CAV NLoS",
            TYPE_CAV,
            radio.cav_antenna_height_m,
            CAV_NLOS,
            mid(radio.p_tx_dbm.cav),
            mid(radio.bandwidth_mhz.cav),
        ),
    ]
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=120)
    for label, kind, height, state, p_dbm, bw_mhz in curves:
        tx = torch.stack([d, torch.zeros_like(d), torch.full_like(d, height)], dim=-1)[None]
        states = link_states(radio, torch.full((len(d),), kind), tx, rx, torch.full((1, len(d)), state))
        _, rate = link_rate_bps(
            radio,
            states,
            torch.full((1, len(d)), p_dbm, dtype=torch.float64),
            torch.full((1, len(d)), bw_mhz * 1e6, dtype=torch.float64),
        )
        ax.plot(d.numpy(), rate[0].numpy() / 1e6, label=f"{label}: {p_dbm:.1f} dBm, {bw_mhz:.0f} MHz")
    ax.set_xlabel("horizontal distance to the ego (m)")
    ax.set_ylabel("expected rate R_exp (Mbit/s)")
    ax.set_title("Expected rate vs distance, Table I mid values, one sender per pool")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(cfg.out)
    print(f"wrote {cfg.out}")


if __name__ == "__main__":
    main(tyro.cli(PlotCfg))
