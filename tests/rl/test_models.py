"""The low-level attention actor-critic (Eqs. 19-22): shapes, masking, permutation behaviour, rsl-rl contract."""

import pytest
import torch
from tensordict import TensorDict

from agcp_mj.rl.models import AttentionModel

BERNOULLI = {"class_name": "agcp_mj.rl.distributions:BernoulliDistribution"}


def obs_of(n=6, c=7, d=24, seed=0):
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {"low": torch.randn(n, c, d, generator=g), "available": (torch.rand(n, c, generator=g) < 0.7).float()},
        batch_size=[n],
    )


def test_actor_masks_unavailable_candidates_and_follows_the_contract():
    torch.manual_seed(0)
    obs = obs_of()
    actor = AttentionModel(obs, {"actor": ["low"]}, "actor", 7, distribution_cfg=BERNOULLI).eval()
    with torch.no_grad():
        x = actor(obs, stochastic_output=True)
        assert x.shape == (6, 7)
        assert float((x * (1 - obs["available"])).sum()) == 0.0  # never an unavailable partner
        assert actor.get_output_log_prob(x).shape == (6,) and torch.isfinite(actor.output_entropy).all()
        det = actor(obs)
    assert float((det * (1 - obs["available"])).sum()) == 0.0


@pytest.mark.parametrize("head", ["flat", "per_candidate"])
def test_heads_and_the_critic(head):
    torch.manual_seed(1)
    obs = obs_of()
    actor = AttentionModel(obs, {"actor": ["low"]}, "actor", 7, head=head, distribution_cfg=BERNOULLI).eval()
    critic = AttentionModel(obs, {"critic": ["low"]}, "critic", 1).eval()
    perm = torch.randperm(7)
    shuffled = TensorDict({"low": obs["low"][:, perm], "available": obs["available"][:, perm]}, batch_size=[6])
    with torch.no_grad():
        v, v_perm = critic(obs), critic(shuffled)
        logits, logits_perm = actor.logits(obs), actor.logits(shuffled)
    assert v.shape == (6, 1) and torch.allclose(v, v_perm, atol=1e-5)  # the pooled critic ignores the order
    if head == "per_candidate":
        assert torch.allclose(logits[:, perm], logits_perm, atol=1e-4)  # equivariant
    with pytest.raises(ValueError, match="head must be"):
        AttentionModel(obs, {"actor": ["low"]}, "actor", 7, head="graph", distribution_cfg=BERNOULLI)


def test_the_masked_mlp_low_level_flattens_candidates_and_masks():
    from agcp_mj.rl.models import MaskedMLPModel

    torch.manual_seed(2)
    obs = obs_of()
    actor = MaskedMLPModel(obs, {"actor": ["low"]}, "actor", 7, hidden_dims=[32], distribution_cfg=BERNOULLI)
    critic = MaskedMLPModel(obs, {"critic": ["low"]}, "critic", 1, hidden_dims=[32])
    with torch.no_grad():
        x = actor(obs, stochastic_output=True)
        assert x.shape == (6, 7) and float((x * (1 - obs["available"])).sum()) == 0.0
        assert critic(obs).shape == (6, 1)


def test_the_gru_high_level_reads_the_whole_history():
    from agcp_mj.rl.models import HistoryGRUModel

    torch.manual_seed(3)
    hist = torch.randn(5, 4, 27)
    obs = TensorDict({"high_hist": hist}, batch_size=[5])
    categorical = {"class_name": "agcp_mj.rl.distributions:CategoricalDistribution", "num_categories": 5}
    actor = HistoryGRUModel(obs, {"actor": ["high_hist"]}, "actor", 1, hidden=16, distribution_cfg=categorical)
    critic = HistoryGRUModel(obs, {"critic": ["high_hist"]}, "critic", 1, hidden=16)
    with torch.no_grad():
        k = actor(obs, stochastic_output=True)
        assert k.shape == (5, 1) and bool(((k >= 0) & (k < 5)).all()) and critic(obs).shape == (5, 1)
        older = hist.clone()
        older[:, 0] += 1.0  # only the oldest decision point differs
        v, v_older = critic(obs), critic(TensorDict({"high_hist": older}, batch_size=[5]))
    assert not torch.allclose(v, v_older)  # the GRU carries the past into the value
    with pytest.raises(ValueError, match="one history group"):
        HistoryGRUModel(TensorDict({"high": hist[:, 0]}, batch_size=[5]), {"actor": ["high"]}, "actor", 1)
