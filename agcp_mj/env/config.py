"""Configuration of the decision environment (paper Sec. II-D and III-A).

The paper gives no values for SINR_min, Conf_min, B_min and L_max; the defaults below are this testbed's,
chosen so that each constraint binds sometimes on the default expressway (see docs/env.md).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

from agcp_mj.checks import check, check_choices, check_min
from agcp_mj.comm.config import RadioCfg
from agcp_mj.compute.config import ComputeCfg
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.paths import asset_path
from agcp_mj.perception.operating_points import operating_point
from agcp_mj.recording import RecordingCfg
from agcp_mj.scene.config import WorldCfg

AP_BOUNDS = ("subsets", "anchors")


@dataclass(frozen=True, kw_only=True)
class EnvCfg:
    """The two-level decision problem: intervals, episode, constraints C3-C8, reward weights."""

    intervals: tuple[int, ...] = (1, 2, 3, 4, 5)
    """The admissible cooperation update intervals K (slots), the high level's actions."""
    high_level_period: int = 4
    """P: low-level decisions per high-level decision."""
    episode_slots: int = 100
    """Slots per episode (100 x 200 ms = 20 s)."""
    weights: tuple[float, float] = (5.0, 1.0)
    """lambda_AP : lambda_L of the Tchebycheff reward (paper default 5:1), normalised to sum to 1."""
    mask_ratio: float = 0.98
    """Operating point of the senders' threshold tau, named by its mask ratio on held-out data (the trace
    holds tau for each recorded ratio; the paper's two are 0.78 and 0.98)."""
    sinr_min_db: float = 0.0
    """C5: a candidate whose SINR at its fair-share bandwidth is below this is unavailable."""
    conf_min: float = 0.1
    """C6: a candidate whose peak confidence max C_k is below this is unavailable (it sees no vehicle)."""
    b_min_mhz: float = 20.0
    """C7: each partner needs at least this bandwidth; at most floor(B_total,type / B_min) partners of a type
    (the excess, lowest rate first, is dropped)."""
    l_max_s: float = 0.1
    """C8: the ego waits at most this long; a partner whose message would come later is dropped from the
    fusion and the slot's latency is L_max. Also the latency bound of d_L (``agcp_mj.env.reward``). The
    paper gives no value; 0.1 s keeps the expressway tables as they were, 0.25 s (the ``urban`` and
    ``expressway-dense`` presets) admits the paper's 0 % mask-ratio latencies (up to 235 ms)."""
    high_history: int = 8
    """H: the ``high_hist`` observation group holds the high-level state at this episode's last H - 1
    high-level decision points and the current one (zeros before the first; the HPPO-GRU high level reads
    it)."""
    partners: tuple[str, ...] = ("cav", "rsu", "uav")
    """Candidate types the ego may cooperate with (the paper's collaborator types, Table IV: ``cav``;
    ``cav rsu``; ``cav uav``; ``cav rsu uav``): the others are never available."""
    ap_bounds: str = "subsets"
    """Per-slot AP_max / AP_min of d_AP: ``subsets`` = over every subset of the available candidates
    (exact; trace mode, or live mode at 2^C fusions per slot); ``anchors`` = over the ego alone and all
    available candidates (two fusions; fast live mode)."""
    delivery_delay: bool = False
    """Latency costs AP (``agcp_mj.env.delivery``): the fused detections are delivered L_total after the
    slot's scans and scored against where the vehicles are then (the ego's own motion compensated), the AP
    interpolated between the delays ``delays_s`` (live) or those the trace recorded. Off: every message is
    fused as if it arrived at once (the paper's model; the AP at delay 0). On in the ``urban`` and
    ``expressway-dense`` presets (``agcp_mj.presets.ENV_PRESETS``)."""
    delays_s: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3)
    """Live mode and recording: the delivery delays (s, ascending, from 0, whole physics steps) at which each
    subset's AP is computed; traces record them (a trace replays its own)."""
    observe_novelty: bool = False
    """The low-level state's G gains, per candidate, D_n = 4 entries of what it detects that the ego does not
    (``agcp_mj.perception.novelty``), so that a policy can tell a partner that adds vehicles from one that
    sees what the ego sees. Off: the paper's G (confidence summaries only). On in the ``urban`` and
    ``expressway-dense`` presets; traces record it from version 4 (older ones cannot replay it)."""
    merge: str = "features"
    """Live mode and recording: how the ego combines the partners' messages (the same messages and payloads
    either way): ``features``, fused into its feature map by the detector's fusion (Eq. 3, the paper's
    model); ``boxes``, each message decoded into boxes by the shared head in its sender's frame, moved into
    the ego's and merged with the ego's own by NMS (``agcp_mj.perception.boxmerge``: this detector's
    feature fusion loses most vehicles only a partner sees). ``boxes`` in the ``urban`` and
    ``expressway-dense`` presets. A trace replays what it was recorded with (its ``merge``)."""
    pose_error_m: float = 0.0
    """Live mode and recording: standard deviation of the error of each partner's position (x and y) as the
    ego knows it when it moves the partner's features (or boxes) into its frame (0: exact poses, the paper's model;
    V2XSet's noisy setting, and the ``urban`` and ``expressway-dense`` presets: 0.2 m). Drawn per slot and
    partner from the episode's seed (the same in every batching). A trace replays the errors it was recorded
    with (its ``pose_error``)."""
    pose_error_deg: float = 0.0
    """Live mode and recording: standard deviation of the error of each partner's yaw as the ego knows it
    (V2XSet and the new presets: 0.2)."""
    radio: RadioCfg = field(default_factory=RadioCfg)
    compute: ComputeCfg = field(default_factory=ComputeCfg)

    def __post_init__(self) -> None:
        check(
            len(self.intervals) > 0 and all(k >= 1 for k in self.intervals),
            self,
            "intervals",
            f"needs positive slot counts, got {self.intervals}",
        )
        check(len(set(self.intervals)) == len(self.intervals), self, "intervals", f"repeats values: {self.intervals}")
        check_min(self, ("pose_error_m", "pose_error_deg"), 0)
        check(self.merge in ("features", "boxes"), self, "merge", f"must be 'features' or 'boxes', got {self.merge!r}")
        d = self.delays_s
        check(
            len(d) > 0 and d[0] == 0.0 and all(b > a for a, b in itertools.pairwise(d)),
            self,
            "delays_s",
            f"needs ascending delays starting at 0, got {d}",
        )
        check_min(self, ("high_level_period", "episode_slots", "high_history"), 1)
        check(
            len(self.weights) == 2 and min(self.weights) >= 0 and sum(self.weights) > 0,
            self,
            "weights",
            f"needs two non-negative weights, not both 0, got {self.weights}",
        )
        check(0.0 <= self.mask_ratio <= 1.0, self, "mask_ratio", f"must be in [0, 1], got {self.mask_ratio}")
        check_min(self, ("conf_min", "b_min_mhz"), 0.0)
        check_min(self, ("l_max_s",), 0.0, strict=True)
        check(
            len(self.partners) > 0 and set(self.partners) <= {"cav", "rsu", "uav"},
            self,
            "partners",
            f"must name some of cav, rsu, uav, got {self.partners}",
        )
        check(self.ap_bounds in AP_BOUNDS, self, "ap_bounds", f"must be one of {AP_BOUNDS}, got {self.ap_bounds!r}")

    @property
    def lambdas(self) -> tuple[float, float]:
        """(lambda_AP, lambda_L), normalised to sum to 1."""
        total = sum(self.weights)
        return self.weights[0] / total, self.weights[1] / total


