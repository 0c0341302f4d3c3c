"""Per-episode radio and compute parameters sampled from the ranges of the paper's Table I."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from agcp_mj.agents import AGENT_NAMES
from agcp_mj.comm.config import RadioCfg
from agcp_mj.compute.config import ComputeCfg


@dataclass(frozen=True)
class EpisodeParams:
    """Parameters of E episodes with C candidates of types ``link_type`` [C]."""

    p_tx_dbm: torch.Tensor
    """Transmit power of each candidate [E, C]."""
    pool_hz: torch.Tensor
    """Bandwidth pool of each type [E, types] (in code order, ``agcp_mj.agents.AGENT_TYPES``)."""
    tflops: torch.Tensor
    """Computing capability of each candidate [E, C]."""
    ego_tflops: torch.Tensor
    """Computing capability of the ego (a CAV) [E]."""


def _uniform(rng: torch.Generator, low_high: tuple[float, float], shape: tuple[int, ...]) -> torch.Tensor:
    low, high = low_high
    return low + (high - low) * torch.rand(shape, generator=rng, dtype=torch.float64)


def sample_episode_params(
    radio: RadioCfg, compute: ComputeCfg, link_type: torch.Tensor, num_episodes: int, rng: torch.Generator
) -> EpisodeParams:
    """Uniform draws from Table I's ranges: per candidate its transmit power and computing capability (by its
    type), per type its bandwidth pool, and the ego's computing capability."""
    link_type = torch.as_tensor(link_type).long()
    E, C = num_episodes, len(link_type)
    p_tx = torch.zeros(E, C, dtype=torch.float64)
    tflops = torch.zeros(E, C, dtype=torch.float64)
    pools = []
    for t, name in enumerate(AGENT_NAMES):
        mask = link_type == t
        n = int(mask.sum())
        p_tx[:, mask] = _uniform(rng, radio.p_tx_dbm[name], (E, n))
        tflops[:, mask] = _uniform(rng, compute.tflops[name], (E, n))
        pools.append(_uniform(rng, radio.bandwidth_mhz[name], (E,)) * 1e6)
    ego = _uniform(rng, compute.tflops.cav, (E,))
    return EpisodeParams(p_tx, torch.stack(pools, dim=1), tflops, ego)
