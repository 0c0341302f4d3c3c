"""``agcp demo``: build the default scene, simulate one episode, print what happened."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agcp_mj.env.config import DemoCfg
from agcp_mj.output import to_jsonable, write_text_atomic
from agcp_mj.scene import World


class _LidarStats:
    """Scans every agent's LiDAR and counts what the ego sees alone and what any agent sees."""

    def __init__(self, world: World, cfg: DemoCfg):
        from agcp_mj.lidar import WorldLidar

        self.world, self.cfg = world, cfg
        self.lidar = WorldLidar(world, cfg.lidar)
        self.types = [a.type for a in self.lidar.agents]
        self.seconds = 0.0
        self.returns: list[np.ndarray] = []
        self.near, self.by_ego, self.by_any = [], [], []

    def scan(self) -> None:
        from agcp_mj.perception.dataset import vehicle_hits

        t0 = time.perf_counter()
        scan = self.lidar.scan()
        self.seconds += time.perf_counter() - t0
        self.returns.append(scan.valid[0].sum(dim=1).numpy())
        hits = vehicle_hits(self.world, scan)
        boxes = self.world.boxes()
        ego = np.array([v.role == "ego" for v in self.world.plan.vehicles])
        near = (np.linalg.norm(boxes[:, :2] - boxes[ego][0, :2], axis=1) < self.cfg.near_ego_m) & ~ego
        self.near.append(near.sum())
        self.by_ego.append((near & (hits[0] > 0)).sum())
        self.by_any.append((near & (hits.sum(0) > 0)).sum())

    def summary(self) -> dict:
        returns = np.array(self.returns)
        per_type = {
            t: float(returns[:, [i for i, x in enumerate(self.types) if x == t]].mean())
            for t in dict.fromkeys(self.types)
        }
        return {
            "scans": len(self.returns),
            "ms_per_scan": 1e3 * self.seconds / max(len(self.returns), 1),
            "rays_per_scan": int(self.lidar.caster.num_rays * len(self.types)),
            "returns_per_sensor": per_type,
            "vehicles_near_ego": float(np.mean(self.near)),
            "seen_by_ego": float(np.mean(self.by_ego)),
            "seen_by_any_agent": float(np.mean(self.by_any)),
        }


def _decision_loop(cfg: DemoCfg, world_seed: int):
    """The live decision env on the demo's world; returns (source, core, per-report rows)."""
    from agcp_mj.env.core import DecisionCore
    from agcp_mj.env.live import LiveSource
    from agcp_mj.env.policies import FixedRulePolicy
    from agcp_mj.perception.runtime import load_detector

    detector = load_detector(cfg.model)
    model, taus = detector.model, detector.points.select((cfg.env.mask_ratio,))
    env = dataclasses.replace(cfg.env, episode_slots=cfg.slots)
    source = LiveSource(env, model, taus, seed=world_seed, world=cfg.world, lidar=cfg.lidar, chunk=1)
    core = DecisionCore(env, source)
    core.slot_log = []
    return source, core, FixedRulePolicy(cfg.policy, env, source.num_candidates, seed=world_seed)


def _report_rows(slot_log: list[dict], every: int) -> list[dict]:
    rows = []
    for i in range(0, len(slot_log), every):
        chunk = slot_log[i : i + every]

        def mean(key: str, chunk: list[dict] = chunk) -> float:
            return float(np.mean([float(s[key][0]) for s in chunk]))

        rows.append(
            {
                "slots": f"{i + 1}-{i + len(chunk)}",
                "ap": mean("ap"),
                "latency_ms": 1e3 * mean("latency_s"),
                "tchebycheff": mean("tchebycheff"),
                "partners": mean("partners"),
            }
        )
    return rows


