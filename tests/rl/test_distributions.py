"""The discrete distributions against torch.distributions, masking, and rsl-rl's model contract."""

import torch
from tensordict import TensorDict
from torch.distributions import Bernoulli, Categorical, kl_divergence

from agcp_mj.rl.distributions import MASK_LOGIT, BernoulliDistribution, CategoricalDistribution


def test_bernoulli_matches_torch():
    torch.manual_seed(0)
    d = BernoulliDistribution(5)
    logits = torch.randn(7, 5) * 3
    d.update(logits)
    x = d.sample()
    assert x.shape == (7, 5) and set(x.unique().tolist()) <= {0.0, 1.0}
    ref = Bernoulli(logits=logits)
    assert torch.allclose(d.log_prob(x), ref.log_prob(x).sum(-1), atol=1e-5)
    assert torch.allclose(d.entropy, ref.entropy().sum(-1), atol=1e-5)
    new = logits + torch.randn(7, 5)
    assert torch.allclose(
        d.kl_divergence((logits,), (new,)), kl_divergence(ref, Bernoulli(logits=new)).sum(-1), atol=1e-5
    )
    assert torch.equal(d.deterministic_output(logits), (logits > 0).float())


def test_masked_candidates_are_never_sampled_and_stay_finite():
    d = BernoulliDistribution(3)
    logits = torch.tensor([[2.0, 0.0, -1.0]]).repeat(1000, 1)
    logits[:, 1] += MASK_LOGIT
    d.update(logits)
    assert float(d.sample()[:, 1].sum()) == 0.0
    assert torch.isfinite(d.entropy).all() and torch.isfinite(d.log_prob(torch.zeros(1000, 3))).all()
    assert torch.isfinite(d.kl_divergence((logits,), (logits + 1.0,))).all()


def test_categorical_matches_torch():
    torch.manual_seed(1)
    d = CategoricalDistribution(1, num_categories=5)
    assert d.input_dim == [1, 5]
    logits = torch.randn(9, 1, 5) * 2
    d.update(logits)
    k = d.sample()
    assert k.shape == (9, 1) and k.dtype == torch.float32 and int(k.max()) < 5
    ref = Categorical(logits=logits)
    assert torch.allclose(d.log_prob(k), ref.log_prob(k.long()).sum(-1), atol=1e-5)
    assert torch.allclose(d.entropy, ref.entropy().sum(-1), atol=1e-5)
    new = torch.log_softmax(logits + torch.randn(9, 1, 5), -1)
    assert torch.allclose(
        d.kl_divergence(d.params, (new,)), kl_divergence(ref, Categorical(logits=new)).sum(-1), atol=1e-5
    )
    assert torch.equal(d.deterministic_output(logits), logits.argmax(-1).float())


def test_sampling_frequencies_follow_the_probabilities():
    torch.manual_seed(2)
    d = CategoricalDistribution(1, num_categories=3)
    d.update(torch.log(torch.tensor([[[0.2, 0.5, 0.3]]])).repeat(20000, 1, 1))
    freq = torch.bincount(d.sample()[:, 0].long(), minlength=3) / 20000
    assert torch.allclose(freq, torch.tensor([0.2, 0.5, 0.3]), atol=0.015)


def test_rsl_rl_mlp_model_accepts_both():
    from rsl_rl.models import MLPModel

    obs = TensorDict({"policy": torch.randn(4, 6)}, batch_size=[4])
    for cfg, dim, shape in (
        ({"class_name": "agcp_mj.rl.distributions:BernoulliDistribution"}, 3, (4, 3)),
        ({"class_name": "agcp_mj.rl.distributions:CategoricalDistribution", "num_categories": 5}, 1, (4, 1)),
    ):
        model = MLPModel(obs, {"actor": ["policy"]}, "actor", dim, hidden_dims=[8], distribution_cfg=cfg)
        out = model(obs, stochastic_output=True)
        assert out.shape == shape
        assert model.get_output_log_prob(out).shape == (4,) and model.output_entropy.shape == (4,)
        assert model.output_std.shape[0] == 4
