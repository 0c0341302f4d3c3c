"""Settings of the batched Warp LiDAR caster."""

from __future__ import annotations

from dataclasses import dataclass, field

from agcp_mj.agents import PerAgent, per_agent
from agcp_mj.checks import check


@dataclass(frozen=True, kw_only=True)
class LidarCfg:
    """The batched Warp LiDAR caster (agcp_mj.lidar).

    Intensity model: a return's intensity is ``rho_g * |cos(incidence)|``, with the per-geom reflectivity
    ``rho_g = 0.05 + 0.9 * luminance(rgba)`` (Rec. 709 luma of the geom's material colour, or of its own
    rgba without a material): bright paint and concrete return more than asphalt and tyres, grazing hits
    less than head-on ones. Range independent, like the calibrated reflectivity channel of current sensors.
    """

    device: str = "cpu"
    """Warp device: ``cpu`` or ``cuda:N``."""
    pattern: PerAgent[str] = field(default_factory=lambda: per_agent("lidar_pattern"))
    """Scan pattern of each agent type's sensors (a preset of ``agcp_mj.lidar.patterns.PATTERNS``; a UAV's
    site's z axis points down)."""
    geom_groups: tuple[int, ...] = (0, 1, 2)
    """Geom groups the sensors see: static structure, agents, road surfaces (not markings, group 3)."""
    frame: str = "sensor"
    """Frame of the returned points: ``sensor`` (the LiDAR site) or ``world``."""
    accel: str = "sectors"
    """Scan acceleration. ``sectors``: per sensor and azimuth sector, a list of the geoms whose bounding
    sphere the sector sees, sorted by nearest possible distance, built each scan (a ray stops at the first
    candidate farther than its best hit). ``bvh``: every ray traverses the world's BVH. Segment queries
    always use the BVH."""
    azimuth_sectors: int = 64
    """Number of azimuth sectors per sensor (``accel="sectors"``)."""
    sector_capacity: int = 96
    """Geoms a sector's list holds: the nearest ones; a ray whose best hit lies beyond the nearest dropped
    candidate is finished by the BVH (results stay exact)."""
    ray_tile: tuple[int, int] = (2, 16)
    """(channels, azimuth steps) of the ray tiles that consecutive threads walk: on a GPU a warp of 32
    threads then shares one sector list (16 steps = one of 64 sectors of 1024 steps). A pattern whose
    channels or steps the tile does not divide is walked row by row. No effect on the results."""
    cuda_block_dim: int = 128
    """Threads per block of the scan launches (CUDA; on the CPU Warp runs one thread per block). 128 was
    the fastest of 128 / 256 on an H100 (``agcp bench lidar --sweep``, docs/PERFORMANCE.md)."""
    cuda_max_registers: int = 64
    """Register cap per thread of the sector scan kernel on CUDA (0: the compiler's choice, 88 on sm_90).
    64 puts more threads in flight; it was the fastest of auto / 64 / 80 on an H100 (``--sweep``)."""
    range_noise_std_m: float = 0.0
    """Standard deviation of Gaussian range noise (0: exact geometry)."""
    dropout_prob: float = 0.0
    """Probability that a return is dropped."""

    def pattern_of(self, agent_type: str) -> str:
        """The scan pattern of an agent type (a name of ``agcp_mj.agents.AGENT_TYPES``)."""
        return self.pattern[agent_type]

    def __post_init__(self) -> None:
        check(
            self.device == "cpu" or self.device.startswith("cuda"),
            self,
            "device",
            f"must be 'cpu' or 'cuda:N', got {self.device!r}",
        )
        check(self.frame in ("sensor", "world"), self, "frame", f"must be 'sensor' or 'world', got {self.frame!r}")
        check(
            len(self.geom_groups) > 0 and all(0 <= g <= 5 for g in self.geom_groups),
            self,
            "geom_groups",
            f"needs groups in 0..5, got {self.geom_groups}",
        )
        check(self.accel in ("sectors", "bvh"), self, "accel", f"must be 'sectors' or 'bvh', got {self.accel!r}")
        check(self.azimuth_sectors >= 1, self, "azimuth_sectors", f"must be >= 1, got {self.azimuth_sectors}")
        check(self.sector_capacity >= 1, self, "sector_capacity", f"must be >= 1, got {self.sector_capacity}")
        check(
            len(self.ray_tile) == 2 and min(self.ray_tile) >= 1,
            self,
            "ray_tile",
            f"must be two positive ints (channels, steps), got {self.ray_tile}",
        )
        check(
            1 <= self.cuda_block_dim <= 1024, self, "cuda_block_dim", f"must be in 1..1024, got {self.cuda_block_dim}"
        )
        check(self.cuda_max_registers >= 0, self, "cuda_max_registers", f"must be >= 0, got {self.cuda_max_registers}")
        check(self.range_noise_std_m >= 0, self, "range_noise_std_m", f"must be >= 0, got {self.range_noise_std_m}")
        check(0.0 <= self.dropout_prob < 1.0, self, "dropout_prob", f"must be in [0, 1), got {self.dropout_prob}")
