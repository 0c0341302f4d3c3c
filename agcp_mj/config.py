"""Frozen, documented configuration dataclasses, one per subsystem.

Every field carries its unit in its name (``_m``, ``_mps``, ``_s``, ...). Ranges are ``(low, high)`` tuples
sampled per episode from the run's seeded generator. Values are checked in ``__post_init__``; a bad value
raises ``ValueError`` naming the field. The CLI (tyro) is generated from these classes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from agcp_mj.paths import asset_path

AGENT_TYPES = ("cav", "uav", "rsu")
"""Cooperating agent types of the paper: connected vehicles, quadrotor UAVs and roadside units."""

UAV_MODES = ("escort", "patrol")
"""UAV trajectory kinds: ``escort`` hovers above the ego-CAV, ``patrol`` flies back and forth on a route."""

PRESET_NAMES = ("expressway", "expressway-dense", "urban")
"""Named worlds (``agcp_mj.presets``): a scene with its traffic, agents and signal settings."""

CAV_PLACEMENTS = ("window", "network")
"""How the other CAVs start: ``window`` near the ego on lanes of its direction, ``network`` anywhere on the
road network at a distance from the ego."""


def to_jsonable(obj: object) -> object:
    """A config (as ``dataclasses.asdict``) or summary made JSON-serializable: paths and numpy scalars to
    plain values, tuples to lists."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return obj.item()
    return obj


def _check(ok: bool, cls: object, name: str, message: str) -> None:
    if not ok:
        raise ValueError(f"{type(cls).__name__}.{name}: {message}")


def check_min(cfg: object, names: tuple[str, ...], low: float, strict: bool = False) -> None:
    """Raises ``ValueError`` naming the first field of ``names`` below ``low`` (or at it, when ``strict``)."""
    for name in names:
        value = getattr(cfg, name)
        ok = value > low if strict else value >= low
        _check(ok, cfg, name, f"must be {'>' if strict else '>='} {low}, got {value}")


def _check_range(cfg: object, name: str, low_bound: float = 0.0, strict: bool = False) -> None:
    low, high = getattr(cfg, name)
    ok_low = low > low_bound if strict else low >= low_bound
    _check(
        ok_low and high >= low, cfg, name, f"needs {low_bound} {'<' if strict else '<='} low <= high, got {(low, high)}"
    )


@dataclass(frozen=True, kw_only=True)
class PhysicsCfg:
    """MuJoCo stepping."""

    timestep_s: float = 0.005
    """Physics step; at most 5 ms (the wheel-ground contact needs it)."""
    slot_s: float = 0.2
    """One decision time slot (Table I: 200 ms); must be a whole number of physics steps."""

    vehicle_control_every: int = 2
    """Ground-vehicle controllers run every this many physics steps (2: at 100 Hz), holding their commands in
    between; quadrotor controllers run every step."""

    def __post_init__(self) -> None:
        _check(0.0 < self.timestep_s <= 0.005, self, "timestep_s", f"must be in (0, 0.005], got {self.timestep_s}")
        _check(
            self.vehicle_control_every >= 1,
            self,
            "vehicle_control_every",
            f"must be >= 1, got {self.vehicle_control_every}",
        )
        steps = self.slot_s / self.timestep_s
        _check(
            self.slot_s > 0 and abs(steps - round(steps)) < 1e-9,
            self,
            "slot_s",
            f"must be a positive multiple of timestep_s={self.timestep_s}, got {self.slot_s}",
        )

    @property
    def steps_per_slot(self) -> int:
        return round(self.slot_s / self.timestep_s)


