"""``agcp scene stats``: what each preset gives a cooperative-perception study, measured.

For every preset and seed the world is simulated for ``slots`` slots; every ``scan_every`` slots every
agent's LiDAR is scanned and the ego's BEV grid (``BevGridCfg``, in the ego's sensor frame, as the dataset's
cooperative ground truth) is read:

- vehicles per frame in the grid (parked ones count, the ego does not);
- the cooperative ground truth (in the grid and hit by at least one agent, ``perception.dataset``), and the
  shares of it that the ego's own LiDAR does not hit, that no CAV hits but a UAV or the RSU does, that only
  a UAV hits, that only the RSU hits;
- the ego's CAV-CAV link states from the scene's geometry (``comm.visibility``): the share of links in each
  state, and the share of slots with at least one NLoS and at least one NLoSv link;
- the wall time of ``World.step_slot`` (physics and controllers), per slot and per moving vehicle, and the
  mean speed of the moving vehicles.

Each (preset, seed) is one job, saved to ``out/parts/`` when done with a digest of its world config (a
rerun skips finished jobs whose preset has not changed since, and redoes the others); the summary
(mean and standard deviation over seeds of the per-seed values) goes to ``out/scenarios.json`` and, with
``--doc``, to a markdown page.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agcp_mj.bench.config import ScenarioStatsCfg
from agcp_mj.comm.links import CAV_LOS, CAV_NLOS, CAV_NLOSV
from agcp_mj.comm.visibility import cav_link_states
from agcp_mj.jobs import run_jobs
from agcp_mj.lidar import WorldLidar
from agcp_mj.output import machine, print_table, to_jsonable, write_text_atomic
from agcp_mj.perception.config import BevGridCfg
from agcp_mj.perception.dataset import in_ego_grid, vehicle_hits
from agcp_mj.presets import PRESET_SUMMARIES, world_preset
from agcp_mj.scene import World

STATS_VERSION = 1


def frame_counts(world: World, lidar: WorldLidar, grid: BevGridCfg) -> dict[str, float]:
    """Scans every agent at the world's current state; the counts of one frame (module docstring)."""
    scan = lidar.scan()
    agents = lidar.agents
    hits = vehicle_hits(world, scan) > 0  # [S, V]
    types = np.array([a.type for a in agents])
    in_grid = in_ego_grid(world.boxes(), agents[0].pose, grid)
    in_grid[0] = False  # the ego (vehicle 0)
    coop = in_grid & hits.any(0)
    by_cav, by_uav, by_rsu = (hits[types == t].any(0) for t in ("cav", "uav", "rsu"))
    counts = {
        "in_grid": float(in_grid.sum()),
        "coop_gt": float(coop.sum()),
        "not_by_ego": float((coop & ~hits[0]).sum()),
        "only_uav_or_rsu": float((coop & ~by_cav & (by_uav | by_rsu)).sum()),
        "only_uav": float((coop & ~by_cav & ~by_rsu & by_uav).sum()),
        "only_rsu": float((coop & ~by_cav & ~by_uav & by_rsu).sum()),
    }
    cav = np.flatnonzero(types == "cav")[1:]
    if len(cav):
        pos = np.array([a.pos for a in agents])
        roots = lidar.caster.root_of([a.body_id for a in agents])
        states = cav_link_states(lidar.caster, pos[None, 0], pos[None, cav], roots[None, 0], roots[None, cav])[0]
        states = states.cpu().numpy()
        for name, code in (("los", CAV_LOS), ("nlosv", CAV_NLOSV), ("nlos", CAV_NLOS)):
            counts[f"links_{name}"] = float((states == code).sum())
    return counts


def world_digest(preset: str, seed: int) -> str:
    """A digest of the world config of (preset, seed), the scene by its file name and content."""
    cfg = world_preset(preset, seed=seed)
    fields = to_jsonable(asdict(cfg)) | {"scene": cfg.scene.name}
    text = json.dumps(fields, sort_keys=True) + cfg.scene.read_text()
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def part_is_current(path: Path, preset: str, seed: int) -> bool:
    if not path.exists():
        return False
    try:
        return json.loads(path.read_text()).get("world_digest") == world_digest(preset, seed)
    except json.JSONDecodeError:
        return False


