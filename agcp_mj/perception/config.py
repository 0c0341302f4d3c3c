"""Settings of the detector and of its commands: BEV grid, architecture, dataset recording, training,
evaluation and the whole pipeline."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from agcp_mj.checks import check, check_choices, check_min
from agcp_mj.paths import asset_path
from agcp_mj.recording import RecordingCfg
from agcp_mj.scene.config import PRESET_NAMES

HEIGHTS = ("sensor", "ground")
"""Where the detector measures point and box heights from (``PerceptionCfg.heights``)."""
YAW_ENCODINGS = ("direction", "axis")
"""What the head regresses of a box's yaw (``PerceptionCfg.yaw``)."""


@dataclass(frozen=True, kw_only=True)
class BevGridCfg:
    """The BEV grid of the detector, in the ego frame (x forward, y left, z up).

    Defaults are the paper's: x in [-140.8, 140.8], y in [-40, 40], z in [-3, 1] m, 0.4 m pillars, i.e. a
    704 x 200 canvas."""

    x_range_m: tuple[float, float] = (-140.8, 140.8)
    """Longitudinal extent."""
    y_range_m: tuple[float, float] = (-40.0, 40.0)
    """Lateral extent."""
    z_range_m: tuple[float, float] = (-3.0, 1.0)
    """Height extent relative to the ego's LiDAR-ground frame."""
    pillar_m: float = 0.4
    """Pillar (cell) edge length."""

    def __post_init__(self) -> None:
        for name in ("x_range_m", "y_range_m", "z_range_m"):
            lo, hi = getattr(self, name)
            check(hi > lo, self, name, f"needs low < high, got {(lo, hi)}")
        check(self.pillar_m > 0, self, "pillar_m", f"must be > 0, got {self.pillar_m}")
        for name in ("x_range_m", "y_range_m"):
            lo, hi = getattr(self, name)
            cells = (hi - lo) / self.pillar_m
            check(
                abs(cells - round(cells)) < 1e-6,
                self,
                name,
                f"extent {hi - lo} m is not a whole number of {self.pillar_m} m pillars",
            )

    @property
    def nx(self) -> int:
        return round((self.x_range_m[1] - self.x_range_m[0]) / self.pillar_m)

    @property
    def ny(self) -> int:
        return round((self.y_range_m[1] - self.y_range_m[0]) / self.pillar_m)


@dataclass(frozen=True, kw_only=True)
class PerceptionCfg:
    """Detector architecture (defaults: the paper's grid and D = 64 channels)."""

    grid: BevGridCfg = field(default_factory=BevGridCfg)
    channels: int = 64
    """Pillar feature width."""
    widths: tuple[int, ...] = (64, 128, 256)
    """Backbone stage widths."""
    depth: int = 2
    """Convolutions per backbone stage."""
    up_channels: int = 64
    """Channels of each stage upsampled to stride 2 (concatenated before the neck)."""
    features: int = 64
    """D: channels of the BEV feature map F (pillar resolution) that senders mask and transmit."""
    fusion: str = "attention"
    """``attention`` (Eq. 3) or ``max`` (the NoFusionAT ablation)."""
    heads: int = 4
    """Attention heads."""
    heights: str = "ground"
    """Where point and box heights are measured from: ``ground`` (the ground below the agent, z = 0 of the
    world, so every agent type sees the road at 0 and vehicles in ``GROUND_Z_RANGE_M``; scenes must have their
    road at z = 0, as the shipped one does) or ``sensor`` (the agent's LiDAR: the road lies 1.6 m below a CAV
    and 30-80 m below a UAV, which the UAV's detector cannot learn, docs/perception.md; the shipped
    checkpoints, trained before this setting). Frames are made to match by
    ``agcp_mj.perception.samples.episode_frames``."""

    yaw: str = "direction"
    """What the head regresses of a box's yaw: ``direction`` (sin, cos of yaw: front and back told apart; the
    shipped checkpoints) or ``axis`` (sin, cos of twice the yaw: the box's long axis, decoded to (-90, 90]
    degrees). A box and its 180-degree twin are the same box to BEV IoU and AP, but not to ``direction``'s
    targets: where nothing in the points tells front from back (a vehicle seen at any heading, as the frame
    turns of training show it), their L1 regression is pulled between opposite targets; ``axis`` gives both
    the same one."""

    def __post_init__(self) -> None:
        if self.yaw not in YAW_ENCODINGS:
            raise ValueError(f"PerceptionCfg.yaw: must be one of {YAW_ENCODINGS}, got {self.yaw!r}")
        if self.fusion not in ("attention", "max"):
            raise ValueError(f"PerceptionCfg.fusion: must be 'attention' or 'max', got {self.fusion!r}")
        if min(self.channels, self.up_channels, self.features, self.depth, *self.widths, 1) < 1:
            raise ValueError("PerceptionCfg: channels, up_channels, features, depth and widths must be >= 1")
        if self.heights not in HEIGHTS:
            raise ValueError(f"PerceptionCfg.heights: must be one of {HEIGHTS}, got {self.heights!r}")
        if self.features % self.heads:
            raise ValueError(f"PerceptionCfg.heads: {self.heads} heads do not divide {self.features} features")
        stride = 2 ** len(self.widths)
        if self.grid.nx % stride or self.grid.ny % stride:
            raise ValueError(f"PerceptionCfg.grid: {self.grid.nx} x {self.grid.ny} cells must divide by {stride}")


