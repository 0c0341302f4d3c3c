"""Tiny scene factories for tests: inline MJCF with a road, lanes and optional extras."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agcp_mj.paths import asset_path
from agcp_mj.scene.config import RsuCfg, TrafficCfg, UavCfg, WorldCfg

MATERIALS = asset_path("mjcf", "materials.xml")


def fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in np.asarray(values, dtype=float).ravel())


def circle(radius_m: float, n: int = 72, center=(0.0, 0.0)) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([center[0] + radius_m * np.cos(th), center[1] + radius_m * np.sin(th)], axis=1)


def scene_xml(
    lanes: dict[str, tuple[np.ndarray, str]],
    *,
    road: str = '<geom name="road:all" type="plane" size="0 0 1" contype="0" conaffinity="0" group="2"/>',
    body: str = "",
    custom: str = "",
    routes: dict[str, np.ndarray] | None = None,
) -> str:
    """An MJCF scene: ground plane, a road surface, lanes ``{name: (vertices [P, 2], meta text)}``."""
    lane_xml = "".join(
        f'<numeric name="lane:{n}" data="{fmt(p)}"/>' + (f'<text name="lane:{n}" data="{m}"/>' if m else "")
        for n, (p, m) in lanes.items()
    )
    route_xml = "".join(f'<numeric name="route:{n}" data="{fmt(p)}"/>' for n, p in (routes or {}).items())
    return f"""<mujoco model="test">
  <include file="{MATERIALS}"/>
  <option timestep="0.005" integrator="implicitfast"/>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" contype="1" conaffinity="0" material="ground"/>
    {road}
    {body}
  </worldbody>
  <custom>{lane_xml}{route_xml}{custom}</custom>
</mujoco>"""


def write_scene(tmp_path: Path, xml: str, name: str = "scene.xml") -> Path:
    path = tmp_path / name
    path.write_text(xml)
    return path


def world_cfg(
    scene: Path,
    *,
    seed: int = 0,
    traffic: dict | None = None,
    uav: dict | None = None,
    rsu: dict | None = None,
    **overrides,
) -> WorldCfg:
    """A WorldCfg with small defaults (one ego, nothing else) and ``**overrides``."""
    t = {"num_cavs": 1, "num_background": 0, "ego_lane": "main", "ego_start_s_m": (5.0, 5.0)} | (traffic or {})
    return WorldCfg(
        scene=scene,
        seed=seed,
        traffic=TrafficCfg(**t),
        uav=UavCfg(**({"num_uavs": 0} | (uav or {}))),
        rsu=RsuCfg(**({"num_rsus": 0} | (rsu or {}))),
        **overrides,
    )


HEADINGS = {"e": 0.0, "n": np.pi / 2, "w": np.pi, "s": -np.pi / 2}
LEFT_OF = {"e": "n", "n": "w", "w": "s", "s": "e"}
RIGHT_OF = {v: k for k, v in LEFT_OF.items()}


def plus_junction_lanes(
    *, arm_m: float = 100.0, stop_m: float = 20.0, phases: dict[str, int] | None = None, speed_mps: float = 12.0
) -> dict[str, tuple[np.ndarray, str]]:
    """Lanes of one four-way junction at the origin, one lane each way (right-hand traffic, 1.75 m off the
    centre lines): ``in_<d>`` ends at the stop line ``stop_m`` before the centre (driving in direction d),
    ``out_<d>`` starts ``stop_m`` past it, connectors ``j_<d>_<s|l|r>`` (straight, left, right) between them.
    ``phases``: the signal phase of each approach (``{"e": 0, "w": 0, "n": 1, "s": 1}``); none: no signals."""
    from agcp_mj.scene.lanes import connector_polyline

    def ends(d: str, start: float, end: float) -> np.ndarray:
        h = HEADINGS[d]
        fwd, right = np.array([np.cos(h), np.sin(h)]), np.array([np.sin(h), -np.cos(h)])
        return np.stack([fwd * start + right * 1.75, fwd * end + right * 1.75])

    lanes = {}
    for d in HEADINGS:
        moves = {"s": d, "l": LEFT_OF[d], "r": RIGHT_OF[d]}
        meta = f"speed_limit_mps={speed_mps} next=" + ",".join(f"j_{d}_{m}" for m in moves)
        if phases is not None:
            meta += f" signal=j/{phases[d]}"
        lanes[f"in_{d}"] = (ends(d, -stop_m - arm_m, -stop_m), meta)
        lanes[f"out_{d}"] = (ends(d, stop_m, stop_m + arm_m), f"speed_limit_mps={speed_mps}")
    for d in HEADINGS:
        for m, d_out in (("s", d), ("l", LEFT_OF[d]), ("r", RIGHT_OF[d])):
            pts, peak = connector_polyline(lanes[f"in_{d}"][0][-1], lanes[f"out_{d_out}"][0][0], HEADINGS[d])
            limit = speed_mps if peak == 0 else min(speed_mps, float(np.sqrt(2.5 / peak)))
            lanes[f"j_{d}_{m}"] = (pts, f"speed_limit_mps={limit:.3g} next=out_{d_out} junction=j")
    return lanes


PLUS_ROADS = (
    '<geom name="road:ew" type="box" size="130 8 0.01" pos="0 0 0.01" contype="0" conaffinity="0" group="2"/>'
    '<geom name="road:ns" type="box" size="8 130 0.01" pos="0 0 0.01" contype="0" conaffinity="0" group="2"/>'
)
"""Road surfaces under ``plus_junction_lanes`` (arms up to 120 m from the centre)."""