def _job(job: tuple[ScenarioStatsCfg, str, int, Path]) -> int:
    cfg, preset, seed, path = job
    world = World.build(world_preset(preset, seed=seed))
    lidar = WorldLidar(world, cfg.lidar, seed=seed)
    frames, step_s, speeds = [], [], []
    for slot in range(cfg.slots):
        t0 = time.perf_counter()
        world.step_slot()
        step_s.append(time.perf_counter() - t0)
        speeds.append(float(np.mean(np.abs(world._vehicle_state()[2]))))
        if (slot + 1) % cfg.scan_every == 0:
            frames.append(frame_counts(world, lidar, cfg.grid))
    result = {
        "preset": preset,
        "seed": seed,
        "world_digest": world_digest(preset, seed),
        "moving": world.num_moving,
        "parked": len(world.vehicle_body) - world.num_moving,
        "frames": {k: [f.get(k, 0.0) for f in frames] for k in frames[0]},
        "step_s": step_s,
        "mean_speed_mps": speeds,
        "max_standing_s": float(world.max_standing_s.max()) if world.num_moving else 0.0,
        "red_crossings": len(world.controller.stop_lines.red_crossings),
        "warnings": world.warnings(),
    }
    write_text_atomic(path, json.dumps(to_jsonable(result)))
    return 1


def _per_seed(part: dict) -> dict[str, float]:
    """The values of one (preset, seed): shares pooled over its frames."""
    f = {k: np.asarray(v) for k, v in part["frames"].items()}
    coop = max(f["coop_gt"].sum(), 1.0)
    out = {
        "vehicles_in_grid": float(f["in_grid"].mean()),
        "coop_gt": float(f["coop_gt"].mean()),
        "share_not_by_ego": float(f["not_by_ego"].sum() / coop),
        "share_only_uav_or_rsu": float(f["only_uav_or_rsu"].sum() / coop),
        "share_only_uav": float(f["only_uav"].sum() / coop),
        "share_only_rsu": float(f["only_rsu"].sum() / coop),
        "ms_per_slot": 1e3 * float(np.mean(part["step_s"])),
        "ms_per_moving_vehicle_slot": 1e3 * float(np.mean(part["step_s"])) / max(part["moving"], 1),
        "mean_speed_mps": float(np.mean(part["mean_speed_mps"])),
    }
    if "links_los" in f:
        links = f["links_los"] + f["links_nlosv"] + f["links_nlos"]
        total = max(links.sum(), 1.0)
        out |= {
            "links_los": float(f["links_los"].sum() / total),
            "links_nlosv": float(f["links_nlosv"].sum() / total),
            "links_nlos": float(f["links_nlos"].sum() / total),
            "slots_with_nlos": float(np.mean(f["links_nlos"] > 0)),
            "slots_with_nlosv": float(np.mean(f["links_nlosv"] > 0)),
        }
    return out


def summarize(parts: list[dict]) -> dict:
    """Mean and standard deviation over seeds, per preset."""
    out = {}
    for preset in dict.fromkeys(p["preset"] for p in parts):
        mine = [p for p in parts if p["preset"] == preset]
        rows = [_per_seed(p) for p in mine]
        out[preset] = {
            "seeds": [p["seed"] for p in mine],
            "moving": mine[0]["moving"],
            "parked": mine[0]["parked"],
            "mean": {k: float(np.mean([r[k] for r in rows])) for k in rows[0]},
            "std": {k: float(np.std([r[k] for r in rows])) for k in rows[0]},
            "max_standing_s": max(p["max_standing_s"] for p in mine),
            "red_crossings": sum(p["red_crossings"] for p in mine),
            "warnings": sorted({w for p in mine for w in p["warnings"]}),
        }
    return out


