"""HPPO-AT's hyperparameters (paper Table II) and the rsl-rl 5.5.1 configurations of its two levels.

Table II is written in RLlib's terms; in rsl-rl's: "train batch size" 4096 = ``num_steps_per_env`` x the
number of envs (the rollout fragment length 256 is ``num_steps_per_env``, so 16 envs); "SGD mini-batch size"
128 gives ``num_mini_batches`` = 4096 / 128 = 32; "epochs per update" 10 = ``num_learning_epochs``. rsl-rl
clips the value loss with the policy's clip parameter and has no separate "VF clip param" (5.0 in Table II):
``use_clipped_value_loss`` is therefore off, and the value loss is not clipped (see docs when the runner
lands).
"""

from __future__ import annotations

from dataclasses import dataclass

from agcp_mj.checks import check, check_min

MODELS = "agcp_mj.rl.models"
DISTRIBUTIONS = "agcp_mj.rl.distributions"
SCHEDULES = ("fixed", "adaptive", "linear")


@dataclass(frozen=True, kw_only=True)
class PPOCfg:
    """PPO of one level (Table II defaults)."""

    learning_rate: float = 5e-5
    gamma: float = 0.99
    """Discount factor."""
    lam: float = 0.95
    """GAE parameter."""
    clip_param: float = 0.1
    """Clip epsilon."""
    entropy_coef: float = 0.01
    value_loss_coef: float = 0.5
    """VF coefficient."""
    num_learning_epochs: int = 10
    """Epochs per update."""
    train_batch_size: int = 4096
    minibatch_size: int = 128
    """SGD mini-batch size."""
    rollout_fragment_length: int = 256
    """Steps per env per update (rsl-rl's ``num_steps_per_env``)."""
    max_grad_norm: float = 1.0
    """Not in Table II: rsl-rl's default."""
    schedule: str = "fixed"
    """Learning-rate schedule: ``fixed`` (Table II); ``adaptive`` (rsl-rl's, beyond the paper: after each
    minibatch the rate is divided by 1.5 when the policy's KL from the rollout's is above 2 x ``desired_kl``
    and multiplied by 1.5 when below half of it, within [1e-5, 1e-2]); or ``linear`` (beyond the paper, as
    CleanRL's ``anneal_lr``: iteration i of a run of N uses ``learning_rate`` x (1 - i / N))."""
    desired_kl: float = 0.01
    """KL target of the ``adaptive`` schedule."""

    def __post_init__(self) -> None:
        check_min(self, ("learning_rate", "clip_param", "desired_kl"), 0.0, strict=True)
        check(
            self.schedule in SCHEDULES,
            self,
            "schedule",
            f"must be one of {SCHEDULES}, got {self.schedule!r}",
        )
        check_min(self, ("entropy_coef", "value_loss_coef"), 0.0)
        check_min(self, ("num_learning_epochs", "train_batch_size", "minibatch_size", "rollout_fragment_length"), 1)
        check(0.0 < self.gamma <= 1.0, self, "gamma", f"must be in (0, 1], got {self.gamma}")
        check(0.0 <= self.lam <= 1.0, self, "lam", f"must be in [0, 1], got {self.lam}")
        check(
            self.train_batch_size % self.minibatch_size == 0,
            self,
            "minibatch_size",
            f"must divide train_batch_size={self.train_batch_size}, got {self.minibatch_size}",
        )
        check(
            self.train_batch_size % self.rollout_fragment_length == 0,
            self,
            "rollout_fragment_length",
            f"must divide train_batch_size={self.train_batch_size}, got {self.rollout_fragment_length}",
        )

    def rate_at(self, iteration: int, iterations: int) -> float:
        """The learning rate of ``iteration`` (0-based) of a run of ``iterations`` under the ``linear``
        schedule; ``learning_rate`` under the others (``adaptive`` adapts it within updates)."""
        if self.schedule != "linear":
            return self.learning_rate
        return self.learning_rate * max(1.0 - iteration / iterations, 0.0)

    @property
    def num_envs(self) -> int:
        """Envs that give ``train_batch_size`` samples per rollout of ``rollout_fragment_length`` steps."""
        return self.train_batch_size // self.rollout_fragment_length

    def algorithm(self) -> dict:
        """rsl-rl's ``algorithm`` config."""
        return {
            "class_name": "PPO",
            "learning_rate": self.learning_rate,
            "gamma": self.gamma,
            "lam": self.lam,
            "clip_param": self.clip_param,
            "entropy_coef": self.entropy_coef,
            "value_loss_coef": self.value_loss_coef,
            "num_learning_epochs": self.num_learning_epochs,
            "num_mini_batches": self.train_batch_size // self.minibatch_size,
            "max_grad_norm": self.max_grad_norm,
            "use_clipped_value_loss": False,
            "schedule": "adaptive" if self.schedule == "adaptive" else "fixed",  # linear: set by the runner
            "desired_kl": self.desired_kl,
        }


