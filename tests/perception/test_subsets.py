"""Many partner subsets fused at once equal the detector's own fusion of each subset."""

import pytest
import torch

from agcp_mj.config import BevGridCfg
from agcp_mj.perception.model import CoopDetector, PerceptionCfg
from agcp_mj.perception.subsets import PartnerMessages, SubsetFuser, all_subsets

GRID = BevGridCfg(x_range_m=(-8.0, 8.0), y_range_m=(-4.0, 4.0), pillar_m=0.5)


@pytest.mark.parametrize("density", [0.3, 0.01])  # dense head / head on the changed neighbourhoods only
@pytest.mark.parametrize("fusion", ["attention", "max"])
def test_subset_fuser_equals_the_fusion_of_each_subset(fusion, density):
    torch.manual_seed(0)
    sizes = {"channels": 8, "widths": (8, 16), "depth": 1, "up_channels": 8, "features": 8, "heads": 2}
    cfg = PerceptionCfg(grid=GRID, fusion=fusion, **sizes)
    model = CoopDetector(cfg).eval()
    K, D, H, W = 3, 8, GRID.ny, GRID.nx
    sent = torch.rand(K, H, W) < density
    warped = torch.randn(K, D, H, W) * sent[:, None]
    msgs = PartnerMessages(torch.randn(D, H, W), warped, sent, torch.zeros(K))
    include = all_subsets(K)
    with torch.no_grad():
        fast = SubsetFuser(model, msgs).heads(include)
        for b, row in enumerate(include):
            stack = torch.cat([msgs.ego[None], warped])[None]
            present = torch.cat([torch.ones(1, H, W, dtype=torch.bool), sent & row[:, None, None]])[None]
            ref = model.head(model.fusion(stack, present))[0]
            assert torch.allclose(fast[b], ref, atol=1e-5), f"subset {b}"
    assert not torch.allclose(fast[0], fast[-1], atol=1e-3)  # the partners do change the result
