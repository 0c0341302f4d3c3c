"""The low-level attention actor-critic of HPPO-AT (paper Sec. III-B, Eqs. 19-22, Table II), the MLP low level
of HPPO and the GRU high level of HPPO-GRU as rsl-rl 5.5.1 models: ``Cls(obs, obs_groups, obs_set,
output_dim, **cfg)`` with the model contract of ../shared/notes/rsl_rl-5.5.1.md (section 2).

Low-level input: the observation group ``low`` [N, C, D] (F | G | M per candidate) and, for the actor,
``available`` [N, C] (unavailable candidates get ``MASK_LOGIT`` added to their logits).
"""

from __future__ import annotations

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from rsl_rl.utils import resolve_class, unpad_trajectories
from tensordict import TensorDict
from torch import nn

from agcp_mj.rl.distributions import MASK_LOGIT


def candidate_embedding(in_dim: int, hidden: int) -> nn.Module:
    """Eq. 19: h_i^0 = ReLU(LayerNorm(W_e s_i + b_e)), per candidate."""
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.LayerNorm(hidden), nn.ReLU())


class AttentionBlock(nn.Module):
    """Eqs. 20-21: multi-head self-attention over the candidates and a feed-forward layer, each with a
    residual connection and LayerNorm (post-norm), dropout after each sub-layer."""

    def __init__(self, hidden: int, heads: int, multiplier: int, dropout: float):
        super().__init__()
        self.attn = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.norm1 = nn.LayerNorm(hidden)
        self.ffn = nn.Sequential(
            nn.Linear(hidden, multiplier * hidden), nn.ReLU(), nn.Linear(multiplier * hidden, hidden)
        )
        self.norm2 = nn.LayerNorm(hidden)
        self.drop = nn.Dropout(dropout)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        a, _ = self.attn(h, h, h, need_weights=False)
        h = self.norm1(h + self.drop(a))
        return self.norm2(h + self.drop(self.ffn(h)))


class CandidateEncoder(nn.Module):
    """Candidate states [N, C, D] -> node embeddings [N, C, hidden] (Eqs. 19-21, L blocks)."""

    def __init__(self, in_dim: int, hidden: int = 128, layers: int = 2, heads: int = 4, multiplier: int = 2,
                 dropout: float = 0.05):  # fmt: skip
        super().__init__()
        self.embed = candidate_embedding(in_dim, hidden)
        self.blocks = nn.ModuleList([AttentionBlock(hidden, heads, multiplier, dropout) for _ in range(layers)])

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        h = self.embed(states)
        for block in self.blocks:
            h = block(h)
        return h


def pooled(h: torch.Tensor) -> torch.Tensor:
    """Eq. 22 (critic): [mean | max] over the candidates, [N, C, H] -> [N, 2H]."""
    return torch.cat([h.mean(dim=1), h.amax(dim=1)], dim=-1)


