"""Settings of the benchmarks and of the scene statistics (each prints a table and writes JSON)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from agcp_mj.checks import check, check_min
from agcp_mj.env.config import EnvCfg
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.paths import asset_path
from agcp_mj.perception.config import BevGridCfg, PerceptionCfg
from agcp_mj.rl.config import TrainCfg
from agcp_mj.scene.config import PRESET_NAMES, WorldCfg


@dataclass(frozen=True, kw_only=True)
class EnvBenchCfg:
    """Env benchmark settings."""

    device: str = "cpu"
    """Torch device of the trace replay (``cpu`` or ``cuda``)."""
    envs: tuple[int, ...] = (1, 256, 4096)
    """Numbers of envs replayed together."""
    decisions: int = 30
    """Timed decisions (steps) per env count, after 3 warm-up steps."""
    traces: Path | None = None
    """Trace folder; none: synthetic traces of the default layout."""
    live_slots: int = 10
    """Slots of the live-mode measurement (0: skip it)."""
    live_model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    live_envs: tuple[int, ...] = (1,)
    """Numbers of live worlds stepped together (each slot steps every world)."""
    live_workers: tuple[int, ...] = (0,)
    """Process counts of the live worlds (``ParallelLiveSource``); 0: all in this process (``LiveSource``).
    Every count is timed at every world count."""
    live_profile: bool = False
    """After each live measurement, run as many slots again with per-stage timing (``LiveSource.profile``;
    CUDA synchronized at every stage boundary) and report the milliseconds per world-slot of each stage."""
    live_chunk: int = 16
    """Subsets decoded per batch in live mode (across the worlds of a process; the APs do not depend on it;
    ``LiveSource``'s default; the benchmarks before 2026-12-15 ran with 1)."""
    live_ops: bool = False
    """With ``live_profile``, in one process: also count each stage's torch operator calls per world-slot over
    3 more slots under ``torch.profiler`` (top-level calls: on a GPU, what the stage dispatches and launches)."""
    threads: int = 0
    """torch CPU threads (0: torch's default)."""
    seed: int = 0
    out: Path = Path("outputs/bench/env.json")
    env: EnvCfg = field(default_factory=EnvCfg)
    world: WorldCfg = field(default_factory=WorldCfg)
    """The live worlds (seeds from ``seed``); ``--world.preset`` picks a preset."""

    def __post_init__(self) -> None:
        check_min(self, ("decisions", "live_chunk"), 1)
        check_min(self, ("live_slots",), 0)


@dataclass(frozen=True, kw_only=True)
class LidarBenchCfg:
    """LiDAR benchmark settings."""

    device: str = "cpu"
    """Warp device of the casters: ``cpu`` or ``cuda:0``."""
    worlds: tuple[int, ...] = (1,)
    """Numbers of worlds to scan together (e.g. ``1 64 1024`` on a GPU)."""
    repeats: int = 5
    """Timed repetitions; the median is reported."""
    multiray: bool = True
    """Measure the ``mj_multiRay`` anchor (single world, CPU)."""
    mujoco_warp: bool = True
    """Measure ``mujoco_warp.rays`` with its BVH when mujoco-warp is installed."""
    sweep: bool = False
    """Also time the sector caster at the largest world count over ray tiles (row order, 2 x 16, 4 x 8),
    register caps (auto, 64, 80) and block sizes (128, 256) (``LidarCfg.ray_tile``, ``cuda_max_registers``,
    ``cuda_block_dim``): for tuning on a GPU."""
    warmup_slots: int = 5
    """Slots the world is stepped before the scans (traffic in motion)."""
    seed: int = 0
    world: WorldCfg = field(default_factory=WorldCfg)
    """The scanned world (its seed is replaced by ``seed``); ``--world.preset`` picks a preset."""
    out: Path = Path("outputs/bench/lidar.json")
    lidar: LidarCfg = field(default_factory=LidarCfg)
    """Caster settings (``device`` is overridden by the field above)."""

    def __post_init__(self) -> None:
        check(len(self.worlds) > 0 and min(self.worlds) >= 1, self, "worlds", f"needs counts >= 1, got {self.worlds}")
        check_min(self, ("repeats",), 1)
        check_min(self, ("warmup_slots", "seed"), 0)


@dataclass(frozen=True, kw_only=True)
class PerceptionBenchCfg:
    """Perception timing settings."""

    model: Path | None = None
    """Checkpoint to time; default: an untrained detector of ``arch``."""
    arch: PerceptionCfg = field(default_factory=PerceptionCfg)
    """Architecture of the untrained detector (default: the full config)."""
    device: str = "auto"
    lidar_device: str = "cpu"
    """Warp device of the LiDAR that makes the frame."""
    slots: int = 10
    """Slots simulated before the frame is scanned."""
    repeats: int = 10
    seed: int = 0
    world: WorldCfg = field(default_factory=WorldCfg)
    """The world of the frame (its seed: ``seed``); ``--world.preset`` picks a preset."""
    out: Path = Path("outputs/bench/perception.json")

    def __post_init__(self) -> None:
        check_min(self, ("slots", "repeats"), 1)
        check_min(self, ("seed",), 0)


@dataclass(frozen=True, kw_only=True)
class PhysicsBenchCfg:
    """Physics benchmark settings."""

    slots: int = 100
    """Slots per repetition (one 20 s episode)."""
    repeats: int = 3
    """Repetitions; the median is reported."""
    seed: int = 0
    world: WorldCfg = field(default_factory=WorldCfg)
    """The world measured (its seed is replaced by ``seed``); ``--world.preset`` picks a preset."""
    out: Path = Path("outputs/bench/physics.json")
    """Where the JSON goes."""

    def __post_init__(self) -> None:
        check_min(self, ("slots", "repeats"), 1)


@dataclass(frozen=True, kw_only=True)
class SubsetBenchCfg:
    """Subset-fusion timing settings."""

    model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    mask_ratios: tuple[float, ...] = (0.98, 0.78, 0.0)
    """Operating points timed (each its tau from the model's evaluation)."""
    world_seed: int = 7
    world: WorldCfg = field(default_factory=WorldCfg)
    """The world (its seed: ``world_seed``); ``--world.preset`` picks a preset."""
    slots: int = 3
    """Slots simulated before the timed one."""
    anchor: bool = True
    """Also time the per-subset reference (slow at mask ratio 0: about a minute per operating point on CPU)."""
    device: str = "auto"
    lidar_device: str = "cpu"
    threads: int = 1
    chunk: int = 16
    out: Path = Path("outputs/bench/subsets.json")

    def __post_init__(self) -> None:
        check_min(self, ("slots", "threads", "chunk"), 1)
        check_min(self, ("world_seed",), 0)
        ratios = self.mask_ratios
        check(
            len(ratios) > 0 and all(0.0 <= r < 1.0 for r in ratios),
            self,
            "mask_ratios",
            f"needs ratios in [0, 1), got {ratios}",
        )


@dataclass(frozen=True, kw_only=True)
class TrainBenchCfg:
    """Training-speed benchmark settings."""

    train: TrainCfg = field(default_factory=lambda: TrainCfg(iterations=60, out=Path("outputs/bench/train_run")))
    """The run (resumed if its folder holds one)."""
    tolerance: float = 0.02
    window: int = 5
    policy_every: int = 0
    """Keep and score the policy every this many iterations (0: the training curve only)."""
    policy_traces: Path = field(default_factory=lambda: asset_path("traces/attention_test"))
    """Test traces the checkpoints are scored on (held-out by default)."""
    policy_seeds: int = 5
    policy_envs: int = 8
    out: Path = Path("outputs/bench/train.json")

    def __post_init__(self) -> None:
        check(0.0 < self.tolerance < 1.0, self, "tolerance", f"must lie in (0, 1), got {self.tolerance}")
        check_min(self, ("window", "policy_seeds", "policy_envs"), 1)
        check_min(self, ("policy_every",), 0)


@dataclass(frozen=True, kw_only=True)
class ScenarioStatsCfg:
    """Scene statistics per preset."""

    presets: tuple[str, ...] = PRESET_NAMES
    """Presets to measure."""
    seeds: int = 8
    """World seeds per preset: ``seed`` .. ``seed + seeds - 1``."""
    seed: int = 0
    slots: int = 100
    """Slots simulated per seed (100 = one 20 s episode)."""
    scan_every: int = 1
    """Scan every agent's LiDAR every this many slots."""
    grid: BevGridCfg = field(default_factory=BevGridCfg)
    """The ego's BEV grid."""
    lidar: LidarCfg = field(default_factory=LidarCfg)
    workers: int = 1
    """Jobs (preset, seed) run in parallel processes."""
    out: Path = Path("outputs/scenarios")
    """Folder of the per-job results (``parts/``) and the summary ``scenarios.json``."""
    doc: Path | None = None
    """Also write the markdown page (e.g. ``docs/scenarios.md``)."""
    progress: bool = True

    def __post_init__(self) -> None:
        check_min(self, ("seeds", "slots", "scan_every", "workers"), 1)
        check_min(self, ("seed",), 0)
        for name in self.presets:
            if name not in PRESET_NAMES:
                raise ValueError(f"ScenarioStatsCfg.presets: unknown preset {name!r}; known: {', '.join(PRESET_NAMES)}")


@dataclass(frozen=True, kw_only=True)
class PowerBenchCfg:
    """How much the partner choice can matter on trace sets (``agcp bench power``)."""

    traces: tuple[Path, ...] = field(
        default_factory=lambda: (asset_path("traces/attention"), asset_path("traces/attention_test"))
    )
    """Trace folders to measure."""
    near_best: float = 0.01
    """A subset counts as near the best of its slot within this much AP@0.5."""
    envs: int = 8
    """Replays per operating point for Full-Coop's AP in the decision env (radio draws, constraints)."""
    seed: int = 123
    env: EnvCfg = field(default_factory=EnvCfg)
    """The decision env of Full-Coop's replays (its mask ratio is each operating point's; ``--world.preset
    urban`` sets the preset's env: delivery delay, L_max)."""
    out: Path = Path("outputs/bench/power.json")

    def __post_init__(self) -> None:
        check(len(self.traces) > 0, self, "traces", "needs at least one trace folder")
        check(0.0 <= self.near_best < 1.0, self, "near_best", f"must lie in [0, 1), got {self.near_best}")
        check_min(self, ("envs",), 1)
        check_min(self, ("seed",), 0)