POLICIES = ("no-coop", "full-coop", "frequent-random", "infrequent-random", "all-random", "fix-all")
ORACLE = "oracle"
"""The hindsight ceiling (``agcp_mj.env.policies.OraclePolicy``): not one of the paper's policies."""
NOVELTY_RULE = "novelty-rule"
"""Every slot, the candidates that see a vehicle the ego does not (``agcp_mj.env.policies.NoveltyRulePolicy``;
needs ``EnvCfg.observe_novelty``): not one of the paper's policies, the simplest one that reads the state."""


@dataclass(frozen=True, kw_only=True)
class TraceGenCfg(RecordingCfg):
    """Trace recording (``agcp traces record``): per slot of each episode's world the AP of every partner
    subset at every operating point (``agcp_mj.recording``: resumable, seeded, parallel)."""

    out: Path = Path("outputs/traces/attention")
    """Folder of ``episode_<seed>.npz`` files and ``meta.json``."""
    episodes: int = 2
    model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    """Perception checkpoint (its held-out evaluation gives tau for each mask ratio)."""
    slots: int = 120
    """Slots recorded per episode (>= the env's episode length; replays draw windows from them)."""
    mask_ratios: tuple[float, ...] = (0.0, 0.78, 0.98)
    """Operating points of tau (named by held-out mask ratio)."""
    device: str = "auto"
    """Torch device of the perception model."""
    chunk: int = 16
    """Subsets decoded per batch (bounds memory; the APs do not depend on it)."""
    threads: int = 1
    """torch CPU threads per process."""
    env: EnvCfg = field(default_factory=EnvCfg)
    """Radio and compute ranges of the recorded run's parameters (stored for exact replays)."""

    RUN_ONLY = (*RecordingCfg.RUN_ONLY, "chunk")

    def __post_init__(self) -> None:
        super().__post_init__()
        check_min(self, ("slots", "chunk", "threads"), 1)
        if operating_point(self.mask_ratios, self.env.mask_ratio) is None:
            raise ValueError(
                f"TraceGenCfg: the recording env's mask_ratio {self.env.mask_ratio} must be one of mask_ratios "
                f"{self.mask_ratios} (pass --env.mask-ratio with one of them)"
            )


