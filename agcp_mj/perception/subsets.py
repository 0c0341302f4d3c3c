"""Detections and AP of the ego fused with many partner subsets at once (the env's per-slot AP, and the
2^C subsets of every trace slot): each partner's message is made and warped once, and the subsets are fused
by ``SubsetFuser``, which shares the per-agent attention terms between them; or, with box-level merging
(``EnvCfg.merge`` ``boxes``), each message is decoded once and the subsets' boxes merged by ``BoxMerger``."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from agcp_mj.perception.ap import frame_aps
from agcp_mj.perception.boxmerge import BoxMerger, message_detections
from agcp_mj.perception.detector import Detections, is_center_head, neighbours_3x3
from agcp_mj.perception.fusion import AttentionFusion, sampling_grid, warp_dtype, warp_to_ego, warp_to_ego_at
from agcp_mj.perception.message import make_message, send_mask
from agcp_mj.perception.model import AgentFeatures, CoopDetector

MERGES = ("features", "boxes")
"""How the ego combines the partners' messages (``EnvCfg.merge``): fused into its feature map (Eq. 3), or
each decoded and the boxes merged (``agcp_mj.perception.boxmerge``)."""


@dataclass
class PartnerMessages:
    """Every partner's message at one tau, warped into the ego's grid (``features`` merging) or decoded into
    its boxes in the ego frame (``boxes`` merging)."""

    ego: torch.Tensor  # [D, H, W] the ego's features
    warped: torch.Tensor | None  # [K, D, H, W], zero where not sent; None with box merging
    sent: torch.Tensor  # [K, H, W] bool, in the ego's grid
    bits: torch.Tensor  # [K] payload of each message (in the sender's own grid)
    boxes: list[Detections] | None = None  # box merging: each partner's message boxes, ego frame
    ego_boxes: Detections | None = None  # box merging: the ego's own single-agent detections

    def of_world(self, ego: torch.Tensor, ego_boxes: Detections | None, theirs: slice) -> PartnerMessages:
        """The messages of partners ``theirs`` (one world of a batch) to the ego of features ``ego``."""
        return dataclasses.replace(
            self,
            ego=ego,
            warped=None if self.warped is None else self.warped[theirs],
            sent=self.sent[theirs],
            bits=self.bits[theirs],
            boxes=None if self.boxes is None else self.boxes[theirs],
            ego_boxes=ego_boxes,
        )


def ego_detections(model: CoopDetector, enc: AgentFeatures, egos: list[int]) -> list[Detections]:
    """The single-agent detections of agents ``egos`` of ``enc`` (their own heads), float32 on the CPU: what
    an ego adds to its partners' boxes under box merging."""
    return [Detections(d.boxes.cpu().float(), d.scores.cpu().float()) for d in model.decode(enc.head[egos])]


def make_fuser(model: CoopDetector, msgs: PartnerMessages) -> SubsetFuser | BoxMerger:
    """The subset fuser of ``msgs``: a ``BoxMerger`` for box-merged messages, else a ``SubsetFuser``."""
    if msgs.boxes is not None:
        return BoxMerger(model, msgs.ego_boxes, msgs.boxes)
    return SubsetFuser(model, msgs)


