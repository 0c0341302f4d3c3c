"""Settings of the rerun recordings."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from agcp_mj.checks import check_min
from agcp_mj.env.config import EnvCfg
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.paths import asset_path
from agcp_mj.scene.config import WorldCfg


@dataclass(frozen=True, kw_only=True)
class ViewCfg:
    """``agcp view``: one live episode recorded for the rerun viewer."""

    out: Path = Path("outputs/view/episode.rrd")
    """The ``.rrd`` file (open it with ``rerun FILE``)."""
    connect: str | None = None
    """Also stream to a running viewer at this gRPC URL (e.g. ``rerun+http://127.0.0.1:9876/proxy``)."""
    traces: Path | None = None
    """Replay a trace episode (a folder of ``agcp traces record``) instead of simulating live: agents, links,
    metrics and decisions (a trace holds no point clouds, detections or BEV maps); ``world.scene`` must be
    the trace's scene."""
    slots: int = 100
    policy: str = "full-coop"
    """A non-learning policy (``agcp_mj.env.policies.POLICIES``), unless ``checkpoint`` is given."""
    checkpoint: Path | None = None
    """An ``agcp rl train`` run's ``last.pt``: its learner decides (deterministic)."""
    model: Path = field(default_factory=lambda: asset_path("models/perception_attention.pt"))
    device: str = "cpu"
    """Torch device of the detector."""
    seed: int = 0
    decimate: int = 4
    """Log every n-th LiDAR return."""
    score_min: float = 0.3
    """Detections below this score are not drawn."""
    env: EnvCfg = field(default_factory=lambda: EnvCfg(ap_bounds="anchors"))
    world: WorldCfg = field(default_factory=WorldCfg)
    lidar: LidarCfg = field(default_factory=LidarCfg)

    def __post_init__(self) -> None:
        check_min(self, ("slots", "decimate"), 1)