def _folders(cfg: object, name: str) -> None:
    """Lets a config's tuple-of-folders field be given one folder (as Python callers do)."""
    value = getattr(cfg, name)
    if isinstance(value, (str, Path)):
        object.__setattr__(cfg, name, (Path(value),))
    check(len(getattr(cfg, name)) > 0, cfg, name, "needs at least one folder")


@dataclass(frozen=True, kw_only=True)
class PerceptionTrainCfg:
    """Detector training (``agcp perception train``)."""

    data: tuple[Path, ...] = (Path("outputs/dataset"),)
    """Dataset folders written by ``agcp perception record`` (several: trained on together, e.g. one per
    world preset)."""
    out: Path = Path("outputs/perception")
    """Run folder: config.json, metrics.jsonl, last.pt, model.pt."""
    init: Path | None = None
    """Start from the weights of this checkpoint (e.g. a pretraining run); ignored when resuming."""
    model: PerceptionCfg = field(default_factory=PerceptionCfg)
    device: str = "auto"
    """``cpu``, ``cuda``, ``cuda:N`` or ``auto`` (CUDA when available)."""
    seed: int = 0
    pretrain_steps: int = 2000
    """Single-agent steps."""
    coop_steps: int = 2000
    """Cooperative steps after pretraining."""
    batch_frames: int = 4
    """Frames per step (all agents of each frame are encoded)."""
    lr: float = 2e-3
    weight_decay: float = 1e-2
    grad_clip: float = 10.0
    tau_max: float = 0.5
    """Partners' thresholds are drawn from U(0, tau_max) during cooperative steps."""
    aux_weight: float = 0.5
    """Weight of the single-agent loss during cooperative steps."""
    min_hits: int = 1
    """LiDAR returns a vehicle needs to be a target."""
    balance_types: bool = False
    """Single-agent loss as the mean over agent types of each type's loss, normalised by that type's own
    targets, so that a view with few targets (the one RSU of a world) weighs as much as the CAVs'. Off: one
    loss over every agent's targets, where each type weighs by its share of them (the RSU's ~5 %)."""
    turn_deg: float = 0.0
    """Each agent's level frame of a training frame turned by an angle drawn from U(-turn_deg, turn_deg)
    about its vertical, points and pose together (``samples.turn_frames``): the agents see the same world at
    other headings, so a view whose vehicles mostly cross its frame at one angle (an RSU mounted diagonally
    at a corner, or across the road) is not left with the CAVs' prior of vehicles along x. 0: off (the
    shipped models' recipe)."""
    amp: bool = True
    """bfloat16 autocast on CUDA (ignored on the CPU)."""
    checkpoint_every: int = 250
    log_every: int = 25
    time_limit_s: float = 0.0
    """Stop (after checkpointing) once this much wall time has passed; 0: no limit."""
    stop_at_step: int = 0
    """Stop (after checkpointing) on reaching this step; 0: run to the end. Run again to resume."""
    progress: bool = True

    def __post_init__(self) -> None:
        _folders(self, "data")
        check_min(self, ("batch_frames", "checkpoint_every", "log_every", "min_hits"), 1)
        check_min(
            self, ("pretrain_steps", "coop_steps", "time_limit_s", "stop_at_step", "aux_weight", "weight_decay"), 0
        )
        if not 0.0 <= self.tau_max <= 1.0:
            raise ValueError(f"PerceptionTrainCfg.tau_max: must lie in [0, 1], got {self.tau_max}")
        check(0.0 <= self.turn_deg <= 180.0, self, "turn_deg", f"must lie in [0, 180], got {self.turn_deg}")
        check_min(self, ("lr",), 0, strict=True)

    @property
    def total_steps(self) -> int:
        return self.pretrain_steps + self.coop_steps


