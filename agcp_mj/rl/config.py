"""HPPO-AT's hyperparameters (paper Table II) and the rsl-rl 5.5.1 configurations of its two levels.

Table II is written in RLlib's terms; in rsl-rl's: "train batch size" 4096 = ``num_steps_per_env`` x the
number of envs (the rollout fragment length 256 is ``num_steps_per_env``, so 16 envs); "SGD mini-batch size"
128 gives ``num_mini_batches`` = 4096 / 128 = 32; "epochs per update" 10 = ``num_learning_epochs``. rsl-rl
clips the value loss with the policy's clip parameter and has no separate "VF clip param" (5.0 in Table II):
``use_clipped_value_loss`` is therefore off, and the value loss is not clipped (see docs when the runner
lands).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from agcp_mj.agents import AGENT_NAMES
from agcp_mj.checks import check, check_min
from agcp_mj.env.config import NOVELTY_RULE, ORACLE, POLICIES, EnvCfg
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.paths import asset_path
from agcp_mj.scene.config import WorldCfg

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


OFF_POLICY_ALGOS = ("hdqn", "hsac", "hddpg", "htd3")


@dataclass(frozen=True, kw_only=True)
class OffPolicyCfg:
    """Both levels of an off-policy hierarchical learner. One iteration = ``steps`` decisions of each of
    ``num_envs`` envs (PPO's 256 x 16 = 4,096 decisions: the same budget per iteration)."""

    algo: str = "hdqn"
    num_envs: int = 16
    steps: int = 256
    buffer_size: int = 100_000
    high_buffer_size: int = 25_000
    batch_size: int = 128
    learning_rate: float = 3e-4
    gamma: float = 0.99
    hidden: tuple[int, ...] = (256, 256)
    updates_per_step: int = 1
    """Gradient steps per level after each env step (once ``warmup`` transitions are stored)."""
    warmup: int = 1_000
    target_update: int = 500
    """HDQN: gradient steps between hard target-network updates (the actor-critics average theirs)."""
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay: int = 50_000
    """Decisions (over all envs) over which epsilon falls linearly from eps_start to eps_end."""

    def __post_init__(self) -> None:
        if self.algo not in OFF_POLICY_ALGOS:
            raise ValueError(f"OffPolicyCfg.algo: unknown {self.algo!r}; available: {', '.join(OFF_POLICY_ALGOS)}")
        check_min(self, ("num_envs", "steps", "buffer_size", "high_buffer_size", "batch_size", "eps_decay"), 1)
        check_min(self, ("updates_per_step", "warmup", "target_update"), 0)

    @property
    def learner(self) -> str:
        return self.algo


@dataclass(frozen=True, kw_only=True)
class HppoTrainCfg:
    """Both levels of HPPO-AT (Table II defaults for each)."""

    low: PPOCfg = field(default_factory=PPOCfg)
    high: PPOCfg = field(default_factory=lambda: PPOCfg(train_batch_size=1024, minibatch_size=64))
    """The high level decides about every P x mean(k) slots: fewer samples per rollout."""
    attention: AttentionCfg = field(default_factory=AttentionCfg)
    high_net: HighLevelCfg = field(default_factory=HighLevelCfg)
    low_model: str = "attention"
    """``attention`` (HPPO-AT) or ``mlp`` (the HPPO baseline)."""
    objective: str = "ppo"
    """``ppo`` (clipped surrogate) or ``vtrace`` (IMPALA's V-trace actor-critic: HIMPALA)."""
    fix_interval: int | None = None
    """An index into ``EnvCfg.intervals``: the high level is not learned and always picks it (the paper's
    Fix-Frequency ablation: a learned low level under a fixed update interval)."""

    def __post_init__(self) -> None:
        if self.objective not in ("ppo", "vtrace"):
            raise ValueError(f"HppoTrainCfg.objective: must be 'ppo' or 'vtrace', got {self.objective!r}")
        if self.low_model not in ("attention", "mlp"):
            raise ValueError(f"HppoTrainCfg.low_model: must be 'attention' or 'mlp', got {self.low_model!r}")

    @property
    def num_envs(self) -> int:
        """Envs of one rollout (the low level's Table II batch)."""
        return self.low.num_envs

    @property
    def learner(self) -> str:
        """The method's name (``agcp rl train --algo``)."""
        if self.objective == "vtrace":
            return "himpala"
        if self.fix_interval is not None:
            return "fix-frequency"
        if self.high_net.kind == "gru":
            return "hppo-gru"
        return "hppo" if self.low_model == "mlp" else "hppo-at"


ALGOS = ("hppo-at", "hppo", "hppo-gru", "fix-frequency", "himpala", *OFF_POLICY_ALGOS)
"""HPPO-AT; HPPO (MLP low level, no attention); HPPO-GRU (GRU high level, MLP low level); Fix-Frequency
(HPPO-AT's low level, a fixed interval); HIMPALA (MLPs at both levels, V-trace, ``agcp_mj.rl.impala``);
the off-policy learners of ``agcp_mj.rl.offpolicy`` (HDQN, HSAC, HDDPG, HTD3)."""


@dataclass(frozen=True, kw_only=True)
class LiveTrainCfg:
    """Live mode of ``agcp rl train``: every env is a live world (``agcp_mj.env.live.LiveSource``: world seeds
    ``seed, seed + 1, ...``, a new one at each reset). A slot costs the whole pipeline: about 1 s of one
    world on the 2-core CPU with ``--env.ap-bounds anchors`` (``docs/PERFORMANCE.md``; the default
    ``subsets`` bounds fuse every subset of the available partners), so Table II's 4,096 decisions of 1-5
    slots per iteration take hours there; put the model and LiDAR on the GPU (``--live.device cuda
    --live.lidar.device cuda:0``) or train on smaller batches (``--hppo.low.train-batch-size``)."""

    model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    """Perception checkpoint (its held-out evaluation gives tau for ``--env.mask-ratio``)."""
    device: str = "cpu"
    """Torch device of the perception model (``cuda`` on a GPU machine)."""
    world: WorldCfg = field(default_factory=WorldCfg)
    lidar: LidarCfg = field(default_factory=LidarCfg)
    chunk: int = 16
    """Subsets fused per batch for the AP bounds."""
    workers: int = 0
    """Processes stepping the worlds (``agcp_mj.env.live_parallel``, each with its copy of the model and
    ``threads`` torch threads); 0: all worlds in the training process."""
    threads: int = 1
    """torch threads of each worker process."""

    def __post_init__(self) -> None:
        check_min(self, ("chunk", "threads"), 1)
        check_min(self, ("workers",), 0)


@dataclass(frozen=True, kw_only=True)
class TrainCfg:
    """One training run of a hierarchical learner on traces (or live worlds)."""

    algo: str = "hppo-at"
    """Learner (``ALGOS``): ``hppo-at``, ``hppo``, ``hppo-gru``, ``fix-frequency``, ``himpala``, ``hdqn``,
    ``hsac``, ``hddpg`` or ``htd3``."""
    mode: str = "trace"
    """``trace`` (replay ``traces``) or ``live`` (live worlds, ``live``; the learner on the CPU)."""
    traces: Path = field(default_factory=lambda: asset_path("traces/attention"))
    """Folder of trace episodes (``agcp traces record``); trace mode."""
    live: LiveTrainCfg = field(default_factory=LiveTrainCfg)
    out: Path = Path("outputs/train/hppo-at")
    iterations: int = 100
    seed: int = 0
    device: str = "cpu"
    threads: int = 0
    """torch CPU threads (0: torch's default)."""
    checkpoint_every: int = 10
    keep_every: int = 0
    """Also keep the checkpoint after every ``keep_every`` iterations as ``it_NNNN.pt`` (N iterations done;
    0: none), e.g. to evaluate the policy along the training (``agcp bench train --policy-every``)."""
    env: EnvCfg = field(default_factory=EnvCfg)
    hppo: HppoTrainCfg = field(default_factory=HppoTrainCfg)
    offpolicy: OffPolicyCfg = field(default_factory=OffPolicyCfg)
    """The off-policy learners' settings (their ``algo`` is set from ``algo``)."""
    progress: bool = True
    allow_changed: bool = False
    """Resume a run in ``out`` even where these settings differ from the run's (named when refused)."""

    RUN_ONLY = ("out", "iterations", "threads", "checkpoint_every", "keep_every", "progress", "allow_changed")
    """Settings a resumed run may change."""

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"TrainCfg.algo: unknown learner {self.algo!r}; available: {', '.join(ALGOS)}")
        check_min(self, ("iterations", "checkpoint_every"), 1)
        check_min(self, ("seed", "threads", "keep_every"), 0)
        check(self.mode in ("trace", "live"), self, "mode", f"must be 'trace' or 'live', got {self.mode!r}")
        check(
            self.mode == "trace" or self.device == "cpu",
            self,
            "device",
            f"live mode trains on the CPU (its decision tensors live there), got {self.device!r}; "
            "put the perception model on the GPU with --live.device cuda",
        )


