"""World settings: scene, traffic, UAVs, RSUs, physics, vehicle and quadrotor control, traffic signals.

Every field carries its unit in its name (``_m``, ``_mps``, ``_s``, ...). Ranges are ``(low, high)`` tuples
sampled per episode from the run's seeded generator. Values are checked in ``__post_init__``; a bad value
raises ``ValueError`` naming the field. The CLI (tyro) is generated from these classes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import tyro

from agcp_mj.checks import check, check_choice, check_min, check_range
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.paths import asset_path

UAV_MODES = ("escort", "patrol")
"""UAV trajectory kinds: ``escort`` hovers above the ego-CAV, ``patrol`` flies back and forth on a route."""

PRESET_NAMES = ("expressway", "expressway-dense", "urban")
"""Named worlds (``agcp_mj.presets``): a scene with its traffic, agents and signal settings."""

CAV_PLACEMENTS = ("window", "network")
"""How the other CAVs start: ``window`` near the ego on lanes of its direction, ``network`` anywhere on the
road network at a distance from the ego."""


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
        check(0.0 < self.timestep_s <= 0.005, self, "timestep_s", f"must be in (0, 0.005], got {self.timestep_s}")
        check(
            self.vehicle_control_every >= 1,
            self,
            "vehicle_control_every",
            f"must be >= 1, got {self.vehicle_control_every}",
        )
        steps = self.slot_s / self.timestep_s
        check(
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
        check(self.num_cavs >= 1, self, "num_cavs", f"needs >= 1 (the ego), got {self.num_cavs}")
        check(self.num_background >= 0, self, "num_background", f"must be >= 0, got {self.num_background}")
        check(self.num_parked >= 0, self, "num_parked", f"must be >= 0, got {self.num_parked}")
        for name in ("truck_fraction", "parked_truck_fraction"):
            value = getattr(self, name)
            check(0.0 <= value <= 1.0, self, name, f"must be in [0, 1], got {value}")
        check_choice(self, "cav_placement", CAV_PLACEMENTS)
        check_range(self, "cav_distance_m")
        check(
            0 <= self.cavs_on_ego_street < max(self.num_cavs, 1),
            self,
            "cavs_on_ego_street",
            f"must be in [0, num_cavs - 1 = {self.num_cavs - 1}], got {self.cavs_on_ego_street}",
        )
        check(
            self.cavs_on_ego_street == 0 or self.cav_placement == "network",
            self,
            "cavs_on_ego_street",
            f"needs cav_placement='network', got {self.cav_placement!r}",
        )
        check(
            len(self.turn_weights) == 3 and min(self.turn_weights) > 0.0,
            self,
            "turn_weights",
            f"needs three weights > 0 (left, straight, right), got {self.turn_weights}",
        )
        check(self.parked_gap_m >= 0.2, self, "parked_gap_m", f"must be >= 0.2, got {self.parked_gap_m}")
        check(self.cav_window_m > 0, self, "cav_window_m", f"must be > 0, got {self.cav_window_m}")
        check(self.min_spawn_gap_m >= 2.0, self, "min_spawn_gap_m", f"must be >= 2, got {self.min_spawn_gap_m}")
        check_range(self, "ego_start_s_m")
        for name in ("cav_speed_mps", "car_speed_mps", "truck_speed_mps"):
            check_range(self, name, strict=True)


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
        check(self.num_uavs >= 0, self, "num_uavs", f"must be >= 0, got {self.num_uavs}")
        check(len(self.modes) > 0, self, "modes", "needs at least one mode")
        for mode in self.modes:
            check(mode in UAV_MODES, self, "modes", f"unknown UAV mode {mode!r}; known: {UAV_MODES}")
        check_range(self, "escort_altitude_m", low_bound=5.0)
        check_range(self, "patrol_altitude_m", low_bound=5.0)
        check(self.patrol_speed_mps > 0, self, "patrol_speed_mps", f"must be > 0, got {self.patrol_speed_mps}")


@dataclass(frozen=True, kw_only=True)
class RsuCfg:
    """Roadside units, placed on the scene's ``mount:rsu:<k>`` sites in order."""

    num_rsus: int = 1
    """Number of RSUs (Table I: 1)."""
    pole_height_m: float = 6.5
    """Height of the LiDAR on the pole, 5-8 m."""

    def __post_init__(self) -> None:
        check(self.num_rsus >= 0, self, "num_rsus", f"must be >= 0, got {self.num_rsus}")
        check(5.0 <= self.pole_height_m <= 8.0, self, "pole_height_m", f"must be in [5, 8], got {self.pole_height_m}")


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
        check(
            self.turn_priority_s <= self.green_s,
            self,
            "turn_priority_s",
            f"must be at most green_s ({self.green_s}), got {self.turn_priority_s}",
        )
        check_choice(self, "offsets", SIGNAL_OFFSETS)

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
            check(len(vals) == 3 and all(v > 0 for v in vals), self, name, f"needs three gains > 0, got {vals}")
        check(0.0 < self.max_tilt_rad < 1.4, self, "max_tilt_rad", f"must be in (0, 1.4), got {self.max_tilt_rad}")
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
        check(self.seed >= 0, self, "seed", f"must be >= 0, got {self.seed}")
        check(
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
class ValidateCfg:
    """Check scene files against the conventions of docs/scene-authoring.md."""

    scenes: Annotated[tuple[Path, ...], tyro.conf.Positional] = ()
    """Scene MJCF files to check."""
    build: bool = True
    """Also compose a world on each scene with ``world`` (agents spawned) and check the spawn."""
    world: WorldCfg = field(default_factory=WorldCfg)
    """World settings for the build check (its ``scene`` is replaced by each file)."""
    lidar: LidarCfg = field(default_factory=LidarCfg)
    """LiDAR settings of the build check: every agent's sensor is set up on the composed world, which refuses
    geoms it cannot scan (heightfields in a scanned geom group)."""
