"""Named worlds: a scene with its traffic, agents and signals, picked by one setting.

- ``expressway``: the paper's scene and Table I's agents (the ``WorldCfg`` defaults); every shipped model,
  trace set and table was made on it.
- ``expressway-dense``: the same road with four times the background traffic (96 vehicles), 40 % of it
  trucks (what hides vehicles on a highway), and the other CAVs spread over about 250 m around the ego.
- ``urban``: the 4 x 4 street grid of ``assets/scenes/urban.xml`` (3 x 3 blocks lined with 10-60 m
  buildings, 16 signalled four-way junctions, parked cars and trucks along the curbs), the other CAVs
  50-250 m from the ego (one on its street, the others anywhere on the network), one RSU at the junction
  the ego drives towards, an escort UAV and a patrol UAV above the street. Three in four vehicles go straight
  where their lane also offers a turn (``TrafficCfg.turn_weights``). Signals run in step at every
  junction (the scene's offsets), shifted as a whole by a draw from each world's seed; the last 4 s of each
  15 s green belong to the left turns waiting to cross (``SignalCfg.turn_priority_s``).

Every preset keeps Table I's agent counts (5 CAVs, 2 UAVs, 1 RSU), so the decision env's candidates are
the same on all of them. Each preset also has a decision env (``ENV_PRESETS``): the expressway keeps the
paper's model; the urban and dense presets deliver detections L_total late (latency costs AP), give the
partners' poses V2XSet's errors, allow L_max = 0.25 s, merge the partners' messages at box level and
observe what each candidate detects that the ego does not. On the command line, ``--world.preset NAME``
makes the preset's values the defaults of every other ``--world.*`` and ``--env.*`` option
(``agcp demo --world.preset urban --world.traffic.num-parked 100``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from agcp_mj.env.config import EnvCfg
from agcp_mj.paths import asset_path
from agcp_mj.scene.config import PRESET_NAMES, SignalCfg, TrafficCfg, UavCfg, VehicleControlCfg, WorldCfg


def _expressway() -> WorldCfg:
    return WorldCfg()


def _expressway_dense() -> WorldCfg:
    return WorldCfg(
        preset="expressway-dense",
        traffic=TrafficCfg(num_background=96, truck_fraction=0.4, cav_window_m=125.0),
    )


def _urban() -> WorldCfg:
    return WorldCfg(
        preset="urban",
        scene=asset_path("scenes", "urban.xml"),
        traffic=TrafficCfg(
            num_background=100,
            truck_fraction=0.35,
            ego_lane="ew1_1_e0",
            ego_start_s_m=(5.0, 30.0),
            cav_placement="network",
            cav_distance_m=(50.0, 250.0),
            cavs_on_ego_street=1,
            cav_speed_mps=(10.0, 13.9),
            car_speed_mps=(9.0, 13.9),
            truck_speed_mps=(8.0, 12.0),
            min_spawn_gap_m=6.0,
            num_parked=220,
            parked_truck_fraction=0.35,
            turn_weights=(1.0, 3.0, 1.0),
        ),
        uav=UavCfg(patrol_route="patrol_0", escort_turn_rate=True),
        vehicle_control=VehicleControlCfg(curvature_feedforward=0.0),
        signals=SignalCfg(green_s=15.0, yellow_s=3.0, all_red_s=2.0, turn_priority_s=4.0, offsets="shifted"),
    )


PRESETS: dict[str, Callable[[], WorldCfg]] = {
    "expressway": _expressway,
    "expressway-dense": _expressway_dense,
    "urban": _urban,
}
"""Preset name -> the function that makes its settings."""
PRESET_SUMMARIES: dict[str, tuple[str, str]] = {
    "expressway": (
        "`assets/scenes/expressway.xml`",
        "the paper's highway; every shipped model, trace set and table was made on it",
    ),
    "expressway-dense": (
        "the same",
        "4x the background traffic (96 vehicles), 40 % trucks, the CAVs spread over about 250 m",
    ),
    "urban": (
        "`assets/scenes/urban.xml`",
        "4 x 4 streets, 16 signalled junctions, 10-60 m buildings, parked cars and trucks, the CAVs 50-250 m from "
        "the ego (one on its street)",
    ),
}
"""Preset name -> (its scene, what it is for), one table row of ``docs/scenarios.md``."""


PHYSICAL_ENV: dict[str, object] = {
    "merge": "boxes",
    "delivery_delay": True,
    "pose_error_m": 0.2,
    "pose_error_deg": 0.2,
    "l_max_s": 0.25,
    "observe_novelty": True,
}
"""The decision env of the new presets: the ego merges its partners' messages at box level (its feature
fusion loses most of what only a partner sees: ``agcp_mj.perception.boxmerge``), latency costs AP (the
detections are delivered L_total late), the partners' poses are off by V2XSet's noisy setting (0.2 m,
0.2 deg), L_max admits the paper's 0 % mask-ratio latencies (235 ms), and the state tells what each
candidate detects that the ego does not (``agcp_mj.perception.novelty``)."""
ENV_PRESETS: dict[str, dict[str, object]] = {
    "expressway": {},  # the paper's model: messages fused as if they arrived at once, exact poses, L_max 0.1 s
    "expressway-dense": PHYSICAL_ENV,
    "urban": PHYSICAL_ENV,
}
"""Preset name -> its ``EnvCfg`` settings that differ from the defaults (``env_preset``)."""


PRESET_MODELS: dict[str, str] = {
    "expressway": "perception",
    "expressway-dense": "perception_mixed_axis",
    "urban": "perception_mixed_axis",
}
"""Preset name -> the stem of the shipped detectors (``assets/models/<stem>_<fusion>.pt``) a command's
``--model`` defaults to under it (``agcp traces suite``: the file names it looks for in ``--models``): the
expressway keeps the paper's reproduction models; the new presets take the CPU-config pair trained on every
preset with every agent at every heading (its full-config twin, ``perception_full_*.pt``, is the one to
pass on a GPU)."""


def preset_model(name: str, fusion: str = "attention") -> Path:
    """The default detector of preset ``name`` and ``fusion`` (``PRESET_MODELS``)."""
    return asset_path("models", f"{PRESET_MODELS[name]}_{fusion}.pt")


def env_preset(name: str, base: EnvCfg | None = None, **changes: object) -> EnvCfg:
    """The decision env of preset ``name`` (``ENV_PRESETS``) on top of ``base`` (default ``EnvCfg()``), with
    some fields changed."""
    if name not in ENV_PRESETS:
        raise ValueError(f"EnvCfg: unknown preset {name!r}; known: {', '.join(ENV_PRESETS)}")
    return dataclasses.replace(base or EnvCfg(), **(ENV_PRESETS[name] | changes))


def world_preset(name: str, **changes: object) -> WorldCfg:
    """The settings of preset ``name`` with some top-level fields changed (``seed=3``, ``traffic=...``)."""
    if name not in PRESETS:
        raise ValueError(f"WorldCfg.preset: unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return dataclasses.replace(PRESETS[name](), **changes)


assert tuple(PRESETS) == tuple(PRESET_SUMMARIES) == tuple(ENV_PRESETS) == tuple(PRESET_MODELS) == PRESET_NAMES, (
    "agcp_mj.scene.config.PRESET_NAMES lists the presets"
)
