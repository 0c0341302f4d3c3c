"""CAV-CAV link state from the scene's actual geometry: the LiDAR caster's segment
query between the two antennas decides LoS / NLoSv / NLoS."""

from __future__ import annotations

import numpy as np
import torch

from agcp_mj.comm.links import CAV_LOS, CAV_NLOS, CAV_NLOSV
from agcp_mj.lidar import BLOCKER_DYNAMIC, BLOCKER_STATIC, LidarCaster


def cav_state_from_blocker(blocker: torch.Tensor) -> torch.Tensor:
    """A building, pole or other static structure on the segment -> NLoS; only vehicles -> NLoSv; nothing
    -> LoS. ``blocker`` holds the segment query's classes (``agcp_mj.lidar.BLOCKER_*``)."""
    state = torch.full_like(blocker, CAV_LOS)  # BLOCKER_NONE
    state = torch.where(blocker == BLOCKER_DYNAMIC, torch.full_like(blocker, CAV_NLOSV), state)
    return torch.where(blocker == BLOCKER_STATIC, torch.full_like(blocker, CAV_NLOS), state)


def cav_link_states(
    caster: LidarCaster, ego_pos: np.ndarray, partner_pos: np.ndarray, ego_root: np.ndarray, partner_root: np.ndarray
) -> torch.Tensor:
    """Link states [B, C] between the ego antenna ``ego_pos`` [B, 3] and partner antennas ``partner_pos``
    [B, C, 3]; ``ego_root`` [B] and ``partner_root`` [B, C] are the two ends' root bodies (never blockers).

    The caster's geometry must be current (``update``). Static structure anywhere on the segment gives
    NLoS, even behind a vehicle: links whose first blocker is a vehicle are queried again with
    ``static_only``."""
    ego_pos, partner_pos = np.asarray(ego_pos, np.float64), np.asarray(partner_pos, np.float64)
    start = np.broadcast_to(ego_pos[:, None, :], partner_pos.shape)
    exclude = np.stack(np.broadcast_arrays(np.asarray(ego_root)[:, None], np.asarray(partner_root)), axis=-1)
    hits = caster.segment_hits(start, partner_pos, exclude)
    state = cav_state_from_blocker(hits.blocker)
    vehicle = hits.blocker == BLOCKER_DYNAMIC
    if torch.any(vehicle):
        again = caster.segment_hits(start, partner_pos, exclude, static_only=True)
        state = torch.where(vehicle & (again.blocker == BLOCKER_STATIC), torch.full_like(state, CAV_NLOS), state)
    return state
