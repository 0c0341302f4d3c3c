"""Many partner subsets fused at once equal the detector's own fusion of each subset."""

import pytest
import torch

from agcp_mj.perception.config import BevGridCfg, PerceptionCfg
from agcp_mj.perception.detector import decode
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.subsets import PartnerMessages, SubsetFuser, all_subsets, many_subset_aps, subset_aps

GRID = BevGridCfg(x_range_m=(-8.0, 8.0), y_range_m=(-4.0, 4.0), pillar_m=0.5)


SIZES = {"channels": 8, "widths": (8, 16), "depth": 1, "up_channels": 8, "features": 8, "heads": 2}


def _setup(fusion: str, density: float, K: int = 3, seed: int = 0) -> tuple[CoopDetector, PartnerMessages]:
    torch.manual_seed(seed)
    model = CoopDetector(PerceptionCfg(grid=GRID, fusion=fusion, **SIZES)).eval()
    D, H, W = 8, GRID.ny, GRID.nx
    sent = torch.rand(K, H, W) < density
    warped = torch.randn(K, D, H, W) * sent[:, None]
    return model, PartnerMessages(torch.randn(D, H, W), warped, sent, torch.zeros(K))


@pytest.mark.parametrize("density", [0.9, 0.3, 0.01])  # most cells sent by several partners .. a few by one
@pytest.mark.parametrize("fusion", ["attention", "max"])
def test_subset_fuser_equals_the_fusion_of_each_subset(fusion, density):
    model, msgs = _setup(fusion, density)
    K, (_, H, W), warped, sent = 3, msgs.ego.shape, msgs.warped, msgs.sent
    include = all_subsets(K)
    with torch.no_grad():
        fast = SubsetFuser(model, msgs).heads(include)
        for b, row in enumerate(include):
            stack = torch.cat([msgs.ego[None], warped])[None]
            present = torch.cat([torch.ones(1, H, W, dtype=torch.bool), sent & row[:, None, None]])[None]
            ref = model.head(model.fusion(stack, present))[0]
            assert torch.allclose(fast[b], ref, atol=1e-5), f"subset {b}"
    assert not torch.allclose(fast[0], fast[-1], atol=1e-3)  # the partners do change the result


def test_a_subsets_result_does_not_depend_on_the_others_asked_for():
    """Bit for bit: a trace (every subset at once) and a live run (a few at a time) must agree exactly."""
    model, msgs = _setup("attention", 0.3, K=4)
    include = all_subsets(4)
    with torch.no_grad():
        together = SubsetFuser(model, msgs).heads(include)
        for b in (0, 5, 15):
            alone = SubsetFuser(model, msgs).heads(include[b : b + 1])[0]
            assert torch.equal(together[b], alone)


def test_a_partner_that_sent_nothing_changes_no_ap():
    model, msgs = _setup("attention", 0.3, K=3)
    msgs.sent[2] = False
    msgs.warped[2] = 0
    include = all_subsets(3)
    gt = torch.tensor([[1.0, 0.5, -1.0, 4.0, 1.8, 1.5, 0.1]])
    with torch.no_grad():
        aps = subset_aps(SubsetFuser(model, msgs), include, gt, chunk=3)
        heads = SubsetFuser(model, msgs).heads(include)
    assert torch.equal(aps[:4], aps[4:])  # subsets s and s + partner 2
    assert torch.equal(heads[:4], heads[4:])


def test_too_many_partners_for_the_tables_is_an_error():
    model, msgs = _setup("max", 0.1, K=SubsetFuser.MAX_PARTNERS + 1)
    with pytest.raises(ValueError, match="2\\^K partner submasks"):
        SubsetFuser(model, msgs)


def test_the_fuser_builds_no_autograd_graph_even_with_grad_enabled():
    """Its tables hold one entry per (cell, submask): a graph over them would cost time and memory."""
    model, msgs = _setup("attention", 0.3)
    assert torch.is_grad_enabled()
    fuser = SubsetFuser(model, msgs)
    assert not fuser.table.requires_grad
    assert not fuser.heads(all_subsets(3)).requires_grad


def test_the_table_rows_are_every_cell_and_nonzero_submask_of_its_senders_in_order():
    _, msgs = _setup("attention", 0.3, K=4)
    fuser = SubsetFuser(CoopDetector(PerceptionCfg(grid=GRID, **SIZES)).eval(), msgs)
    codes = fuser.codes
    cells, masks, index = fuser._submask_pairs(codes)
    expected = [(c, p) for p in range(1, 16) for c in range(len(codes)) if int(codes[c]) & p == p]
    assert list(zip(cells.tolist(), masks.tolist(), strict=True)) == expected  # submask-major, cells ascending
    N = len(codes)
    assert torch.equal(index[:, 0], torch.arange(N, dtype=torch.int32))  # submask 0: the cell's base row
    assert torch.equal(index[cells, masks], N + torch.arange(len(cells), dtype=torch.int32))


def test_the_fused_table_has_one_row_per_cell_and_nonzero_submask_of_its_senders():
    model, msgs = _setup("attention", 0.3, K=4)
    fuser = SubsetFuser(model, msgs)
    N, codes = len(fuser.codes), fuser.codes
    pairs = [(c, p) for c in range(N) for p in range(1, 16) if int(codes[c]) & p == p]
    rows = torch.tensor([int(fuser.index[c, p]) for c, p in pairs])
    assert torch.equal(torch.sort(rows).values, N + torch.arange(len(pairs)))  # each entry once, none unused
    assert len(fuser.table) == N + len(pairs) + 1  # and the zero row off the map, where row N points
    assert not fuser.table[-1].any() and torch.equal(fuser.index[N], torch.full_like(fuser.index[N], N + len(pairs)))


def test_many_fusers_decoded_together_give_each_fusers_aps_alone():
    """Two worlds' slots (other messages, other ground truth) decoded in shared chunks: every subset's AP as
    when each fuser is scored alone, whatever the chunk size. The ground truth is taken from some subsets'
    own detections, so the APs differ between subsets."""
    fusers, gts = [], []
    for seed in (0, 1):
        model, msgs = _setup("attention", 0.3, K=3, seed=seed)
        model.head.net[-1].bias.data[0] = 2.0  # an untrained head with peaks above the score threshold
        fuser = SubsetFuser(model, msgs)
        det = decode(fuser.heads(all_subsets(3)[seed + 5 : seed + 6]), GRID, model.stride)[0]
        fusers.append(fuser)
        gts.append(det.boxes[[2, 9, 20]].double())  # not its top three: the rank, hence AP, varies by subset
    include = [all_subsets(3), all_subsets(3)[[7, 1, 1, 4]]]
    with torch.no_grad():
        alone = [subset_aps(f, inc, gt, chunk=8) for f, inc, gt in zip(fusers, include, gts, strict=True)]
        for chunk in (1, 3, 16):
            together = many_subset_aps(list(zip(fusers, include, gts, strict=True)), chunk)
            assert all(torch.equal(a, t) for a, t in zip(alone, together, strict=True))
    assert len(set(alone[0].tolist())) > 1 and len(gts[0]) == 3