URBAN_TARGETS = (
    ("vehicles_in_grid", ">=", 30.0, "vehicles per frame in the ego's grid"),
    ("share_not_by_ego", ">=", 0.35, "share of the cooperative ground truth the ego does not hit"),
    ("share_only_uav_or_rsu", ">=", 0.10, "share hit only by a UAV or the RSU"),
    ("slots_with_nlos", ">=", 0.10, "slots with an NLoS CAV-CAV link"),
    ("slots_with_nlosv", ">=", 0.10, "slots with an NLoSv CAV-CAV link"),
)


def run_scenario_stats(cfg: ScenarioStatsCfg) -> dict:
    parts_dir = cfg.out / "parts"
    parts_dir.mkdir(parents=True, exist_ok=True)
    key = {"version": STATS_VERSION, "slots": cfg.slots, "scan_every": cfg.scan_every,
           "grid": asdict(cfg.grid), "lidar": asdict(cfg.lidar)}  # fmt: skip
    meta = cfg.out / "meta.json"
    if meta.exists() and json.loads(meta.read_text()) != to_jsonable(key):
        raise ValueError(f"{meta}: the folder holds statistics made with other settings; use another --out")
    write_text_atomic(meta, json.dumps(to_jsonable(key), indent=2))
    jobs = [(cfg, p, cfg.seed + k, parts_dir / f"{p}_seed{cfg.seed + k}.json")
            for p in cfg.presets for k in range(cfg.seeds)]  # fmt: skip
    todo = [j for j in jobs if not part_is_current(j[3], j[1], j[2])]
    bar = tqdm(total=len(todo), desc="scene stats", unit="world", disable=not cfg.progress)
    if todo and cfg.workers > 1:  # the first job compiles the LiDAR kernels into Warp's cache for the workers
        bar.update(_job(todo.pop(0)))
    run_jobs(_job, todo, cfg.workers, bar)
    bar.close()
    summary = summarize([json.loads(j[3].read_text()) for j in jobs])
    payload = {"benchmark": "scene-stats", "machine": machine(), "config": to_jsonable(key) | {
        "presets": list(cfg.presets), "seeds": cfg.seeds, "seed": cfg.seed}, "presets": summary}  # fmt: skip
    write_text_atomic(cfg.out / "scenarios.json", json.dumps(payload, indent=2))
    _print(summary)
    print(f"wrote {cfg.out / 'scenarios.json'}")
    if cfg.doc is not None:
        cfg.doc.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(cfg.doc, scenarios_markdown(payload, cfg))
        print(f"wrote {cfg.doc}")
    return payload


ROWS = (
    ("vehicles_in_grid", "vehicles per frame in the ego's grid", "{:.1f}"),
    ("coop_gt", "cooperative ground truth per frame", "{:.1f}"),
    ("share_not_by_ego", "share of it the ego's LiDAR does not hit", "{:.1%}"),
    ("share_only_uav_or_rsu", "share no CAV hits but a UAV or the RSU does", "{:.1%}"),
    ("share_only_uav", "share only a UAV hits", "{:.1%}"),
    ("share_only_rsu", "share only the RSU hits", "{:.1%}"),
    ("links_los", "CAV-CAV links LoS", "{:.1%}"),
    ("links_nlosv", "CAV-CAV links NLoSv", "{:.1%}"),
    ("links_nlos", "CAV-CAV links NLoS", "{:.1%}"),
    ("slots_with_nlosv", "slots with an NLoSv link", "{:.1%}"),
    ("slots_with_nlos", "slots with an NLoS link", "{:.1%}"),
    ("mean_speed_mps", "mean speed of the moving vehicles [m/s]", "{:.1f}"),
    ("ms_per_slot", "physics + controllers per slot [ms]", "{:.1f}"),
    ("ms_per_moving_vehicle_slot", "... per moving vehicle [ms]", "{:.3f}"),
)


def _cell(stats: dict, key: str, form: str) -> str:
    if key not in stats["mean"]:
        return "-"
    return f"{form.format(stats['mean'][key])} ± {form.format(stats['std'][key])}"