@dataclass(frozen=True, kw_only=True)
class AttentionCfg:
    """The low-level attention network (Table II: AT hidden dim, layers, heads, dropout, multiplier)."""

    hidden: int = 128
    layers: int = 2
    heads: int = 4
    dropout: float = 0.05
    multiplier: int = 2
    """Feed-forward width / hidden ("AT multiplier")."""
    head: str = "flat"
    """Actor head: ``flat`` (Eq. 22) or ``per_candidate`` (permutation-equivariant; beyond the paper)."""

    def __post_init__(self) -> None:
        check_min(self, ("hidden", "layers", "heads", "multiplier"), 1)
        check(self.hidden % self.heads == 0, self, "heads", f"must divide hidden={self.hidden}, got {self.heads}")
        check(0.0 <= self.dropout < 1.0, self, "dropout", f"must be in [0, 1), got {self.dropout}")
        check(
            self.head in ("flat", "per_candidate"),
            self,
            "head",
            f"must be 'flat' or 'per_candidate', got {self.head!r}",
        )

    def model(self, distribution: dict | None = None) -> dict:
        cfg = {"class_name": f"{MODELS}:AttentionModel", "hidden": self.hidden, "layers": self.layers,
               "heads": self.heads, "multiplier": self.multiplier, "dropout": self.dropout, "head": self.head,
               "head_hidden": [self.hidden]}  # fmt: skip
        if distribution is not None:
            cfg["distribution_cfg"] = distribution
        return cfg


@dataclass(frozen=True, kw_only=True)
class HighLevelCfg:
    """The high-level actor-critic (Eq. 18): two fully connected layers, softmax over K, linear critic."""

    hidden: tuple[int, ...] = (128, 128)
    activation: str = "relu"
    kind: str = "mlp"
    """``mlp`` (Eq. 18, on ``high``) or ``gru`` (HPPO-GRU: a GRU of width hidden[0] over ``high_hist``, then a
    layer of hidden[1])."""

    def __post_init__(self) -> None:
        check(
            len(self.hidden) == 2 and min(self.hidden) >= 1,
            self,
            "hidden",
            f"needs two layer widths, got {self.hidden}",
        )
        check(self.kind in ("mlp", "gru"), self, "kind", f"must be 'mlp' or 'gru', got {self.kind!r}")


def high_level_train_cfg(ppo: PPOCfg, net: HighLevelCfg, num_intervals: int) -> dict:
    """rsl-rl config of the high level: a Categorical over K, from observation group ``high`` (MLP) or
    ``high_hist`` (GRU)."""
    if net.kind == "gru":
        model = {"class_name": f"{MODELS}:HistoryGRUModel", "hidden": net.hidden[0], "head_hidden": [net.hidden[1]]}
        group = "high_hist"
    else:
        model = {"class_name": "MLPModel", "hidden_dims": list(net.hidden), "activation": net.activation}
        group = "high"
    categorical = {"class_name": f"{DISTRIBUTIONS}:CategoricalDistribution", "num_categories": num_intervals}
    return {
        "num_steps_per_env": ppo.rollout_fragment_length,
        "save_interval": 50,
        "obs_groups": {"actor": [group], "critic": [group]},
        "algorithm": ppo.algorithm(),
        "actor": {**model, "distribution_cfg": categorical},
        "critic": dict(model),
    }


def low_level_train_cfg(ppo: PPOCfg, net: AttentionCfg, model: str = "attention") -> dict:
    """rsl-rl config of the low level: observation groups ``low`` (+ ``available`` for the mask), a Bernoulli
    per candidate; ``model`` ``attention`` (HPPO-AT) or ``mlp`` (the HPPO baseline: an MLP of the same
    width on the flattened candidates)."""
    bernoulli = {"class_name": f"{DISTRIBUTIONS}:BernoulliDistribution"}
    if model == "attention":
        actor, critic = net.model(bernoulli), net.model()
    elif model == "mlp":
        mlp = {"class_name": f"{MODELS}:MaskedMLPModel", "hidden_dims": [net.hidden, net.hidden], "activation": "relu"}
        actor, critic = {**mlp, "distribution_cfg": bernoulli}, dict(mlp)
    else:
        raise ValueError(f"low-level model must be 'attention' or 'mlp', got {model!r}")
    return {
        "num_steps_per_env": ppo.rollout_fragment_length,
        "save_interval": 50,
        "obs_groups": {"actor": ["low"], "critic": ["low"]},
        "algorithm": ppo.algorithm(),
        "actor": actor,
        "critic": critic,
    }
