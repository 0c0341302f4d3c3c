"""``agcp demo``: build the default scene, simulate one episode, print what happened."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agcp_mj.config import WorldCfg
from agcp_mj.scene import World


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

    def __post_init__(self) -> None:
        if self.slots < 1:
            raise ValueError(f"DemoCfg.slots: must be >= 1, got {self.slots}")


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def run_demo(cfg: DemoCfg) -> dict:
    """Simulates ``cfg.slots`` slots and returns the summary (also printed)."""
    t0 = time.perf_counter()
    world = World.build(cfg.world)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in tqdm(range(cfg.slots), desc="slots", unit="slot", disable=not cfg.progress, leave=False):
        world.step_slot()
    sim_s = time.perf_counter() - t0
    roles = np.array([v.role for v in world.plan.vehicles])
    odo = world.odometer_m
    agents = world.agents()
    summary = {
        "scene": str(cfg.world.scene),
        "seed": cfg.world.seed,
        "slots": cfg.slots,
        "simulated_s": world.time_s,
        "agents": {k: sum(a.type == k for a in agents) for k in ("cav", "uav", "rsu")},
        "background_vehicles": {
            "cars": sum(v.kind == "car" and v.role == "background" for v in world.plan.vehicles),
            "trucks": sum(v.kind == "truck" for v in world.plan.vehicles),
        },
        "distance_m": {
            "ego": float(odo[roles == "ego"].sum()),
            "cav_mean": float(odo[roles == "cav"].mean()) if np.any(roles == "cav") else 0.0,
            "background_mean": float(odo[roles == "background"].mean()) if np.any(roles == "background") else 0.0,
        },
        "max_lane_offset_m": float(np.abs(world.lateral_errors_m()).max()) if len(odo) else 0.0,
        "recycled_background": int(world.recycled.sum()),
        "uav_tracking_rms_m": {
            u.name: float(e) for u, e in zip(world.plan.uavs, world.uav_tracking_rms_m(), strict=True)
        },
        "mujoco_warnings": world.warnings(),
        "wall_s": {"build": build_s, "simulate": sim_s, "per_slot": sim_s / cfg.slots},
        "real_time_factor": world.time_s / sim_s,
    }
    _print_summary(summary, agents, cfg)
    if cfg.out is not None:
        cfg.out.mkdir(parents=True, exist_ok=True)
        (cfg.out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2))
        (cfg.out / "config.json").write_text(json.dumps(_jsonable(asdict(cfg)), indent=2))
    return summary


def _print_summary(s: dict, agents, cfg: DemoCfg) -> None:
    print(f"agcp demo: {Path(s['scene']).name}, seed {s['seed']}, {s['slots']} slots = {s['simulated_s']:.1f} s")
    print(
        f"  agents: {s['agents']['cav']} CAVs (ego included), {s['agents']['uav']} UAVs, {s['agents']['rsu']} RSUs; "
        f"background: {s['background_vehicles']['cars']} cars, {s['background_vehicles']['trucks']} trucks"
    )
    for a in agents:
        tag = " (ego)" if a.is_ego else ""
        print(
            f"    {a.name:<8} {a.type}{tag:<6} LiDAR at the end ({a.pos[0]:7.1f}, {a.pos[1]:6.1f}, {a.pos[2]:5.1f}) m"
        )
    d = s["distance_m"]
    print(
        f"  distance driven: ego {d['ego']:.1f} m, CAVs {d['cav_mean']:.1f} m (mean), "
        f"background {d['background_mean']:.1f} m (mean), {s['recycled_background']} re-entries"
    )
    print(f"  max lane offset now: {s['max_lane_offset_m']:.2f} m")
    for name, e in s["uav_tracking_rms_m"].items():
        print(f"  UAV tracking error {name}: {e:.3f} m RMS")
    print(f"  MuJoCo warnings: {s['mujoco_warnings'] or 'none'}")
    w = s["wall_s"]
    print(
        f"  wall time: build {w['build']:.2f} s, simulate {w['simulate']:.2f} s "
        f"({1e3 * w['per_slot']:.1f} ms/slot, {s['real_time_factor']:.1f}x real time)"
    )
    if cfg.out is not None:
        print(f"  wrote {cfg.out / 'summary.json'} and {cfg.out / 'config.json'}")
