"""Scan patterns of spinning multi-beam LiDARs, in the sensor frame.

A pattern is a table of channel elevations and a number of azimuth steps; ray ``r`` of a pattern is channel
``r // azimuth_steps`` at azimuth step ``r % azimuth_steps``. Its direction in the sensor frame is
``(cos el cos az, cos el sin az, sin el)``: elevation is measured from the sensor's x-y plane towards its
+z axis (the spin axis), azimuth from +x towards +y. The kernels generate directions from these numbers;
no per-ray direction array exists anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VLP32C_ELEVATION_DEG = (
    -25.0,
    -15.639,
    -11.31,
    -8.843,
    -7.254,
    -6.148,
    -5.333,
    -4.667,
    -4.0,
    -3.667,
    -3.333,
    -3.0,
    -2.667,
    -2.333,
    -2.0,
    -1.667,
    -1.333,
    -1.0,
    -0.667,
    -0.333,
    0.0,
    0.333,
    0.667,
    1.0,
    1.333,
    1.667,
    2.333,
    3.333,
    4.667,
    7.0,
    10.333,
    15.0,
)
"""Channel elevations of a Velodyne VLP-32C (data sheet), lowest first."""


@dataclass(frozen=True, kw_only=True)
class ScanPattern:
    """One spinning multi-beam pattern."""

    name: str
    elevation_deg: tuple[float, ...]
    """Elevation of each channel (degrees, towards the sensor's +z)."""
    azimuth_steps: int = 1024
    """Rays per channel per revolution."""
    azimuth_fov_deg: tuple[float, float] = (-180.0, 180.0)
    """Azimuth range [start, end); steps are spread uniformly over it."""
    min_range_m: float = 0.5
    """Returns closer than this are dropped (the sensor's blind zone)."""
    max_range_m: float = 120.0
    """No return beyond this range."""

    def __post_init__(self) -> None:
        if not self.elevation_deg:
            raise ValueError(f"ScanPattern.elevation_deg: pattern {self.name!r} needs at least one channel")
        if any(not -90.0 <= e <= 90.0 for e in self.elevation_deg):
            raise ValueError(f"ScanPattern.elevation_deg: pattern {self.name!r} has elevations outside [-90, 90]")
        if self.azimuth_steps < 1:
            raise ValueError(f"ScanPattern.azimuth_steps: must be >= 1, got {self.azimuth_steps}")
        lo, hi = self.azimuth_fov_deg
        if not hi > lo or hi - lo > 360.0:
            raise ValueError(f"ScanPattern.azimuth_fov_deg: needs start < end <= start + 360, got {(lo, hi)}")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ValueError(
                f"ScanPattern.min_range_m/max_range_m: need 0 <= min < max, got {(self.min_range_m, self.max_range_m)}"
            )

    @staticmethod
    def from_fov(name: str, channels: int, fov_deg: tuple[float, float], **kwargs) -> ScanPattern:
        """A pattern with ``channels`` elevations spread uniformly over the vertical field of view
        ``fov_deg`` = (lowest, highest) degrees; other fields as keyword arguments."""
        if channels < 1:
            raise ValueError(f"ScanPattern.from_fov: channels must be >= 1, got {channels}")
        elevations = np.linspace(fov_deg[0], fov_deg[1], channels) if channels > 1 else np.array([fov_deg[0]])
        return ScanPattern(name=name, elevation_deg=tuple(float(e) for e in np.round(elevations, 4)), **kwargs)

    @property
    def channels(self) -> int:
        return len(self.elevation_deg)

    @property
    def num_rays(self) -> int:
        return self.channels * self.azimuth_steps

    @property
    def azimuth_step_rad(self) -> float:
        lo, hi = self.azimuth_fov_deg
        return np.radians(hi - lo) / self.azimuth_steps

    def directions(self) -> np.ndarray:
        """Unit ray directions [R, 3] in the sensor frame (for tests and references; kernels compute them)."""
        el = np.radians(np.asarray(self.elevation_deg))[:, None]
        az = np.radians(self.azimuth_fov_deg[0]) + self.azimuth_step_rad * np.arange(self.azimuth_steps)[None, :]
        d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), axis=-1)
        return d.reshape(-1, 3)


PATTERNS: dict[str, ScanPattern] = {
    p.name: p
    for p in (
        ScanPattern(name="vlp32", elevation_deg=VLP32C_ELEVATION_DEG, min_range_m=1.0, max_range_m=200.0),
        ScanPattern.from_fov("hdl64", 64, (-24.9, 2.0), max_range_m=120.0),
        ScanPattern.from_fov("uniform32", 32, (-25.0, 15.0)),
        # Mounted with its +z pointing down (the UAV's lidar site): 30-89 degrees below the horizon.
        ScanPattern(
            name="uav_down32",
            elevation_deg=tuple(np.round(np.linspace(30.0, 89.0, 32), 4)),
            min_range_m=1.0,
            max_range_m=200.0,
        ),
    )
}
"""Preset patterns by name: ``vlp32`` (32 beams, VLP-32C table), ``hdl64`` (64 beams, -24.9..2 deg),
``uniform32`` (32 beams, -25..15 deg), ``uav_down32`` (32 beams 30..89 deg towards +z, for a sensor that
looks down). All have 1024 azimuth steps."""


def get_pattern(name: str) -> ScanPattern:
    """A preset pattern by name; ``ValueError`` listing the presets otherwise."""
    if name not in PATTERNS:
        raise ValueError(f"unknown scan pattern {name!r}; presets: {', '.join(PATTERNS)}")
    return PATTERNS[name]
