"""Detections and AP of the ego fused with many partner subsets at once (the env's per-slot AP, and the
2^C subsets of every trace slot): each partner's message is made and warped once, and the subsets are fused
by ``SubsetFuser``, which shares the per-agent attention terms between them."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from agcp_mj.perception.ap import frame_ap
from agcp_mj.perception.detector import decode
from agcp_mj.perception.fusion import AttentionFusion, warp_to_ego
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


class SubsetFuser:
    """Fuses the ego with many subsets of the same partners' messages (one slot, one tau), sharing what the
    subsets share: the per-agent attention keys, values and scores are computed once, on the cells some
    partner sent; each subset then recombines them only on the cells its own partners sent, and every other
    cell keeps the ego-alone fused feature. Equal to ``model.fusion`` on each subset up to float rounding
    (tested), and much cheaper for the 2^C subsets of a trace slot."""

    def __init__(self, model: CoopDetector, msgs: PartnerMessages):
        self.model, self.msgs = model, msgs
        self._base_head: torch.Tensor | None = None
        net = getattr(model.head, "net", None)  # CenterHead: 3 x 3 conv, ReLU, 1 x 1 conv
        self._sparse_head = isinstance(net, torch.nn.Sequential) and len(net) == 3 and net[0].kernel_size == (3, 3)
        D, H, W = msgs.ego.shape
        self.shape = (D, H, W)
        fusion = model.fusion
        ego = msgs.ego.permute(1, 2, 0).reshape(H * W, D)
        self.ego = ego
        sent = msgs.sent.reshape(len(msgs.sent), H * W)  # [K, N]
        self.rows = torch.nonzero(sent.any(0)).flatten()  # cells some partner sent
        self.sent_rows = sent[:, self.rows].T  # [R, K]
        tokens = torch.cat([ego[None], msgs.warped.permute(0, 2, 3, 1).reshape(-1, H * W, D)])[:, self.rows]
        self.tokens = tokens.permute(1, 0, 2)  # [R, A, D]
        if isinstance(fusion, AttentionFusion):
            self.base = fusion.finish(ego, fusion.ego_only(ego))  # every cell of the ego-alone fusion
            self.scores, self.values = fusion.scores_values(self.tokens)
        else:
            self.base = ego

    def fused(self, include: torch.Tensor) -> torch.Tensor:
        """Fused features [D, H, W] of the subset ``include`` [K] (bool)."""
        D, H, W = self.shape
        return self._fused_cells(include)[0].view(H, W, D).permute(2, 0, 1)

    def _fused_cells(self, include: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Fused features [H * W, D] of a subset and the cells [n] where they differ from the ego alone."""
        present = self.sent_rows & include.to(self.sent_rows.device)[None]  # [R, K]
        changed = torch.nonzero(present.any(1)).flatten()
        out = self.base.clone()
        rows = self.rows[changed]
        if len(changed):
            with_ego = torch.cat([torch.ones_like(present[changed, :1]), present[changed]], dim=1)  # [n, A]
            fusion = self.model.fusion
            if isinstance(fusion, AttentionFusion):
                mixed = fusion.mix(self.scores[changed], self.values[changed], ~with_ego)
                out[rows] = fusion.finish(self.ego[rows], mixed).to(out.dtype)
            else:  # the same fusion on the changed cells, as one-cell maps
                out[rows] = fusion(self.tokens[changed][..., None, None], with_ego[..., None, None])[..., 0, 0]
        return out, rows

    def heads(self, include: torch.Tensor) -> torch.Tensor:
        """Head outputs [B, 9, H, W] of the subsets ``include`` [B, K].

        The head (a 3 x 3 convolution, ReLU, 1 x 1 convolution) of a subset differs from the ego-alone head
        only on cells within one cell of a changed one: there it runs on the gathered 3 x 3 neighbourhoods,
        elsewhere the ego-alone output is kept (equal to the dense head up to float rounding, tested); a
        subset that changes more than ``DENSE_FRACTION`` of those cells runs the dense head."""
        return torch.stack([self._head(row) for row in include])

    DENSE_FRACTION = 0.5

    def _head(self, include: torch.Tensor) -> torch.Tensor:
        D, H, W = self.shape
        fused, rows = self._fused_cells(include)
        if not self._sparse_head:
            return self.model.head(fused.view(H, W, D).permute(2, 0, 1)[None])[0]
        if not len(rows):
            return self.base_head.view(-1, H, W)
        mask = torch.zeros(H * W, dtype=fused.dtype, device=fused.device)
        mask[rows] = 1
        near = torch.nn.functional.max_pool2d(mask.view(1, 1, H, W), 3, 1, 1).flatten()
        touched = torch.nonzero(near > 0).flatten()
        if len(touched) > self.DENSE_FRACTION * H * W:
            return self.model.head(fused.view(H, W, D).permute(2, 0, 1)[None])[0]
        conv, _, last = self.model.head.net
        padded = torch.nn.functional.pad(fused.view(H, W, D), (0, 0, 1, 1, 1, 1))  # [H + 2, W + 2, D]
        ty, tx = touched // W, touched % W
        patches = torch.stack([padded[ty + dy, tx + dx] for dy in range(3) for dx in range(3)], dim=1)  # [n, 9, D]
        w1 = conv.weight.permute(0, 2, 3, 1).reshape(conv.out_channels, 9 * D)
        hidden = torch.relu(torch.addmm(conv.bias, patches.reshape(len(touched), 9 * D).to(w1.dtype), w1.T))
        values = torch.addmm(last.bias, hidden, last.weight.flatten(1).T)  # [n, 9]
        out = self.base_head.clone()
        out[:, touched] = values.T.to(out.dtype)
        return out.view(-1, H, W)

    @property
    def base_head(self) -> torch.Tensor:
        """The ego-alone head output [9, H * W]."""
        if self._base_head is None:
            D, H, W = self.shape
            self._base_head = self.model.head(self.base.view(H, W, D).permute(2, 0, 1)[None])[0].flatten(1)
        return self._base_head


@torch.no_grad()
def subset_aps(
    model: CoopDetector, msgs: PartnerMessages, include: torch.Tensor, gt_boxes: torch.Tensor, chunk: int = 8
) -> torch.Tensor:
    """AP@0.5 [B] (``frame_ap``: empty cases as documented there) of each subset of ``include`` [B, K]
    against the frame's ground truth ``gt_boxes`` [G, 7] (ego level frame). Decoding runs on the CPU: its
    NMS is a sequential loop, which on a GPU would synchronise at every box."""
    fuser = SubsetFuser(model, msgs)
    gt = gt_boxes.cpu()
    out = []
    for i in range(0, len(include), chunk):
        heads = fuser.heads(include[i : i + chunk]).float().cpu()
        for det in decode(heads, model.cfg.grid, model.stride):
            out.append(frame_ap(det.boxes, det.scores, gt))
    return torch.tensor(out, dtype=torch.float64)


def all_subsets(k: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """include [2^k, k]: row s holds the bits of s (bit i = partner i)."""
    codes = torch.arange(2**k, device=device)
    return ((codes[:, None] >> torch.arange(k, device=device)) & 1).bool()