@dataclass(frozen=True, kw_only=True)
class EvalCfg:
    """Evaluation of policies on traces."""

    traces: Path = field(default_factory=lambda: asset_path("traces/attention_test"))
    """Trace folder to replay (by default the shipped held-out worlds)."""
    checkpoint: Path | None = None
    """An ``agcp rl train`` run's ``last.pt`` (HPPO-AT, HPPO or Fix-Frequency); none: only the non-learning
    policies."""
    policies: tuple[str, ...] = (*POLICIES, ORACLE)
    """Non-learning policies (``POLICIES``), ``oracle``, the best decision of each slot in hindsight
    (``agcp_mj.env.policies.OraclePolicy``), and ``novelty-rule`` (``NoveltyRulePolicy``; needs an env that
    observes the novelty summary)."""
    envs: int = 8
    """Replays (one episode each) per policy."""
    seed: int = 123
    """Seed of the episode windows and radio / compute draws (the same for every policy)."""
    env: EnvCfg = field(default_factory=EnvCfg)
    out: Path | None = None
    """JSON file for the results."""

    def __post_init__(self) -> None:
        check_min(self, ("envs",), 1)
        check_min(self, ("seed",), 0)
        known = (*POLICIES, ORACLE, NOVELTY_RULE)
        unknown = [p for p in self.policies if p not in known]
        check(not unknown, self, "policies", f"unknown {unknown}; known: {', '.join(known)}")