@dataclass(frozen=True, kw_only=True)
class TrafficCfg:
    """Ground vehicles: the CAVs (one of them the ego) and background cars and trucks."""

    num_cavs: int = 5
    """Connected vehicles including the ego (Table I: 5)."""
    num_background: int = 24
    """Non-cooperating background vehicles (cars and trucks) that occlude and are to be detected."""
    truck_fraction: float = 0.25
    """Share of background vehicles that are trucks."""
    ego_lane: str = "eb_1"
    """Lane the ego-CAV starts on."""
    ego_start_s_m: tuple[float, float] = (90.0, 130.0)
    """Arc-length range along the ego lane where the ego starts."""
    cav_window_m: float = 70.0
    """Other CAVs start in lanes of the ego's direction within this distance of the ego (ahead or behind)."""
    cav_speed_mps: tuple[float, float] = (19.0, 24.0)
    """Desired-speed range of CAVs, sampled per vehicle."""
    car_speed_mps: tuple[float, float] = (17.0, 27.0)
    """Desired-speed range of background cars."""
    truck_speed_mps: tuple[float, float] = (15.0, 21.0)
    """Desired-speed range of trucks."""
    min_spawn_gap_m: float = 10.0
    """Minimum bumper-to-bumper gap between vehicles of one lane at spawn."""
    recycle_background: bool = True
    """Background vehicles that reach the end of a lane leading nowhere (a map exit) re-enter where the network
    begins (the start of their own lane, or of a lane nothing leads into) when there is room."""
    cav_placement: str = "window"
    """Where the other CAVs start (``CAV_PLACEMENTS``): ``window``, on lanes of the ego's direction within
    ``cav_window_m`` of it; ``network``, on any lane outside the junctions at a straight-line distance in
    ``cav_distance_m`` from the ego."""
    cav_distance_m: tuple[float, float] = (50.0, 250.0)
    """Distance range from the ego of the other CAVs with ``cav_placement="network"``."""
    cavs_on_ego_street: int = 0
    """With ``cav_placement="network"``: how many of the other CAVs start on the ego's street (lanes
    parallel to the ego's, either direction, within 10 m of its line), still at a
    distance in ``cav_distance_m``; the rest anywhere."""
    num_parked: int = 0
    """Parked cars and trucks on the scene's parking rows (``parking:<id>``): static occluders and detection
    targets."""
    parked_truck_fraction: float = 0.2
    """Share of parked vehicles that are trucks."""
    parked_gap_m: float = 1.0
    """Minimum bumper-to-bumper gap between parked vehicles of one row."""
    turn_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Relative chance of a vehicle taking a left, straight or right connector where its lane offers
    several (a connector turning more than ``scene.routing.TURN_RAD`` either way is a turn); equal weights draw the
    successors uniformly."""

    def __post_init__(self) -> None:
        _check(self.num_cavs >= 1, self, "num_cavs", f"needs >= 1 (the ego), got {self.num_cavs}")
        _check(self.num_background >= 0, self, "num_background", f"must be >= 0, got {self.num_background}")
        _check(self.num_parked >= 0, self, "num_parked", f"must be >= 0, got {self.num_parked}")
        for name in ("truck_fraction", "parked_truck_fraction"):
            value = getattr(self, name)
            _check(0.0 <= value <= 1.0, self, name, f"must be in [0, 1], got {value}")
        _check(
            self.cav_placement in CAV_PLACEMENTS,
            self,
            "cav_placement",
            f"must be one of {', '.join(CAV_PLACEMENTS)}, got {self.cav_placement!r}",
        )
        _check_range(self, "cav_distance_m")
        _check(
            0 <= self.cavs_on_ego_street < max(self.num_cavs, 1),
            self,
            "cavs_on_ego_street",
            f"must be in [0, num_cavs - 1 = {self.num_cavs - 1}], got {self.cavs_on_ego_street}",
        )
        _check(
            self.cavs_on_ego_street == 0 or self.cav_placement == "network",
            self,
            "cavs_on_ego_street",
            f"needs cav_placement='network', got {self.cav_placement!r}",
        )
        _check(
            len(self.turn_weights) == 3 and min(self.turn_weights) > 0.0,
            self,
            "turn_weights",
            f"needs three weights > 0 (left, straight, right), got {self.turn_weights}",
        )
        _check(self.parked_gap_m >= 0.2, self, "parked_gap_m", f"must be >= 0.2, got {self.parked_gap_m}")
        _check(self.cav_window_m > 0, self, "cav_window_m", f"must be > 0, got {self.cav_window_m}")
        _check(self.min_spawn_gap_m >= 2.0, self, "min_spawn_gap_m", f"must be >= 2, got {self.min_spawn_gap_m}")
        _check_range(self, "ego_start_s_m")
        for name in ("cav_speed_mps", "car_speed_mps", "truck_speed_mps"):
            _check_range(self, name, strict=True)


@dataclass(frozen=True, kw_only=True)
class UavCfg:
    """Quadrotor UAVs and their trajectories."""

    num_uavs: int = 2
    """Number of UAVs (Table I: 2)."""
    modes: tuple[str, ...] = ("escort", "patrol")
    """Trajectory of each UAV, cycled if shorter than ``num_uavs``: one of ``UAV_MODES``."""
    escort_altitude_m: tuple[float, float] = (30.0, 60.0)
    """Altitude range above the ground of escorting UAVs, sampled per UAV."""
    escort_lead_m: float = 15.0
    """How far ahead of the ego an escorting UAV holds (along the ego's heading)."""
    escort_turn_rate: bool = False
    """Add the ego's turn rate to the escort's reference velocity (the point ahead of a turning ego swings
    sideways at yaw rate x lead): without it an escort lags up to about 7 m behind its point through a
    junction turn. Off on the expressway presets, whose gentle curves need none and whose shipped results
    it would change; on in ``urban``."""
    patrol_altitude_m: tuple[float, float] = (40.0, 80.0)
    """Altitude range of patrolling UAVs, sampled per UAV."""
    patrol_speed_mps: float = 12.0
    """Peak ground speed of a patrolling UAV along its route."""
    patrol_route: str = "patrol_0"
    """Route of the scene (``route:<name>``) that patrolling UAVs fly."""

    def __post_init__(self) -> None:
        _check(self.num_uavs >= 0, self, "num_uavs", f"must be >= 0, got {self.num_uavs}")
        _check(len(self.modes) > 0, self, "modes", "needs at least one mode")
        for mode in self.modes:
            _check(mode in UAV_MODES, self, "modes", f"unknown UAV mode {mode!r}; known: {UAV_MODES}")
        _check_range(self, "escort_altitude_m", low_bound=5.0)
        _check_range(self, "patrol_altitude_m", low_bound=5.0)
        _check(self.patrol_speed_mps > 0, self, "patrol_speed_mps", f"must be > 0, got {self.patrol_speed_mps}")


@dataclass(frozen=True, kw_only=True)
class RsuCfg:
    """Roadside units, placed on the scene's ``mount:rsu:<k>`` sites in order."""

    num_rsus: int = 1
    """Number of RSUs (Table I: 1)."""
    pole_height_m: float = 6.5
    """Height of the LiDAR on the pole, 5-8 m."""

    def __post_init__(self) -> None:
        _check(self.num_rsus >= 0, self, "num_rsus", f"must be >= 0, got {self.num_rsus}")
        _check(5.0 <= self.pole_height_m <= 8.0, self, "pole_height_m", f"must be in [5, 8], got {self.pole_height_m}")


@dataclass(frozen=True, kw_only=True)
class VehicleControlCfg:
    """Lane keeping (Stanley with curvature feed-forward), car following (IDM) and the speed loop."""

    stanley_gain: float = 3.0
    """Cross-track gain k of the Stanley law delta = psi_e + atan(k e / (v + v_soft))."""
    stanley_soft_mps: float = 2.0
    """Softening speed v_soft of the Stanley law, for low speeds."""
    lateral_integral_gain: float = 0.05
    """Integral gain on the cross-track error [rad / (m s)], removes the steady offset on curves."""
    yaw_rate_damping_s: float = 0.1
    """Damping of the yaw rate error against the path's yaw rate (v * curvature) [s]."""
    curvature_feedforward: float = 1.0
    """Weight of the curvature feed-forward atan(L kappa) in the steering angle. The Stanley law tracks the
    front axle, whose heading error already supplies the turn in steady state, so the feed-forward offsets
    the vehicle by about (v + v_soft) / k * tan(atan(L kappa)) until the integral removes it: negligible on
    the expressway's gentle curves (where 1 is the shipped setting), 0.4-1.1 m in a 12 m junction turn,
    where 0 keeps it under 0.15 m."""
    idm_accel_mps2: float = 1.5
    """IDM maximum acceleration a."""
    idm_brake_mps2: float = 2.5
    """IDM comfortable deceleration b."""
    idm_headway_s: float = 1.4
    """IDM desired time headway T."""
    idm_min_gap_m: float = 4.0
    """IDM jam distance s0 (bumper to bumper)."""
    max_brake_mps2: float = 6.0
    """Hard limit of the commanded deceleration."""
    speed_gain_per_s: float = 2.0
    """Proportional gain of the speed loop on (v_ref - v), as an acceleration per m/s of error."""
    speed_integral_gain_per_s2: float = 0.5
    """Integral gain of the speed loop."""
    lookahead_leader_m: float = 150.0
    """Vehicles farther than this along the path are not considered as leaders."""
    merge_horizon_m: float = 80.0
    """Vehicles on merging lanes within this distance of the merge point are mapped onto one another's
    path (zipper merge)."""
    curve_decel_mps2: float = 1.5
    """Deceleration planned ahead of a lane with a lower speed limit (a turn through a junction), so that a
    vehicle enters it at its limit."""
    stop_decision_mps2: float = 3.0
    """Stop lines: a vehicle that at the onset of yellow would need more than this deceleration to stop
    before the line goes on; every other vehicle stops. Also the deceleration of the safe speed at which
    a vehicle is placed in front of a stop line."""
    stop_line_gap_m: float = 1.5
    """Bumper-to-line distance at which a vehicle stops in front of a closed stop line."""

    def __post_init__(self) -> None:
        check_min(
            self,
            (
                "stanley_gain",
                "stanley_soft_mps",
                "idm_accel_mps2",
                "idm_brake_mps2",
                "idm_headway_s",
                "idm_min_gap_m",
                "max_brake_mps2",
                "speed_gain_per_s",
                "lookahead_leader_m",
                "merge_horizon_m",
                "curve_decel_mps2",
                "stop_decision_mps2",
            ),
            0,
            strict=True,
        )
        check_min(
            self,
            (
                "lateral_integral_gain",
                "yaw_rate_damping_s",
                "curvature_feedforward",
                "speed_integral_gain_per_s2",
                "stop_line_gap_m",
            ),
            0,
        )


SIGNAL_OFFSETS = ("scene", "shifted", "random")
"""Where each junction's cycle offset comes from: the scene file (``offset_s``), the scene file shifted by
one draw from the world's seed, or a draw per junction."""


@dataclass(frozen=True, kw_only=True)
class SignalCfg:
    """Fixed-time traffic signals at the scene's junctions: protected phases, one approach after another.

    A junction with P phases (``signal=<junction>/<phase>`` on its approach lanes) runs a cycle of P x
    (green + yellow + all-red); phase p is green from ``offset + p * (green + yellow + all-red)``. During
    all-red no approach may enter, so the junction clears before the next phase."""

    green_s: float = 12.0
    """Green time of each phase."""
    yellow_s: float = 4.0
    """Yellow time after each green (vehicles that can no longer stop comfortably go on)."""
    all_red_s: float = 2.0
    """All-red clearance after each yellow."""
    turn_priority_s: float = 0.0
    """The last this many seconds of each green belong to the turns that give way: a vehicle waiting at a
    yield point (a left turn across oncoming traffic of its phase) no longer waits for oncoming vehicles
    that have not committed to the stop line, and those may not commit across its path any more, so that
    it clears the junction before the next phase instead of holding it into that phase's green (0: the
    turn gives way until its green ends)."""
    offsets: str = "scene"
    """Cycle offsets of the junctions (``SIGNAL_OFFSETS``): ``scene`` reads ``offset_s`` of each
    ``junction:<id>`` text (0 without one); ``shifted`` adds one offset drawn from the world's seed to all of
    them (the scene's coordination kept, the phase at the start varies); ``random`` draws each junction's
    from the seed (uncoordinated: queues spill back more)."""

    def __post_init__(self) -> None:
        check_min(self, ("green_s", "yellow_s"), 0, strict=True)
        check_min(self, ("all_red_s", "turn_priority_s"), 0)
        _check(
            self.turn_priority_s <= self.green_s,
            self,
            "turn_priority_s",
            f"must be at most green_s ({self.green_s}), got {self.turn_priority_s}",
        )
        _check(
            self.offsets in SIGNAL_OFFSETS,
            self,
            "offsets",
            f"must be one of {', '.join(SIGNAL_OFFSETS)}, got {self.offsets!r}",
        )

    @property
    def phase_s(self) -> float:
        """One phase: green, yellow and all-red."""
        return self.green_s + self.yellow_s + self.all_red_s


@dataclass(frozen=True, kw_only=True)
class QuadControlCfg:
    """Cascaded quadrotor controller: position PD -> thrust vector -> geometric attitude PD on SO(3)."""

    pos_gain_per_s2: tuple[float, float, float] = (2.0, 2.0, 4.0)
    """Position gains (x, y, z) [1/s^2]."""
    vel_gain_per_s: tuple[float, float, float] = (2.5, 2.5, 4.0)
    """Velocity gains (x, y, z) [1/s]."""
    max_tilt_rad: float = 0.6
    """Limit of the commanded tilt of the thrust vector from vertical."""
    att_natural_freq_radps: float = 12.0
    """Natural frequency of the attitude loop (the inner loop must be much faster than the position loop)."""
    att_damping_ratio: float = 0.8
    """Damping ratio of the attitude loop."""

    def __post_init__(self) -> None:
        for name in ("pos_gain_per_s2", "vel_gain_per_s"):
            vals = getattr(self, name)
            _check(len(vals) == 3 and all(v > 0 for v in vals), self, name, f"needs three gains > 0, got {vals}")
        _check(0.0 < self.max_tilt_rad < 1.4, self, "max_tilt_rad", f"must be in (0, 1.4), got {self.max_tilt_rad}")
        check_min(self, ("att_natural_freq_radps", "att_damping_ratio"), 0, strict=True)


@dataclass(frozen=True, kw_only=True)
class WorldCfg:
    """A whole simulated world: scene, agents, physics and controllers. The defaults are the ``expressway``
    preset; ``agcp_mj.presets.world_preset(name)`` (or ``--world.preset NAME`` on the command line) starts
    from another one."""

    preset: str = "expressway"
    """The preset (``PRESET_NAMES``) these settings start from, recorded with every run's config. Setting
    it here changes nothing else: on the command line ``--world.preset NAME`` makes the preset's values the
    defaults of every other ``--world.*`` option; in Python use ``agcp_mj.presets.world_preset(NAME, ...)``."""
    scene: Path = field(default_factory=lambda: asset_path("scenes", "expressway.xml"))
    """Scene MJCF (see docs/scene-authoring.md)."""
    seed: int = 0
    """The run's one seed: spawn lanes, gaps, speeds, colours, UAV altitudes."""
    physics: PhysicsCfg = field(default_factory=PhysicsCfg)
    traffic: TrafficCfg = field(default_factory=TrafficCfg)
    uav: UavCfg = field(default_factory=UavCfg)
    rsu: RsuCfg = field(default_factory=RsuCfg)
    vehicle_control: VehicleControlCfg = field(default_factory=VehicleControlCfg)
    quad_control: QuadControlCfg = field(default_factory=QuadControlCfg)
    signals: SignalCfg = field(default_factory=SignalCfg)

    def __post_init__(self) -> None:
        _check(self.seed >= 0, self, "seed", f"must be >= 0, got {self.seed}")
        _check(
            self.preset in PRESET_NAMES,
            self,
            "preset",
            f"unknown preset {self.preset!r}; known: {', '.join(PRESET_NAMES)}",
        )
        object.__setattr__(self, "scene", Path(self.scene))

    def replace(self, **changes: object) -> WorldCfg:
        """A copy with some fields changed (the config itself is frozen)."""
        return dataclasses.replace(self, **changes)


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
    cav_pattern: str = "vlp32"
    """Scan pattern of CAV roof sensors (a preset of ``agcp_mj.lidar.patterns.PATTERNS``)."""
    rsu_pattern: str = "vlp32"
    """Scan pattern of RSU sensors."""
    uav_pattern: str = "uav_down32"
    """Scan pattern of UAV sensors (their site's z axis points down)."""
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
        """The scan pattern of an agent type (``cav``, ``rsu`` or ``uav``)."""
        return getattr(self, f"{agent_type}_pattern")

    def __post_init__(self) -> None:
        _check(
            self.device == "cpu" or self.device.startswith("cuda"),
            self,
            "device",
            f"must be 'cpu' or 'cuda:N', got {self.device!r}",
        )
        _check(self.frame in ("sensor", "world"), self, "frame", f"must be 'sensor' or 'world', got {self.frame!r}")
        _check(
            len(self.geom_groups) > 0 and all(0 <= g <= 5 for g in self.geom_groups),
            self,
            "geom_groups",
            f"needs groups in 0..5, got {self.geom_groups}",
        )
        _check(self.accel in ("sectors", "bvh"), self, "accel", f"must be 'sectors' or 'bvh', got {self.accel!r}")
        _check(self.azimuth_sectors >= 1, self, "azimuth_sectors", f"must be >= 1, got {self.azimuth_sectors}")
        _check(self.sector_capacity >= 1, self, "sector_capacity", f"must be >= 1, got {self.sector_capacity}")
        _check(
            len(self.ray_tile) == 2 and min(self.ray_tile) >= 1,
            self,
            "ray_tile",
            f"must be two positive ints (channels, steps), got {self.ray_tile}",
        )
        _check(
            1 <= self.cuda_block_dim <= 1024, self, "cuda_block_dim", f"must be in 1..1024, got {self.cuda_block_dim}"
        )
        _check(self.cuda_max_registers >= 0, self, "cuda_max_registers", f"must be >= 0, got {self.cuda_max_registers}")
        _check(self.range_noise_std_m >= 0, self, "range_noise_std_m", f"must be >= 0, got {self.range_noise_std_m}")
        _check(0.0 <= self.dropout_prob < 1.0, self, "dropout_prob", f"must be in [0, 1), got {self.dropout_prob}")


@dataclass(frozen=True, kw_only=True)
class RadioCfg:
    """Radio parameters of the paper's Table I (ranges sampled per episode) and of the channel models.

    Model parameters and their sources (see docs/models.md):
    - UAV-CAV: Al-Hourani LoS probability (Eq. 7) with the urban (a, b) = (9.61, 0.16) of Al-Hourani,
      Kandeepan and Lardner, "Optimal LAP altitude for maximum coverage", IEEE WCL 3(6), 2014 (theta in
      degrees); log-distance path loss (Eqs. 8-9) with exponents and shadowing from 3GPP TR 36.777 Table B-2
      (UMa-AV at about 50 m: LoS 22 log10 d, sigma 4.64 exp(-0.0066 h) = 3.4 dB; NLoS about 33 log10 d,
      sigma 6 dB).
    - RSU-CAV: 3GPP TR 38.901 UMi street canyon (Eqs. 10-12), shadowing 4 dB (LoS) and 7.82 dB (NLoS).
    - CAV-CAV: 3GPP TR 37.885 (Eqs. 13-15): LoS exponent 2.0 (highway LoS, sigma 3 dB), NLoS exponent 3.0
      (urban NLoS, sigma 4 dB), vehicle blockage for NLoSv 9 dB mean with 4.5 dB sigma (blocker taller than
      both antennas).
    """

    carrier_ghz: float = 5.9
    """Carrier frequency (Table I: 5.9 GHz V2X band)."""
    noise_density_w_per_hz: float = 1e-20
    """Noise power spectral density N0 (Table I)."""
    interference_w: float = 0.0
    """Interference power I of Eq. 6."""
    antenna_gain_dbi: float = 0.0
    """Transmit and receive antenna gains G_t, G_r."""
    misc_loss_db: float = 0.0
    """Miscellaneous losses L_misc of Eq. 5."""
    p_tx_dbm_cav: tuple[float, float] = (18.0, 23.0)
    """Transmit power range of CAVs (Table I)."""
    p_tx_dbm_uav: tuple[float, float] = (23.0, 28.0)
    """Transmit power range of UAVs (Table I)."""
    p_tx_dbm_rsu: tuple[float, float] = (28.0, 33.0)
    """Transmit power range of RSUs (Table I)."""
    bandwidth_mhz_cav: tuple[float, float] = (40.0, 100.0)
    """Bandwidth pool range shared by transmitting CAVs (Table I)."""
    bandwidth_mhz_uav: tuple[float, float] = (40.0, 80.0)
    """Bandwidth pool range shared by transmitting UAVs (Table I)."""
    bandwidth_mhz_rsu: tuple[float, float] = (80.0, 160.0)
    """Bandwidth pool range of the RSU link (Table I)."""
    uav_los_a: float = 9.61
    """Al-Hourani urban a."""
    uav_los_b: float = 0.16
    """Al-Hourani urban b (1/degree)."""
    uav_exponent_los: float = 2.2
    """UAV-CAV LoS path-loss exponent n_L."""
    uav_exponent_nlos: float = 3.3
    """UAV-CAV NLoS path-loss exponent n_N."""
    uav_sigma_los_db: float = 3.4
    """UAV-CAV LoS shadowing sigma."""
    uav_sigma_nlos_db: float = 6.0
    """UAV-CAV NLoS shadowing sigma."""
    rsu_sigma_los_db: float = 4.0
    """RSU-CAV LoS shadowing sigma (TR 38.901 UMi)."""
    rsu_sigma_nlos_db: float = 7.82
    """RSU-CAV NLoS shadowing sigma (TR 38.901 UMi)."""
    cav_exponent_los: float = 2.0
    """CAV-CAV LoS path-loss exponent beta_L."""
    cav_exponent_nlos: float = 3.0
    """CAV-CAV NLoS path-loss exponent beta_N."""
    cav_sigma_los_db: float = 3.0
    """CAV-CAV LoS (and NLoSv) shadowing sigma."""
    cav_sigma_nlos_db: float = 4.0
    """CAV-CAV NLoS shadowing sigma."""
    cav_blockage_db: float = 9.0
    """Extra vehicle-blockage loss L_blk of NLoSv."""
    cav_blockage_sigma_db: float = 4.5
    """Shadowing sigma of the blockage loss (adds to the LoS sigma in quadrature)."""
    cav_antenna_height_m: float = 1.5
    """Antenna height of CAVs, h_CAV of Eq. 12."""
    comm_range_m: float = 300.0
    """A candidate farther than this from the ego is out of communication range."""

    def __post_init__(self) -> None:
        _check(self.carrier_ghz > 0, self, "carrier_ghz", f"must be > 0, got {self.carrier_ghz}")
        _check(
            self.noise_density_w_per_hz > 0,
            self,
            "noise_density_w_per_hz",
            f"must be > 0, got {self.noise_density_w_per_hz}",
        )
        _check(self.interference_w >= 0, self, "interference_w", f"must be >= 0, got {self.interference_w}")
        for name in ("p_tx_dbm_cav", "p_tx_dbm_uav", "p_tx_dbm_rsu"):
            _check_range(self, name, low_bound=-100.0)
        for name in ("bandwidth_mhz_cav", "bandwidth_mhz_uav", "bandwidth_mhz_rsu"):
            _check_range(self, name, strict=True)
        check_min(
            self,
            (
                "uav_los_a",
                "uav_los_b",
                "uav_exponent_los",
                "uav_exponent_nlos",
                "cav_exponent_los",
                "cav_exponent_nlos",
                "comm_range_m",
            ),
            0,
            strict=True,
        )
        check_min(
            self,
            (
                "uav_sigma_los_db",
                "uav_sigma_nlos_db",
                "rsu_sigma_los_db",
                "rsu_sigma_nlos_db",
                "cav_sigma_los_db",
                "cav_sigma_nlos_db",
                "cav_blockage_db",
                "cav_blockage_sigma_db",
            ),
            0,
        )


@dataclass(frozen=True, kw_only=True)
class ComputeCfg:
    """Computing capabilities (Table I, sampled per episode) and the latency synthesis constants."""

    tflops_cav: tuple[float, float] = (6.0, 15.0)
    """Computing capability range of CAVs (Table I)."""
    tflops_uav: tuple[float, float] = (6.0, 12.0)
    """Computing capability range of UAVs (Table I)."""
    tflops_rsu: tuple[float, float] = (30.0, 80.0)
    """Computing capability range of RSUs (Table I)."""
    switch_latency_s: float = 0.010
    """Switching latency when the partner set changes (Table I: 10 ms)."""
    slot_s: float = 0.2
    """Decision slot (Table I: 200 ms)."""

    def __post_init__(self) -> None:
        for name in ("tflops_cav", "tflops_uav", "tflops_rsu"):
            _check_range(self, name, strict=True)
        _check(self.switch_latency_s >= 0, self, "switch_latency_s", f"must be >= 0, got {self.switch_latency_s}")
        _check(self.slot_s > 0, self, "slot_s", f"must be > 0, got {self.slot_s}")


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
            _check(hi > lo, self, name, f"needs low < high, got {(lo, hi)}")
        _check(self.pillar_m > 0, self, "pillar_m", f"must be > 0, got {self.pillar_m}")
        for name in ("x_range_m", "y_range_m"):
            lo, hi = getattr(self, name)
            cells = (hi - lo) / self.pillar_m
            _check(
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