def partner_messages(
    model: CoopDetector,
    enc: AgentFeatures,
    ego: int,
    partners: list[int],
    taus: Sequence[float],
    poses_in_ego: torch.Tensor,
    merge: str = "features",
    ego_boxes: Detections | None = None,
) -> list[PartnerMessages]:
    """Messages of ``partners`` masked at each tau of ``taus`` (Eqs. 1-2) and warped to the ego (Eq. 3's W)
    at the cells they send (a cell is sent where the warped mask exceeds 1/2); the partners' maps are
    gathered, their sampling grid made and the masks of all taus warped once. ``merge`` ``boxes``: each
    message decoded into its boxes in the ego frame instead of its features warped (``MERGES``), and the
    ego's own detections (``ego_boxes`` where the caller has them, else decoded here)."""
    if merge not in MERGES:
        raise ValueError(f"merge: must be one of {MERGES}, got {merge!r}")
    feats, conf = enc.features[partners], enc.confidence[partners]
    poses = poses_in_ego.to(feats.device).float()
    grid, dtype = model.cfg.grid, warp_dtype(feats)
    sample = sampling_grid(poses, grid, feats.shape, dtype)
    masks = torch.stack([send_mask(conf, tau) for tau in taus], dim=1).to(feats.dtype)  # [K, T, H, W]
    sent = warp_to_ego(masks, poses, grid, sample) > 0.5
    out = []
    own = ego_boxes  # the same at every tau
    if merge == "boxes" and own is None:
        own = ego_detections(model, enc, [ego])[0]
    for t, tau in enumerate(taus):  # one tau's dense sparse-features map at a time
        msg = make_message(feats, conf, tau)
        at = sent[:, t].contiguous()
        if merge == "boxes":
            boxes = message_detections(model, msg.features, msg.mask, poses, enc.head[partners])
            out.append(PartnerMessages(enc.features[ego], None, at, msg.bits, boxes, own))
            continue
        warped = warp_to_ego_at(msg.features, poses, grid, at, sample)  # fusion reads the sent cells only
        out.append(PartnerMessages(enc.features[ego], warped, at, msg.bits))
    return out


