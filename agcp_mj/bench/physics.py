"""Physics benchmark: wall time per 200 ms slot and physics steps per second, single world, this machine.

Measured side by side in one run: (a) bare ``mj_step`` on the composed default world (the anchor: no
controllers), (b) the full ``World.step_slot()`` (controllers + physics). The ratio (b)/(a) is the cost of
the Python controllers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from agcp_mj.bench.common import machine, print_table, write_json
from agcp_mj.config import WorldCfg
from agcp_mj.scene import World


@dataclass(frozen=True, kw_only=True)
class PhysicsBenchCfg:
    """Physics benchmark settings."""

    slots: int = 100
    """Slots per repetition (one 20 s episode)."""
    repeats: int = 3
    """Repetitions; the median is reported."""
    seed: int = 0
    out: Path = Path("outputs/bench/physics.json")
    """Where the JSON goes."""


def run_physics_bench(cfg: PhysicsBenchCfg) -> dict:
    steps_per_slot = WorldCfg().physics.steps_per_slot
    bare, full = [], []
    for _r in range(cfg.repeats):
        world = World.build(WorldCfg(seed=cfg.seed))
        m, d = world.model, world.data
        t0 = time.perf_counter()
        for _ in range(cfg.slots * steps_per_slot):
            mujoco.mj_step(m, d)
        bare.append((time.perf_counter() - t0) / cfg.slots)
        world = World.build(WorldCfg(seed=cfg.seed))
        t0 = time.perf_counter()
        for _ in range(cfg.slots):
            world.step_slot()
        full.append((time.perf_counter() - t0) / cfg.slots)
    m = world.model
    bare_s, full_s = float(np.median(bare)), float(np.median(full))
    rows = [
        {
            "what": "mj_step only (anchor)",
            "ms/slot": f"{1e3 * bare_s:.2f}",
            "steps/s": f"{steps_per_slot / bare_s:,.0f}",
            "x real time": f"{0.2 / bare_s:.1f}",
        },
        {
            "what": "World.step_slot",
            "ms/slot": f"{1e3 * full_s:.2f}",
            "steps/s": f"{steps_per_slot / full_s:,.0f}",
            "x real time": f"{0.2 / full_s:.1f}",
        },
    ]
    print(
        f"default world: {m.nbody} bodies, {m.nv} dofs, {m.ngeom} geoms, {m.nu} actuators; "
        f"{steps_per_slot} steps of {m.opt.timestep * 1e3:.1f} ms per slot; median of {cfg.repeats} x {cfg.slots} slots"
    )
    print_table(rows, ["what", "ms/slot", "steps/s", "x real time"])
    print(f"World.step_slot / mj_step = {full_s / bare_s:.2f}")
    payload = {
        "benchmark": "physics",
        "machine": machine(),
        "config": {"slots": cfg.slots, "repeats": cfg.repeats, "seed": cfg.seed},
        "model": {"nbody": m.nbody, "nv": m.nv, "ngeom": m.ngeom, "nu": m.nu},
        "mj_step_only": {"s_per_slot": bare_s, "steps_per_s": steps_per_slot / bare_s},
        "world_step_slot": {"s_per_slot": full_s, "steps_per_s": steps_per_slot / full_s},
        "ratio_full_over_anchor": full_s / bare_s,
    }
    write_json(cfg.out, payload)
    return payload