def run_demo(cfg: DemoCfg) -> dict:
    """Simulates ``cfg.slots`` slots and returns the summary (also printed)."""
    t0 = time.perf_counter()
    core = None
    if cfg.decisions:
        source, core, policy = _decision_loop(cfg, cfg.world.seed)
        world = source.worlds[0]
    else:
        world = World.build(cfg.world)
    build_s = time.perf_counter() - t0
    lidar = _LidarStats(world, cfg) if cfg.lidar_every > 0 else None
    t0 = time.perf_counter()
    bar = tqdm(total=cfg.slots, desc="slots", unit="slot", disable=not cfg.progress, leave=False)
    slot = 0
    while slot < cfg.slots:
        if core is not None:
            _, _, info = core.step(*policy(core.observe()))
            done_slots = int(info["slots"][0])
        else:
            world.step_slot()
            done_slots = 1
        for _ in range(done_slots):
            slot += 1
            if lidar is not None and slot % cfg.lidar_every == 0:
                lidar.scan()
        bar.update(done_slots)
    bar.close()
    sim_s = time.perf_counter() - t0 - (lidar.seconds if lidar is not None else 0.0)
    roles = np.array([v.role for v in world.plan.vehicles])
    odo = world.odometer_m
    agents = world.agents()
    summary = {
        "preset": cfg.world.preset,
        "scene": str(cfg.world.scene),
        "seed": cfg.world.seed,
        "slots": cfg.slots,
        "simulated_s": world.time_s,
        "agents": {k: sum(a.type == k for a in agents) for k in ("cav", "uav", "rsu")},
        "background_vehicles": {
            "cars": sum(v.kind == "car" and v.role == "background" for v in world.plan.vehicles),
            "trucks": sum(v.kind == "truck" and v.role == "background" for v in world.plan.vehicles),
        },
        "parked_vehicles": {
            "cars": sum(v.kind == "car" and v.role == "parked" for v in world.plan.vehicles),
            "trucks": sum(v.kind == "truck" and v.role == "parked" for v in world.plan.vehicles),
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
        "lidar": lidar.summary() if lidar is not None and lidar.returns else None,
        "decisions": None
        if core is None
        else {
            "policy": cfg.policy,
            "model": str(cfg.model),
            "mask_ratio": cfg.env.mask_ratio,
            "per_report": _report_rows(core.slot_log, cfg.report_every),
            "mean": _report_rows(core.slot_log, len(core.slot_log))[0],
        },
        "wall_s": {"build": build_s, "simulate": sim_s, "per_slot": sim_s / cfg.slots},
        "real_time_factor": world.time_s / sim_s,
    }
    _print_summary(summary, agents, cfg)
    if cfg.out is not None:
        cfg.out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(cfg.out / "summary.json", json.dumps(to_jsonable(summary), indent=2))
        write_text_atomic(cfg.out / "config.json", json.dumps(to_jsonable(asdict(cfg)), indent=2))
    return summary


def _print_summary(s: dict, agents, cfg: DemoCfg) -> None:
    print(
        f"agcp demo: {s['preset']} preset ({Path(s['scene']).name}), seed {s['seed']}, {s['slots']} slots = "
        f"{s['simulated_s']:.1f} s"
    )
    parked = s["parked_vehicles"]
    print(
        f"  agents: {s['agents']['cav']} CAVs (ego included), {s['agents']['uav']} UAVs, {s['agents']['rsu']} RSUs; "
        f"background: {s['background_vehicles']['cars']} cars, {s['background_vehicles']['trucks']} trucks"
        + (f"; parked: {parked['cars']} cars, {parked['trucks']} trucks" if parked["cars"] + parked["trucks"] else "")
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
    if s["lidar"] is not None:
        li = s["lidar"]
        returns = ", ".join(f"{t} {n:,.0f}" for t, n in li["returns_per_sensor"].items())
        print(
            f"  LiDAR: {li['scans']} scans of {li['rays_per_scan']:,} rays, {li['ms_per_scan']:.1f} ms each; "
            f"returns per sensor: {returns}"
        )
        print(
            f"  vehicles within {cfg.near_ego_m:.0f} m of the ego: {li['vehicles_near_ego']:.1f} (mean); "
            f"hit by the ego's LiDAR: {li['seen_by_ego']:.1f}; by any agent's: {li['seen_by_any_agent']:.1f}"
        )
    if s["decisions"] is not None:
        d = s["decisions"]
        print(
            f"  decisions ({d['policy']} policy, {Path(d['model']).name}, tau at mask ratio {d['mask_ratio']}): "
            "AP@0.5 of the ego's fused detections, end-to-end latency, Tchebycheff distance, partners fused"
        )
        for r in [*d["per_report"], {**d["mean"], "slots": "all"}]:
            print(
                f"    slots {r['slots']:>7}: AP {r['ap']:.3f}  latency {r['latency_ms']:6.2f} ms  "
                f"Tchebycheff {r['tchebycheff']:.3f}  partners {r['partners']:.1f}"
            )
    w = s["wall_s"]
    what = "the whole live pipeline" if s["decisions"] is not None else "physics"
    print(
        f"  wall time: build {w['build']:.2f} s, simulate {w['simulate']:.2f} s ({what}, without the demo's "
        f"LiDAR statistics scans; {1e3 * w['per_slot']:.1f} ms/slot, {s['real_time_factor']:.1f}x real time)"
    )
    if cfg.out is not None:
        print(f"  wrote {cfg.out / 'summary.json'} and {cfg.out / 'config.json'}")
