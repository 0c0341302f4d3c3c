"""Physics benchmark: wall time per 200 ms slot and physics steps per second, single world, this machine.

Measured side by side in one run, for the world of ``--world`` (a preset, ``--world.preset urban``) and, when
that is another preset, for the ``expressway`` anchor as well: (a) bare ``mj_step`` on the composed world
(no controllers), (b) the full ``World.step_slot()`` (controllers + physics). The ratio (b)/(a) is the cost
of the Python controllers; the cost per moving vehicle of (b) is compared with the expressway's (parked
vehicles are static bodies: they are counted apart). Repetitions of the worlds are interleaved, so that a
change of the machine's speed during the run hits both alike.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from agcp_mj.bench.config import PhysicsBenchCfg
from agcp_mj.output import machine, print_table, write_json
from agcp_mj.presets import world_preset
from agcp_mj.scene import World
from agcp_mj.scene.config import WorldCfg


def _time_world(cfg: WorldCfg, slots: int) -> tuple[float, float, World]:
    """(bare mj_step seconds per slot, World.step_slot seconds per slot, the stepped world)."""
    world = World.build(cfg)
    m, d = world.model, world.data
    t0 = time.perf_counter()
    for _ in range(slots * cfg.physics.steps_per_slot):
        mujoco.mj_step(m, d)
    bare = (time.perf_counter() - t0) / slots
    world = World.build(cfg)
    t0 = time.perf_counter()
    for _ in range(slots):
        world.step_slot()
    return bare, (time.perf_counter() - t0) / slots, world


def _row(name: str, world: World, bare_s: float, full_s: float, steps: int) -> dict:
    m = world.model
    moving = world.num_moving
    return {
        "preset": name,
        "model": {"nbody": m.nbody, "nv": m.nv, "ngeom": m.ngeom, "nu": m.nu},
        "vehicles": {"moving": moving, "parked": len(world.vehicle_body) - moving},
        "mj_step_only": {"s_per_slot": bare_s, "steps_per_s": steps / bare_s},
        "world_step_slot": {
            "s_per_slot": full_s,
            "steps_per_s": steps / full_s,
            "s_per_moving_vehicle_slot": full_s / max(moving, 1),
            "s_per_vehicle_slot": full_s / max(len(world.vehicle_body), 1),
        },
        "ratio_full_over_anchor": full_s / bare_s,
    }


def run_physics_bench(cfg: PhysicsBenchCfg) -> dict:
    world_cfg = cfg.world.replace(seed=cfg.seed)
    worlds = {world_cfg.preset: world_cfg}
    if world_cfg.preset != "expressway":
        worlds["expressway"] = world_preset("expressway", seed=cfg.seed)
    times: dict[str, tuple[list[float], list[float]]] = {name: ([], []) for name in worlds}
    stepped: dict[str, World] = {}
    for _r in range(cfg.repeats):
        for name, wc in worlds.items():
            bare, full, stepped[name] = _time_world(wc, cfg.slots)
            times[name][0].append(bare)
            times[name][1].append(full)
    results = {}
    rows = []
    for name, wc in worlds.items():
        steps = wc.physics.steps_per_slot
        bare_s, full_s = float(np.median(times[name][0])), float(np.median(times[name][1]))
        r = results[name] = _row(name, stepped[name], bare_s, full_s, steps)
        per = r["world_step_slot"]["s_per_moving_vehicle_slot"]
        v = r["vehicles"]
        for what, s in (("mj_step only", bare_s), ("World.step_slot", full_s)):
            rows.append(
                {
                    "world": f"{name} ({v['moving']} moving, {v['parked']} parked)",
                    "what": what,
                    "ms/slot": f"{1e3 * s:.2f}",
                    "steps/s": f"{steps / s:,.0f}",
                    "x real time": f"{wc.physics.slot_s / s:.1f}",
                    "ms/moving vehicle/slot": f"{1e3 * per:.3f}" if what == "World.step_slot" else "",
                }
            )
    print(f"{cfg.slots} slots per repetition, median of {cfg.repeats} (worlds interleaved), seed {cfg.seed}")
    for name, r in results.items():
        m = r["model"]
        print(f"  {name}: {m['nbody']} bodies, {m['nv']} dofs, {m['ngeom']} geoms, {m['nu']} actuators")
    print_table(rows, ["world", "what", "ms/slot", "steps/s", "x real time", "ms/moving vehicle/slot"])
    payload = {
        "benchmark": "physics",
        "machine": machine(),
        "config": {"slots": cfg.slots, "repeats": cfg.repeats, "seed": cfg.seed, "preset": world_cfg.preset},
        "worlds": results,
    }
    for name, r in results.items():
        print(f"{name}: World.step_slot / mj_step = {r['ratio_full_over_anchor']:.2f}")
    if "expressway" in results and world_cfg.preset != "expressway":
        ratio = (
            results[world_cfg.preset]["world_step_slot"]["s_per_moving_vehicle_slot"]
            / results["expressway"]["world_step_slot"]["s_per_moving_vehicle_slot"]
        )
        payload["per_moving_vehicle_over_expressway"] = ratio
        print(f"cost per moving vehicle and slot, {world_cfg.preset} / expressway = {ratio:.2f}")
    write_json(cfg.out, payload)
    return payload