@dataclass(frozen=True, kw_only=True)
class DatasetCfg(RecordingCfg):
    """Dataset recording (``agcp perception record``): a frame of every agent's scan every ``frame_every``
    slots of each episode's world (``agcp_mj.recording``: resumable, seeded, parallel)."""

    out: Path = Path("outputs/dataset")
    """Folder of ``episode_<seed>.npz`` files and ``meta.json``."""
    slots_per_episode: int = 100
    """Slots simulated per episode (100 = 20 s)."""
    frame_every: int = 5
    """A frame is recorded every this many slots."""
    grid: BevGridCfg = field(default_factory=BevGridCfg)
    """The ego's BEV grid, for the cooperative ground truth."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_min(self, ("slots_per_episode", "frame_every"), 1)
        check(self.slots_per_episode >= self.frame_every, self, "slots_per_episode",
              f"an episode of {self.slots_per_episode} slots records no frame at one every {self.frame_every} "
              "(lower --frame-every)")  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class PerceptionEvalCfg:
    """Evaluation of a detector checkpoint on held-out episodes (``agcp perception eval``)."""

    model: Path = field(default_factory=lambda: asset_path("models", "perception_attention.pt"))
    """Checkpoint (``model.pt`` of a run or a shipped file; default: the shipped attention model)."""
    data: tuple[Path, ...] = (Path("outputs/dataset_test"),)
    """Held-out dataset folders (episodes made with other seeds than the training set; several: evaluated
    together)."""
    out: Path | None = None
    """Write the results here as JSON (default: print only)."""
    device: str = "auto"
    tau: float = 0.0
    """Threshold of the partner-set table (0: partners send every cell)."""
    taus: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
    """Thresholds of the sweep (all partners)."""
    mask_ratio_targets: tuple[float, ...] = (0.0, 0.78, 0.98)
    """Mask ratios whose tau is found and evaluated (the paper's low / medium / high compression)."""
    min_hits: int = 1
    max_frames: int = 0
    """Evaluate only the first this many frames (0: all)."""
    timing_repeats: int = 10
    timing_only: bool = False
    """Only time encode and fuse on the first frame (no AP)."""
    single_agent: bool = False
    """Only the single-agent AP of each agent type (its own head, against the vehicles it hit)."""
    progress: bool = True

    def __post_init__(self) -> None:
        _folders(self, "data")
        check_min(self, ("min_hits", "timing_repeats"), 1)
        check_min(self, ("max_frames",), 0)
        check(0.0 <= self.tau <= 1.0, self, "tau", f"must lie in [0, 1], got {self.tau}")
        check(all(0.0 <= t <= 1.0 for t in self.taus), self, "taus", f"must lie in [0, 1], got {self.taus}")
        ratios = self.mask_ratio_targets
        check(all(0.0 <= r < 1.0 for r in ratios), self, "mask_ratio_targets", f"must lie in [0, 1), got {ratios}")


@dataclass(frozen=True, kw_only=True)
class PipelineCfg:
    """Datasets, training, evaluation and export of the perception models."""

    root: Path = Path("outputs/perception_pipeline")
    """Working folder (datasets, runs, evaluations)."""
    export: Path = Path("assets/models")
    """Where ``perception_{attention,max}.pt`` (float16) and their evaluations are written."""
    data: DatasetCfg = field(default_factory=lambda: DatasetCfg(episodes=64, workers=8))
    """The training dataset's recording (``--data.episodes``, ``--data.workers``, ``--data.lidar.device
    cuda:0``, ``--data.world.scene`` for your own MJCF scene; its ``out`` and ``grid`` are set by the
    pipeline); the held-out dataset is the same recording of other worlds."""
    presets: tuple[str, ...] = ()
    """World presets (``PRESET_NAMES``) to train on together: each gets training and held-out datasets of its
    own (``dataset_train/<preset>``, ``data.episodes`` / ``test_episodes`` each, ``--data.world`` replaced by
    the preset's world), the models train on all of them, and each is evaluated on each preset's held-out
    set besides all of them together (the model card). Empty: the one world of ``--data.world``."""
    test_episodes: int = 8
    test_seed: int = 100_000
    """World seed of the first held-out episode."""
    seed: int = 0
    """Seed of the trainings."""
    device: str = "auto"
    """Torch device of training and evaluation."""
    model: PerceptionCfg = field(default_factory=PerceptionCfg)
    pretrain_steps: int = 2000
    coop_steps: int = 1500
    batch_frames: int = 4
    balance_types: bool = False
    """``PerceptionTrainCfg.balance_types`` of both stages."""
    turn_deg: float = 0.0
    """``PerceptionTrainCfg.turn_deg`` of both stages."""
    parallel: bool = True
    deadline_s: float = 0.0
    """Stop the trainings (after checkpointing) when this much wall time has passed; 0: no limit."""
    progress: bool = True

    def __post_init__(self) -> None:
        check_min(self, ("test_episodes", "batch_frames"), 1)
        check_choices(self, "presets", PRESET_NAMES)
        check_min(self, ("test_seed", "seed", "pretrain_steps", "coop_steps", "deadline_s"), 0)