@dataclass(frozen=True, kw_only=True)
class ExportCfg:
    """Export of an ``agcp rl train`` checkpoint."""

    checkpoint: Path
    """``last.pt`` of an ``agcp rl train`` run."""
    traces: Path | None = None
    """Trace folder for the example observations (shapes only); none: the run's own (its config.json)."""
    out: Path | None = None
    """Output folder; none: ``export/`` next to the checkpoint."""
    onnx: bool = True


ALL_TYPES = AGENT_NAMES
"""Every agent type: the partners of a row that restricts none."""


@dataclass(frozen=True, kw_only=True)
class ReproduceCfg:
    """The paper's evaluation (``agcp rl reproduce``)."""

    traces: Path = field(default_factory=lambda: asset_path("traces/attention"))
    """Training traces of the attention model."""
    test_traces: Path | None = None
    """Held-out traces; none: the folder next to ``traces`` named ``<name>_test``."""
    max_traces: Path | None = None
    """Max-fusion training traces (NoFusionAT); none: the folder next to ``traces`` named as it with
    ``attention`` replaced by ``max`` (``max`` if its name lacks it; rows skipped if absent)."""
    max_test_traces: Path | None = None
    """Max-fusion held-out traces; none: that folder's name with ``_test``."""
    out: Path = Path("outputs/reproduce")
    results: Path = Path("outputs/reproduce/RESULTS.md")
    """The report; its figures go to ``<results folder>/results/``."""
    tables: tuple[str, ...] = ("III", "IV", "V")
    mask_ratios: tuple[float, ...] = (0.98, 0.78)
    """Operating points of Tables III and V (the paper's high and medium compression)."""
    learners: tuple[str, ...] = ("hdqn", "himpala", "hsac", "hddpg", "htd3", "hppo-at", "hppo-gru", "hppo")
    """Learned rows of Table III (the paper's order)."""
    iterations: int = 40
    """Training iterations per run (4,096 low-level decisions each)."""
    train_seeds: tuple[int, ...] = (0,)
    eval_seeds: int = 5
    envs: int = 8
    """Test episodes per evaluation seed."""
    rows: tuple[str, ...] = ()
    """Only these rows of the tables (by label, e.g. ``"weights 1:1"`` or ``hppo-at``; all when empty): to
    split the trainings between machines, or to add one row."""
    workers: int = 1
    """Trainings run at once (processes)."""
    threads: int = 0
    """torch CPU threads per training process (0: torch's default)."""
    device: str = "cpu"
    env: EnvCfg = field(default_factory=EnvCfg)
    hppo: HppoTrainCfg = field(default_factory=HppoTrainCfg)
    offpolicy: OffPolicyCfg = field(default_factory=OffPolicyCfg)
    """Settings of the off-policy learners (HDQN, HSAC, HDDPG, HTD3)."""
    progress: bool = True

    def __post_init__(self) -> None:
        check_min(self, ("iterations", "eval_seeds", "envs", "workers"), 1)
        check_min(self, ("threads",), 0)
        unknown = set(self.tables) - {"III", "IV", "V"}
        if unknown:
            raise ValueError(f"ReproduceCfg.tables: unknown {sorted(unknown)}; available: III, IV, V")
        if not self.train_seeds:
            raise ValueError("ReproduceCfg.train_seeds: needs at least one seed")

    def folder(self, fusion: str, test: bool) -> Path:
        explicit = {("attention", False): self.traces, ("attention", True): self.test_traces,
                    ("max", False): self.max_traces, ("max", True): self.max_test_traces}[(fusion, test)]  # fmt: skip
        if explicit is not None:
            return explicit
        name = self.traces.name
        if fusion == "max":  # attention -> max, urban_attention -> urban_max (``agcp traces suite``)
            name = name.replace("attention", "max") if "attention" in name else "max"
        return self.traces.parent / (f"{name}_test" if test else name)