@dataclass(frozen=True, kw_only=True)
class TraceSuiteCfg:
    """The benchmark's trace sets (``agcp traces suite``): for each preset and fusion a training set
    ``<preset>_<fusion>`` and a held-out set ``<preset>_<fusion>_test`` under ``out``, each an ``agcp traces
    record`` of the preset's world and env with the preset's detector of that fusion from ``models``
    (``<models>/<stem>_<fusion>.pt``, ``agcp_mj.presets.PRESET_MODELS``). Held-out sets first
    (they are what a table is scored on); resumable like every recording (rerun to go on)."""

    out: Path = Path("outputs/traces/benchmark")
    models: Path = field(default_factory=lambda: asset_path("models"))
    """Folder holding the presets' detectors (the urban and dense presets':
    ``perception_mixed_axis_attention.pt`` and ``perception_mixed_axis_max.pt``)."""
    presets: tuple[str, ...] = ("urban", "expressway-dense")
    fusions: tuple[str, ...] = ("attention", "max")
    train_episodes: tuple[int, ...] = (16, 8)
    """Training worlds of each preset (in the order of ``presets``)."""
    test_episodes: tuple[int, ...] = (8, 4)
    """Held-out worlds of each preset."""
    train_seed: int = 1000
    """World seed of the first training episode (episode e: seed + e)."""
    test_seed: int = 2000
    """World seed of the first held-out episode."""
    slots: int = 120
    device: str = "auto"
    lidar: LidarCfg = field(default_factory=LidarCfg)
    workers: int = 1
    threads: int = 1
    progress: bool = True

    def __post_init__(self) -> None:
        from agcp_mj.scene.config import PRESET_NAMES

        check_choices(self, "presets", PRESET_NAMES)
        check_choices(self, "fusions", ("attention", "max"))
        for name in ("train_episodes", "test_episodes"):
            n = getattr(self, name)
            check(len(n) == len(self.presets), self, name, f"needs one count per preset ({len(self.presets)}), got {n}")
            check(all(k >= 0 for k in n), self, name, f"counts must be >= 0, got {n}")
        check_min(self, ("train_seed", "test_seed"), 0)
        check_min(self, ("slots", "workers", "threads"), 1)
        check(self.train_seed + max(self.train_episodes, default=0) <= self.test_seed
              or self.test_seed + max(self.test_episodes, default=0) <= self.train_seed,
              self, "test_seed", "the training and held-out worlds overlap")  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class TraceMergeCfg:
    """Trace sets of the same episodes recorded at different operating points, merged (``agcp traces merge``)."""

    sets: tuple[Path, ...]
    """Trace folders holding the same episode files (e.g. one recorded at 0.78 and 0.98, one at 0)."""
    out: Path
    """Folder of the merged episodes and ``meta.json`` (the sources' folders and ``meta.json`` files)."""
    conf_atol: float = 1e-3
    """Tolerance of the confidence summaries (sets recorded on two devices round differently)."""

    def __post_init__(self) -> None:
        if len(self.sets) < 2:
            raise ValueError(f"TraceMergeCfg.sets: needs at least two trace folders, got {len(self.sets)}")
        if self.out.resolve() in {s.resolve() for s in self.sets}:
            raise ValueError(f"TraceMergeCfg.out: {self.out} is one of the sets; write the merge elsewhere")


@dataclass(frozen=True, kw_only=True)
class DemoCfg:
    """One episode of the full scene on the shipped defaults."""

    world: WorldCfg = field(default_factory=WorldCfg)
    slots: int = 100
    """Decision slots to simulate (100 x 200 ms = one 20 s episode)."""
    out: Path | None = None
    """Folder for ``summary.json`` and the resolved ``config.json``; nothing is written when omitted."""
    progress: bool = True
    """Show a progress bar."""
    lidar_every: int = 5
    """Scan every agent's LiDAR every this many slots (0: no LiDAR)."""
    lidar: LidarCfg = field(default_factory=LidarCfg)
    near_ego_m: float = 100.0
    """Vehicles within this distance of the ego count for the visibility summary."""
    decisions: bool = True
    """Run the decision environment live: every slot every agent's LiDAR, the perception model (encode,
    messages at tau, fusion of the chosen partners, AP against the ground truth), radio and compute latency,
    the Tchebycheff reward, with ``policy`` choosing the interval and partners."""
    policy: str = "full-coop"
    """A non-learning policy of ``agcp_mj.env.policies.POLICIES``."""
    model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    """Perception checkpoint (its held-out evaluation gives tau for the mask ratio)."""
    env: EnvCfg = field(default_factory=lambda: EnvCfg(ap_bounds="anchors"))
    """Decision problem settings; ``anchors`` bounds need two fusions per slot instead of 2^C."""
    report_every: int = 10
    """Print AP, latency and Tchebycheff distance averaged over this many slots."""

    def __post_init__(self) -> None:
        check_min(self, ("slots", "report_every"), 1)
        check_min(self, ("lidar_every",), 0)
        if self.policy not in POLICIES:
            raise ValueError(f"DemoCfg.policy: unknown policy {self.policy!r}; known: {', '.join(POLICIES)}")
