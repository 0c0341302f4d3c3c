"""Discrete action distributions as rsl-rl 5.5.1 ``Distribution`` modules (see ../shared/notes/rsl_rl-5.5.1.md,
section 2, for the contract): a Bernoulli per candidate for the partner mask x, a Categorical over K for the
interval. Masking of unavailable candidates is done by the model, which adds ``MASK_LOGIT`` (a large
negative number, not -inf: -inf gives NaN entropies and KL) to their logits before ``update``.
"""

from __future__ import annotations

import torch
from rsl_rl.modules.distribution import Distribution
from torch import nn

MASK_LOGIT = -1.0e4
"""Logit offset of a masked choice: probability ~ e^-10000, exactly 0 in float32."""


class LogitDistribution(Distribution):
    """What both distributions share: the logits of the last ``update`` as their parameters, and a head that
    starts near the uniform policy (the last linear layer's weights shrunk to ``init_logit_scale``, its bias
    zero)."""

    def __init__(self, output_dim: int, init_logit_scale: float = 0.01) -> None:
        super().__init__(output_dim)
        self.init_logit_scale = init_logit_scale
        self._logits: torch.Tensor | None = None

    @property
    def logits(self) -> torch.Tensor:
        """The logits of the last ``update`` (AttributeError before it, so that ``hasattr`` on a model's
        distribution properties is False, as ``torch.jit.trace`` probes them)."""
        if self._logits is None:
            raise AttributeError("no distribution yet: call update() first")
        return self._logits

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        return (self.logits,)

    def init_mlp_weights(self, mlp: nn.Module) -> None:
        last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
        nn.init.uniform_(last.weight, -self.init_logit_scale, self.init_logit_scale)
        nn.init.zeros_(last.bias)


class BernoulliDistribution(LogitDistribution):
    """Independent Bernoulli per action entry (the multi-binary partner mask): ``output_dim`` logits in,
    0./1. samples out; log-probabilities and entropies summed over the entries."""

    @property
    def input_dim(self) -> int:
        return self.output_dim

    def update(self, mlp_output: torch.Tensor) -> None:
        self._logits = mlp_output

    @property
    def probs(self) -> torch.Tensor:
        return torch.sigmoid(self.logits)

    def sample(self) -> torch.Tensor:
        return torch.bernoulli(self.probs).to(self.logits.dtype)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        return (mlp_output > 0).to(mlp_output.dtype)

    def as_deterministic_output_module(self) -> nn.Module:
        return _Threshold()

    @property
    def mean(self) -> torch.Tensor:
        return self.probs

    @property
    def std(self) -> torch.Tensor:
        p = self.probs
        return torch.sqrt(p * (1 - p))

    @property
    def entropy(self) -> torch.Tensor:
        logits = self.logits
        p = torch.sigmoid(logits)
        # H = softplus(l) - p l, stable for large |l|
        return (nn.functional.softplus(logits) - p * logits).sum(-1)

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        return -nn.functional.binary_cross_entropy_with_logits(
            self.logits, outputs.to(self.logits.dtype), reduction="none"
        ).sum(-1)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        old, new = old_params[0], new_params[0]
        p = torch.sigmoid(old)
        # KL(p || q) = p (log p - log q) + (1 - p) (log(1 - p) - log(1 - q)), via log-sigmoids
        log_p, log_1p = nn.functional.logsigmoid(old), nn.functional.logsigmoid(-old)
        log_q, log_1q = nn.functional.logsigmoid(new), nn.functional.logsigmoid(-new)
        return (p * (log_p - log_q) + (1 - p) * (log_1p - log_1q)).sum(-1)


class CategoricalDistribution(LogitDistribution):
    """A Categorical over ``num_categories`` choices per head (``output_dim`` heads, the interval has one):
    logits [..., H, K] in, float indices [..., H] out (rsl-rl stores actions as floats)."""

    def __init__(self, output_dim: int, num_categories: int, init_logit_scale: float = 0.01) -> None:
        super().__init__(output_dim, init_logit_scale)
        if num_categories < 2:
            raise ValueError(f"a Categorical needs at least 2 categories, got {num_categories}")
        self.num_categories = num_categories

    @property
    def input_dim(self) -> list[int]:
        return [self.output_dim, self.num_categories]

    def update(self, mlp_output: torch.Tensor) -> None:
        self._logits = torch.log_softmax(mlp_output, dim=-1)

    def sample(self) -> torch.Tensor:
        flat = self.logits.reshape(-1, self.num_categories)
        idx = torch.multinomial(flat.exp(), 1)[:, 0]
        return idx.view(self.logits.shape[:-1]).to(self.logits.dtype)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        return mlp_output.argmax(-1).to(mlp_output.dtype)

    def as_deterministic_output_module(self) -> nn.Module:
        return _Argmax()

    @property
    def probs(self) -> torch.Tensor:
        return self.logits.exp()

    @property
    def mean(self) -> torch.Tensor:
        """Expected index [..., H]."""
        idx = torch.arange(self.num_categories, device=self.logits.device, dtype=self.logits.dtype)
        return (self.probs * idx).sum(-1)

    @property
    def std(self) -> torch.Tensor:
        idx = torch.arange(self.num_categories, device=self.logits.device, dtype=self.logits.dtype)
        mean = self.mean
        return torch.sqrt(torch.clamp((self.probs * (idx - mean[..., None]) ** 2).sum(-1), min=0.0))

    @property
    def entropy(self) -> torch.Tensor:
        return -(self.probs * self.logits).sum(-1).sum(-1)

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        idx = outputs.long().clamp(0, self.num_categories - 1)
        return torch.gather(self.logits, -1, idx[..., None])[..., 0].sum(-1)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        old, new = old_params[0], new_params[0]
        return (old.exp() * (old - new)).sum(-1).sum(-1)


class _Threshold(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x > 0).to(x.dtype)


class _Argmax(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.argmax(-1).to(x.dtype)


def mask_selection(out: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """Scores [N, heads, choices] with choice 1 (select) of the heads not in ``mask`` [N, heads] pushed down
    by ``MASK_LOGIT`` (no mask: unchanged)."""
    if mask is None:
        return out
    return torch.cat([out[..., :1], out[..., 1:] + (~mask[..., None]).float() * MASK_LOGIT], dim=-1)


def epsilon_greedy(
    a: torch.Tensor, mask: torch.Tensor | None, eps: float, choices: int, gen: torch.Generator
) -> torch.Tensor:
    """Greedy choices [N, heads] replaced, each with probability ``eps``, by a random one (0 where the mask
    forbids selecting)."""
    if eps <= 0:
        return a
    rand = torch.randint(choices, a.shape, generator=gen).to(a.device)
    if mask is not None:
        rand = rand * mask.long()
    return torch.where((torch.rand(a.shape, generator=gen) < eps).to(a.device), rand, a)
