"""Detections and AP of the ego fused with many partner subsets at once (the env's per-slot AP, and the
2^C subsets of every trace slot): each partner's message is made and warped once, and a batch of subsets is
fused by switching partners' cells off in the fusion's ``present`` mask, which removes them exactly (their
attention weight is exp(-inf) = 0; max fusion never sees them)."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from agcp_mj.perception.ap import frame_ap
from agcp_mj.perception.detector import decode
from agcp_mj.perception.fusion import warp_to_ego
from agcp_mj.perception.message import make_message
from agcp_mj.perception.model import AgentFeatures, CoopDetector


@dataclass
class PartnerMessages:
    """Every partner's message at one tau, warped into the ego's grid."""

    ego: torch.Tensor  # [D, H, W] the ego's features
    warped: torch.Tensor  # [K, D, H, W]
    sent: torch.Tensor  # [K, H, W] bool, in the ego's grid
    bits: torch.Tensor  # [K] payload of each message (in the sender's own grid)


def partner_messages(
    model: CoopDetector, enc: AgentFeatures, ego: int, partners: list[int], tau: float, poses_in_ego: torch.Tensor
) -> PartnerMessages:
    """Messages of ``partners`` masked at ``tau`` (Eqs. 1-2) and warped to the ego (Eq. 3's W)."""
    feats = enc.features[partners]
    msg = make_message(feats, enc.confidence[partners], tau)
    poses = poses_in_ego.to(feats.device).float()
    warped = warp_to_ego(msg.features, poses, model.cfg.grid)
    sent = warp_to_ego(msg.mask[:, None].to(feats.dtype), poses, model.cfg.grid)[:, 0] > 0.5
    return PartnerMessages(enc.features[ego], warped, sent, msg.bits)


def subset_heads(model: CoopDetector, msgs: PartnerMessages, include: torch.Tensor) -> torch.Tensor:
    """Head outputs [B, 9, H, W] of the ego fused with the partner subsets ``include`` [B, K] (bool). Partners
    in none of the subsets are left out of the batch (the ego alone fuses one map, not K + 1)."""
    used = torch.nonzero(include.any(0)).flatten().to(msgs.warped.device)
    include = include[:, used.to(include.device)]
    B, K = include.shape
    D, H, W = msgs.ego.shape
    stack = torch.cat([msgs.ego[None], msgs.warped[used]])[None].expand(B, K + 1, D, H, W)
    present = torch.cat(
        [
            torch.ones(B, 1, H, W, dtype=torch.bool, device=include.device),
            msgs.sent[used][None] & include[:, :, None, None].to(msgs.sent.device),
        ],
        dim=1,
    )
    return model.head(model.fusion(stack, present))


@torch.no_grad()
def subset_aps(
    model: CoopDetector, msgs: PartnerMessages, include: torch.Tensor, gt_boxes: torch.Tensor, chunk: int = 8
) -> torch.Tensor:
    """AP@0.5 [B] (``frame_ap``: empty cases as documented there) of each subset of ``include`` [B, K]
    against the frame's ground truth ``gt_boxes`` [G, 7] (ego level frame)."""
    out = []
    for i in range(0, len(include), chunk):
        heads = subset_heads(model, msgs, include[i : i + chunk])
        for det in decode(heads, model.cfg.grid, model.stride):
            out.append(frame_ap(det.boxes, det.scores, gt_boxes))
    return torch.tensor(out, dtype=torch.float64)


def all_subsets(k: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """include [2^k, k]: row s holds the bits of s (bit i = partner i)."""
    codes = torch.arange(2**k, device=device)
    return ((codes[:, None] >> torch.arange(k, device=device)) & 1).bool()
