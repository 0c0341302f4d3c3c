"""Reinforcement learning on the decision environment: discrete action distributions for rsl-rl (more to
come with issue 7: the two-level attention actor-critic, the hierarchical runner, baselines)."""

from agcp_mj.rl.distributions import MASK_LOGIT, BernoulliDistribution, CategoricalDistribution

__all__ = ["MASK_LOGIT", "BernoulliDistribution", "CategoricalDistribution"]