def mlp(dims: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them."""
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class ModelContract(nn.Module):
    """The parts of rsl-rl's model contract that a feed-forward actor (``self.distribution`` set) or critic
    (``self.distribution`` None) without an observation normalizer shares. Subclasses call
    ``set_distribution`` in their constructor (``self.distribution`` is an ``nn.Module``: a class attribute
    would shadow it), and ``distribution.init_mlp_weights`` on their head."""

    is_recurrent = False

    def set_distribution(self, distribution_cfg: dict | None, output_dim: int):
        """Builds ``self.distribution`` from rsl-rl's ``distribution_cfg`` (None for a critic); returns the
        size of the network's output: the distribution's ``input_dim``, or ``output_dim`` for a critic."""
        self.distribution = None
        if distribution_cfg is None:
            return output_dim
        dist_class, dist_cfg = resolve_class(distribution_cfg)
        self.distribution = dist_class(output_dim, **dist_cfg)
        return self.distribution.input_dim

    def output(self, out: torch.Tensor, stochastic_output: bool) -> torch.Tensor:
        """A critic's values, or the actor's sampled (``stochastic_output``) / deterministic action."""
        if self.distribution is None:
            return out
        if stochastic_output:
            self.distribution.update(out)
            return self.distribution.sample()
        return self.distribution.deterministic_output(out)

    def reset(self, dones=None, hidden_state=None) -> None:
        pass

    def get_hidden_state(self):
        return None

    def detach_hidden_state(self, dones=None) -> None:
        pass

    def update_normalization(self, obs: TensorDict) -> None:
        pass  # observations are scaled by the env (docs/env.md); one-hot and flag entries must stay as they are

    @property
    def output_mean(self) -> torch.Tensor:
        return self.distribution.mean

    @property
    def output_std(self) -> torch.Tensor:
        return self.distribution.std

    @property
    def output_entropy(self) -> torch.Tensor:
        return self.distribution.entropy

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        return self.distribution.params

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        return self.distribution.log_prob(outputs)

    def get_kl_divergence(self, old_params, new_params) -> torch.Tensor:
        return self.distribution.kl_divergence(old_params, new_params)


class AttentionModel(ModelContract):
    """Actor (with ``distribution_cfg``) or critic (without) over the candidate encoder.

    Args:
        head: ``flat`` (the paper's Eq. 22: an MLP on the flattened node embeddings gives the C logits) or
            ``per_candidate`` (a shared MLP on each node embedding gives its logit: permutation-equivariant,
            and works for any number of candidates). A critic always reads the [mean | max] pooling.
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        hidden: int = 128,
        layers: int = 2,
        heads: int = 4,
        multiplier: int = 2,
        dropout: float = 0.05,
        head: str = "flat",
        head_hidden: tuple[int, ...] = (128,),
        distribution_cfg: dict | None = None,
    ):
        super().__init__()
        groups = obs_groups[obs_set]
        if len(groups) != 1:
            raise ValueError(f"AttentionModel reads one candidate group ([N, C, D]), got {groups}")
        self.group = groups[0]
        _, C, D = obs[self.group].shape
        self.num_candidates = C
        self.encoder = CandidateEncoder(D, hidden, layers, heads, multiplier, dropout)
        self.head_kind = head if distribution_cfg is not None else "critic"
        if head not in ("flat", "per_candidate"):
            raise ValueError(f"head must be 'flat' or 'per_candidate', got {head!r}")
        out = self.set_distribution(distribution_cfg, output_dim)
        if self.distribution is not None and out != C:
            raise ValueError(f"the actor needs one logit per candidate ({C}), its distribution wants {out}")
        in_dim = {"flat": C * hidden, "per_candidate": hidden, "critic": 2 * hidden}[self.head_kind]
        out = 1 if self.head_kind == "per_candidate" else out
        self.head = mlp([in_dim, *head_hidden, out])
        if self.distribution is not None:
            self.distribution.init_mlp_weights(self.head)

    def logits(self, obs: TensorDict) -> torch.Tensor:
        h = self.encoder(obs[self.group])
        if self.head_kind == "critic":
            return self.head(pooled(h))
        out = self.head(h.flatten(1)) if self.head_kind == "flat" else self.head(h)[..., 0]
        if "available" in obs:
            out = out + (1.0 - obs["available"].to(out.dtype)) * MASK_LOGIT
        return out

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        obs = unpad_trajectories(obs, masks) if masks is not None else obs
        return self.output(self.logits(obs), stochastic_output)


class HistoryGRUModel(ModelContract):
    """The HPPO-GRU high level (paper Sec. IV-B: "a GRU-based high-level policy to capture temporal
    dependencies"): a GRU runs over the observation group ``high_hist`` [N, H, D] (the high-level state at the
    episode's last H decision points, the current one last) and an MLP maps its last output to the K logits
    (actor) or the value (critic). The history is part of the observation, so PPO treats the model as
    feed-forward (no hidden state to store or pad)."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        hidden: int = 128,
        head_hidden: tuple[int, ...] = (128,),
        distribution_cfg: dict | None = None,
    ):
        super().__init__()
        groups = obs_groups[obs_set]
        if len(groups) != 1 or obs[groups[0]].dim() != 3:
            raise ValueError(f"HistoryGRUModel reads one history group ([N, H, D]), got {groups}")
        self.group = groups[0]
        self.gru = nn.GRU(obs[self.group].shape[-1], hidden, batch_first=True)
        out = self.set_distribution(distribution_cfg, output_dim)
        self.head = MLP(hidden, out, list(head_hidden), "relu")  # out may be a shape ([1, K])
        if self.distribution is not None:
            self.distribution.init_mlp_weights(self.head)

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        obs = unpad_trajectories(obs, masks) if masks is not None else obs
        out, _ = self.gru(obs[self.group])
        return self.output(self.head(out[:, -1]), stochastic_output)


class MaskedMLPModel(MLPModel):
    """rsl-rl's ``MLPModel`` on flattened candidate groups ([N, C, D] -> [N, C D]), with the actor's logits
    masked by ``available`` like ``AttentionModel``'s: the low level of the HPPO baseline (no attention)."""

    def _get_obs_dim(self, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str) -> tuple[list[str], int]:
        groups = obs_groups[obs_set]
        return groups, sum(obs[g][0].numel() for g in groups)

    def get_latent(self, obs: TensorDict, masks=None, hidden_state=None) -> torch.Tensor:
        return self.obs_normalizer(torch.cat([obs[g].flatten(1) for g in self.obs_groups], dim=-1))

    def forward(self, obs: TensorDict, masks=None, hidden_state=None, stochastic_output: bool = False) -> torch.Tensor:
        obs = unpad_trajectories(obs, masks) if masks is not None else obs
        out = self.mlp(self.get_latent(obs))
        if self.distribution is None:
            return out
        if "available" in obs:
            out = out + (1.0 - obs["available"].to(out.dtype)) * MASK_LOGIT
        if stochastic_output:
            self.distribution.update(out)
            return self.distribution.sample()
        return self.distribution.deterministic_output(out)