class SubsetFuser:
    """Fuses the ego with many subsets of the same partners' messages (one slot, one tau) by tabulating what
    the subsets share. A cell's fused feature depends only on which of the subset's partners sent that cell,
    a submask of the cell's senders; the head output at a cell (3 x 3 convolution, ReLU, 1 x 1 convolution)
    only on which of them sent a cell of its 3 x 3 neighbourhood. So the fuser computes every (cell, submask)
    once, at most 2^m per cell with m senders (with sparse messages one or two), instead of once per subset,
    and a subset's fused map or head output is a gather from those tables. Equal to ``model.fusion`` and
    ``model.head`` on each subset up to float rounding (tested). The tables are built in one fixed order and
    batching, so a subset's result does not depend on which other subsets are asked for, or in what batches
    (a trace and a live run agree bit for bit). Inference only: it builds no autograd graph, whatever the
    caller's grad mode."""

    BLOCK = 32768
    """Table entries computed per batch (bounds the memory of one batch)."""
    MAX_PARTNERS = 10
    """The tables index every cell by a submask of the K partners: [cells, 2^K] entries."""

    @torch.no_grad()
    def __init__(self, model: CoopDetector, msgs: PartnerMessages):
        self.model, self.msgs = model, msgs
        K, H, W = msgs.sent.shape
        if K > self.MAX_PARTNERS:
            raise ValueError(f"SubsetFuser tabulates 2^K partner submasks per cell; K = {K} > {self.MAX_PARTNERS}")
        self.shape, self.num_partners = (msgs.ego.shape[0], H, W), K
        sent = msgs.sent.reshape(K, H * W)
        self.codes = subset_codes(sent.T)  # [N] which partners sent a cell
        self.senders = int(subset_codes(sent.any(1)))  # partners that sent anything
        self.base, self.table, self.index = self._fused_table()
        self._tabulated_head = is_center_head(model.head)
        self._head_table: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    def _submask_pairs(self, codes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Every (cell, nonzero submask of ``codes[cell]``), submask-major, cells ascending, and the index
        [N, 2^K] (int32) of a table that holds the N cells' base entries, then one entry per pair: row
        ``index[cell, submask]`` (the cell's base row for submask 0)."""
        N, dev = codes.numel(), codes.device
        rows = torch.nonzero(codes).flatten()  # the cells with a nonzero submask (with sparse messages, few)
        sent = codes[rows]
        cells, masks, step = [], [], max(1, self.BLOCK * 256 // max(len(rows), 1))  # ~2^23 entries per block
        for first in range(1, 1 << self.num_partners, step):
            p = torch.arange(first, min(first + step, 1 << self.num_partners), device=dev)
            m, c = torch.nonzero((sent[None] & p[:, None]) == p[:, None], as_tuple=True)
            cells.append(rows[c])
            masks.append(p[m])
        cells, masks = torch.cat(cells), torch.cat(masks)
        index = torch.arange(N, dtype=torch.int32, device=dev)[:, None].repeat(1, 1 << self.num_partners)
        index[cells, masks] = N + torch.arange(len(cells), dtype=torch.int32, device=dev)
        return cells, masks, index

    def _fused_table(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """base [N, D] (the ego-alone fused features), table [N + E + 1, D] (base, then one entry per (cell,
        nonzero submask of its senders), then a zero row: the feature off the map that the head table reads)
        and its index [N + 1, 2^K] (row ``index[cell, submask]``; submask 0: the cell's base row; row N, off
        the map: the zero row). The cells are taken in groups that share their senders: a group's tokens,
        attention scores and values are computed once per cell and mixed under every submask at once
        (``fuse_submasks``), so no entry gathers the values of its agents. Rows after the base: groups by
        ascending senders code, then cells ascending, then submasks ascending."""
        msgs, fusion = self.msgs, self.model.fusion
        (D, H, W), K = self.shape, self.num_partners
        N, dev = H * W, self.codes.device
        ego = msgs.ego.permute(1, 2, 0).reshape(N, D)
        warped = msgs.warped.permute(0, 2, 3, 1).reshape(K, N, D)
        base = fusion.finish(ego, fusion.ego_only(ego)) if isinstance(fusion, AttentionFusion) else ego
        index = torch.arange(N + 1, dtype=torch.int32, device=dev)[:, None].repeat(1, 1 << K)
        parts, row = [base], N
        order = torch.argsort(self.codes, stable=True)  # cells grouped by senders, ascending within a group
        codes, counts = torch.unique_consecutive(self.codes[order], return_counts=True)
        for code, cells in zip(codes.tolist(), torch.split(order, counts.tolist()), strict=True):
            if code == 0:
                continue
            partners = torch.tensor([b for b in range(K) if code >> b & 1], device=dev)
            local = all_subsets(len(partners), dev)[1:]  # [Q, m] the nonzero submasks, ascending
            masks = (local.long() << partners).sum(1)  # their codes among all K partners, still ascending
            present = torch.cat([torch.ones_like(local[:, :1]), local], dim=1)  # [Q, m + 1] the ego always
            for c in torch.split(cells, max(1, self.BLOCK // len(masks))):
                tokens = torch.cat([ego[c][:, None], warped[partners[:, None], c[None]].transpose(0, 1)], dim=1)
                parts.append(fuse_submasks(fusion, tokens, present).reshape(-1, D).to(base.dtype))
                index[c[:, None], masks[None]] = (row + torch.arange(len(c) * len(masks), device=dev)).view(
                    len(c), len(masks)).int()  # fmt: skip
                row += len(c) * len(masks)
        index[N] = row  # the zero row
        return base, torch.cat([*parts, base.new_zeros(1, D)]), index

    @torch.no_grad()
    def fused(self, include: torch.Tensor) -> torch.Tensor:
        """Fused features [D, H, W] of the subset ``include`` [K] (bool)."""
        D, H, W = self.shape
        p = self.codes & subset_codes(include.to(self.codes.device))
        rows = self.index.gather(1, p[:, None].to(torch.long))[:, 0].long()
        return self.table.index_select(0, rows).view(H, W, D).permute(2, 0, 1)

    @torch.no_grad()
    def detections(self, include: torch.Tensor) -> list[Detections]:
        """Decoded detections of the subsets ``include`` [B, K] (bool)."""
        return self.model.decode(self.heads(include).float())

    @torch.no_grad()
    def heads(self, include: torch.Tensor) -> torch.Tensor:
        """Head outputs [B, 9, H, W] of the subsets ``include`` [B, K] (bool)."""
        _, H, W = self.shape
        if not self._tabulated_head:
            return self.model.head(torch.stack([self.fused(row) for row in include]))
        table, index, reach = self._heads()
        p = reach[None] & subset_codes(include.to(reach.device))[:, None]  # [B, N]
        rows = index.gather(1, p.T.to(torch.long)).T.long()  # [B, N]
        return table.index_select(0, rows.flatten()).view(len(include), H * W, -1).permute(0, 2, 1).reshape(
            len(include), -1, H, W)  # fmt: skip

    @torch.no_grad()
    def _heads(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The head table [N + E, 9] (the ego-alone head of the N cells, then one entry per (cell, submask of
        the partners that sent a cell of its 3 x 3 neighbourhood)), its index [N, 2^K] and those partners
        [N] (``reach``). Built on first use."""
        if self._head_table is None:
            D, H, W = self.shape
            N, dev = H * W, self.codes.device
            conv, _, last = self.model.head.net
            base = self.model.head(self.base.view(H, W, D).permute(2, 0, 1)[None])[0].flatten(1).T  # [N, 9]
            nbr = neighbours_3x3(torch.arange(N, device=dev), H, W)  # [N, 9], N = off the map: a zero feature
            codes = torch.cat([self.codes, self.codes.new_zeros(1)])
            reach = torch.zeros_like(self.codes)
            for o in range(9):
                reach |= codes[nbr[:, o]]
            table, index = self.table, self.index  # row N of the index: off the map, the table's zero row
            cells, masks, head_index = self._submask_pairs(reach)
            w1 = conv.weight.permute(2, 3, 1, 0).reshape(9, D, conv.out_channels)  # per neighbour
            parts = [base]
            for i in range(0, len(cells), self.BLOCK):
                nb, q = nbr[cells[i : i + self.BLOCK]], masks[i : i + self.BLOCK, None]  # [n, 9], [n, 1]
                at = index.view(-1).index_select(0, (nb * index.shape[1] + (q & codes[nb])).flatten())
                at = at.view(len(nb), 9).long()
                hidden = conv.bias.expand(len(nb), -1).clone()
                for o in range(9):  # one neighbour's rows at a time: a gather that stays in the cache
                    hidden.addmm_(table.index_select(0, at[:, o]).to(w1.dtype), w1[o])
                hidden = torch.relu(hidden)
                parts.append(torch.addmm(last.bias, hidden, last.weight.flatten(1).T).to(base.dtype))
            self._head_table = (torch.cat(parts), head_index, reach)
        return self._head_table


def fuse_submasks(fusion: torch.nn.Module, tokens: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """Eq. 3's fusion of cells under several agent sets at once: tokens [n, A, D] (agent 0 the ego) and
    ``present`` [Q, A] (bool; each set, the ego in all) -> [n, Q, D], equal to the fusion of each set's agents
    alone: attention whose softmax runs over the present agents only, or the max over them."""
    if not isinstance(fusion, AttentionFusion):  # the module itself, on one-cell maps of every (cell, set)
        (n, A, D), Q = tokens.shape, len(present)
        cells = tokens[:, None].expand(n, Q, A, D).reshape(n * Q, A, D, 1, 1)
        return fusion(cells, present[None].expand(n, Q, A).reshape(n * Q, A, 1, 1)).view(n, Q, D)
    ego = tokens[:, 0]
    return fusion.finish(ego[:, None], fusion.mix_submasks(*fusion.scores_values(tokens), present))


@torch.no_grad()
def subset_aps(fuser: SubsetFuser, include: torch.Tensor, gt_boxes: torch.Tensor, chunk: int = 8) -> torch.Tensor:
    """AP@0.5 [B] (``frame_ap``: empty cases as documented there) of each subset of ``include`` [B, K]
    against the frame's ground truth ``gt_boxes`` [G, 7] (ego level frame), ``chunk`` subsets decoded at a
    time. Subsets that differ only in partners that sent nothing have the same detections and are decoded
    once. Decoding runs on the CPU: its NMS is a sequential loop, which on a GPU would synchronise at every
    box."""
    return many_subset_aps([(fuser, include, gt_boxes)], chunk)[0]


@torch.no_grad()
def many_subset_aps(
    jobs: list[tuple[SubsetFuser | BoxMerger, torch.Tensor, torch.Tensor]], chunk: int = 8
) -> list[torch.Tensor]:
    """``subset_aps`` of several fusers (the slots of several worlds, or several taus) at once: ``jobs`` of
    (fuser, include [B_j, K], ground truth [G_j, 7]) -> AP@0.5 [B_j] each, or with ground truths
    [D, G_j, 7] (the same vehicles at D instants: ``agcp_mj.env.delivery``) -> AP@0.5 [B_j, D] of the same
    detections against each. The subsets of all jobs are decoded ``chunk`` at a time, so a chunk's NMS and
    matching are one IoU call each whatever job its subsets come from; a subset's AP does not depend on what
    it is decoded with. ``BoxMerger`` jobs are merged instead (``BoxMerger.aps``), with the same APs as
    ``frame_aps`` of their ``detections``."""
    pairs, inverses = [], []  # (job, subset row) to decode; each job's rows of its unique effective subsets
    gts = [gt.cpu() if gt.dim() == 3 else gt.cpu()[None] for _, _, gt in jobs]  # [D, G, 7] each
    aps: list[list[list[float]]] = [[] for _ in jobs]
    for j, (fuser, include, _) in enumerate(jobs):
        unique, inverse = torch.unique(subset_codes(include) & fuser.senders, return_inverse=True)
        rows = all_subsets(fuser.num_partners, unique.device)[unique]
        if isinstance(fuser, BoxMerger):  # merged and scored with the slot's IoUs computed once
            aps[j] = fuser.aps(rows, gts[j])
        else:
            pairs += [(j, row) for row in rows]
        inverses.append(inverse.cpu())
    for i in range(0, len(pairs), chunk):
        part = pairs[i : i + chunk]
        heads, owner = [], []
        for j in sorted({j for j, _ in part}):
            rows = torch.stack([row for jj, row in part if jj == j])
            heads.append(jobs[j][0].heads(rows).float().cpu())
            owner += [j] * len(rows)
        dets = [(d.boxes, d.scores) for d in jobs[owner[0]][0].model.decode(torch.cat(heads))]
        flat = [(det, gt) for det, j in zip(dets, owner, strict=True) for gt in gts[j]]
        values = iter(frame_aps([det for det, _ in flat], [gt for _, gt in flat]))
        for j in owner:
            aps[j].append([next(values) for _ in gts[j]])
    out = []
    for a, inv, g, (_, _, gt) in zip(aps, inverses, gts, jobs, strict=True):
        table = torch.tensor(a, dtype=torch.float64).reshape(len(a), len(g))[inv]
        out.append(table if gt.dim() == 3 else table[:, 0])
    return out


def subset_codes(mask: torch.Tensor) -> torch.Tensor:
    """Subset codes s = sum_i mask_i 2^i [...] of masks [..., K] (bool; the trace's ``ap`` layout)."""
    weights = 1 << torch.arange(mask.shape[-1], device=mask.device)
    return (mask.long() * weights).sum(-1)


def all_subsets(k: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """include [2^k, k]: row s holds the bits of s (bit i = partner i)."""
    codes = torch.arange(2**k, device=device)
    return ((codes[:, None] >> torch.arange(k, device=device)) & 1).bool()
