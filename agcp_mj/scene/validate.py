"""``agcp scene validate``: scene files checked against the conventions of docs/scene-authoring.md and,
optionally, composed into a world whose every LiDAR is set up (what ``agcp demo`` and the recordings do
first)."""

from __future__ import annotations

import sys

from agcp_mj.lidar import WorldLidar
from agcp_mj.scene.config import ValidateCfg
from agcp_mj.scene.scenefile import SceneError, SceneInfo, read_scene
from agcp_mj.scene.world import World


def validate_scenes(cfg: ValidateCfg) -> None:
    """Checks scene files: a summary line for each good one; one line naming the problem for each broken
    one and exit status 1 (2 when no file is named)."""

    if not cfg.scenes:
        print("error: scene validate: name at least one scene file", file=sys.stderr)
        raise SystemExit(2)
    failed = 0
    for path in cfg.scenes:
        try:
            info = read_scene(path)
            print(f"{path}: OK: {_scene_summary(info)}")
            if cfg.build:
                world = World.from_mjcf(path, cfg.world)
                lidar = WorldLidar(world, cfg.lidar)
                print(
                    f"{path}: OK: composed world with {len(world.plan.vehicles)} vehicles, "
                    f"{len(world.plan.uavs)} UAVs, {len(world.plan.rsus)} RSUs ({world.model.nbody} bodies), "
                    f"{len(lidar.agents)} LiDARs"
                )
        except (SceneError, ValueError) as exc:
            failed += 1
            print(f"error: {exc}", file=sys.stderr)
    if failed:
        raise SystemExit(1)


def _scene_summary(info: SceneInfo) -> str:
    """One line: the lanes (each named when there are few), junctions, parking, routes, RSU places."""
    connectors = [lane for lane in info.lanes if lane.junction is not None]
    streets = [lane for lane in info.lanes if lane.junction is None]
    if len(info.lanes) <= 12:
        lanes = "lanes " + ", ".join(f"{lane.name} ({lane.length_m:.0f} m)" for lane in info.lanes)
    else:
        km = sum(lane.length_m for lane in streets) / 1e3
        lanes = f"{len(streets)} lanes ({km:.1f} km)"
    if connectors:
        lanes += f", {len(connectors)} connectors through {len({c.junction for c in connectors})} junctions"
    parts = [lanes, f"{len(info.junctions)} signalled junctions"] if info.junctions else [lanes]
    if info.parking:
        parts.append(f"{len(info.parking)} parking rows ({sum(r.length_m for r in info.parking) / 1e3:.1f} km)")
    parts += [
        f"routes {', '.join(info.routes) or 'none'}",
        f"{len(info.rsu_places)} RSU places",
        f"{len(info.roads)} road surfaces",
    ]
    return "; ".join(parts)
