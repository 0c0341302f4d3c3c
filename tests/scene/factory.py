"""Tiny scene factories for tests: inline MJCF with a road, lanes and optional extras."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agcp_mj.config import RsuCfg, TrafficCfg, UavCfg, WorldCfg
from agcp_mj.paths import asset_path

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
