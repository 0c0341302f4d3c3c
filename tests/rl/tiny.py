"""The smallest HPPO configuration the learning tests train with (seconds per iteration on a CPU)."""

from agcp_mj.rl.config import AttentionCfg, HppoTrainCfg, PPOCfg

TINY = HppoTrainCfg(
    low=PPOCfg(train_batch_size=64, minibatch_size=16, rollout_fragment_length=16),
    high=PPOCfg(train_batch_size=16, minibatch_size=4, rollout_fragment_length=4),
    attention=AttentionCfg(hidden=16, heads=2, layers=1),
)
"""4 envs x 16 low-level decisions per iteration, a one-block attention network of width 16."""