def _table(summary: dict) -> tuple[list[dict], list[str]]:
    cols = ["measure", *summary]
    rows = [{"measure": label, **{p: _cell(s, key, form) for p, s in summary.items()}} for key, label, form in ROWS]
    return rows, cols


def _print(summary: dict) -> None:
    rows, cols = _table(summary)
    print_table(rows, cols)


def scenarios_markdown(payload: dict, cfg: ScenarioStatsCfg) -> str:
    """The page docs/scenarios.md: the presets, their statistics and the urban targets."""
    summary, m = payload["presets"], payload["machine"]
    rows, cols = _table(summary)
    lines = [
        "# Scenarios",
        "",
        "A preset names a scene with its traffic, agents and signals (`agcp_mj/presets.py`); every command that",
        "builds a world takes `--world.preset NAME`. Every preset has Table I's agents (5 CAVs, 2 UAVs, 1 RSU).",
        "",
        "| preset | scene | what it is for |",
        "| --- | --- | --- |",
        *(f"| `{name}` | {scene} | {summary} |" for name, (scene, summary) in PRESET_SUMMARIES.items()),
        "",
        "## Statistics",
        "",
        f"Mean ± standard deviation over {cfg.seeds} seeds ({cfg.seed}..{cfg.seed + cfg.seeds - 1}) of "
        f"{cfg.slots} slots each, every agent scanned every {cfg.scan_every} slot(s); the grid is the "
        f"detector's ({cfg.grid.x_range_m[1] - cfg.grid.x_range_m[0]:.1f} x "
        f"{cfg.grid.y_range_m[1] - cfg.grid.y_range_m[0]:.0f} m around the ego). The cooperative ground truth "
        "is what the detector is scored on: vehicles in the grid that at least one agent's LiDAR hits.",
        "",
        "| " + " | ".join(cols) + " |",
        "| " + " | ".join("---" for _ in cols) + " |",
        *("| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows),
        "",
        "| preset | moving vehicles | parked | longest stand of a vehicle [s] | stop lines crossed on red | "
        "MuJoCo warnings |",
        "| --- | --- | --- | --- | --- | --- |",
        *(
            f"| `{p}` | {s['moving']} | {s['parked']} | {s['max_standing_s']:.1f} | {s['red_crossings']} | "
            f"{', '.join(s['warnings']) or 'none'} |"
            for p, s in summary.items()
        ),
        "",
    ]
    if "urban" in summary:
        mean = summary["urban"]["mean"]
        lines += [
            "## Targets of the urban preset",
            "",
            "| measure | target | measured | |",
            "| --- | --- | --- | --- |",
        ]
        for key, op, value, label in URBAN_TARGETS:
            got = mean.get(key, float("nan"))
            ok = got >= value if op == ">=" else got <= value
            form = "{:.1f}" if value >= 1 else "{:.1%}"
            lines.append(f"| {label} | {op} {form.format(value)} | {form.format(got)} | {'met' if ok else 'missed'} |")
        lines.append("")
    lines += [
        "## How these figures were made",
        "",
        "```bash",
        f"agcp scene stats --seeds {cfg.seeds} --slots {cfg.slots} --scan-every {cfg.scan_every} "
        f"--workers {cfg.workers} --doc docs/scenarios.md",
        "```",
        "",
        f"on {m['cpu']} ({m['cores']} cores), MuJoCo {m['mujoco']}, {m['date'][:10]}; the wall times depend on the "
        f"machine and on the {cfg.workers} job(s) running side by side. `agcp bench physics --world.preset urban` "
        "compares the physics cost with the expressway's in one quiet run. The longest stand above covers the "
        f"{cfg.slots} slots measured; ten simulated minutes of the urban traffic (contacts, red crossings, "
        "standing against the signal cycle, lateral error in turns) are the slow tests of "
        "`tests/scene/test_urban.py`.",
        "",
    ]
    return "\n".join(lines)
