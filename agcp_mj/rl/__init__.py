"""Reinforcement learning on the decision environment: discrete action distributions for rsl-rl, the
low-level attention actor-critic (Eqs. 19-22) and its MLP counterpart, Table II configurations of both
levels, the hierarchical runner (two rsl-rl PPOs, semi-Markov advantages), the paper's baselines, training,
evaluation, export and the reproduction of its tables (docs/rl.md)."""

from agcp_mj.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(
    __name__,
    {
        "agcp_mj.rl.distributions": (
            "MASK_LOGIT",
            "BernoulliDistribution",
            "CategoricalDistribution",
        ),
        "agcp_mj.rl.models": (
            "AttentionModel",
            "MaskedMLPModel",
        ),
    },
)
