"""Reading and validating a scene MJCF: lanes, routes, road surfaces, RSU places.

The naming conventions (see docs/scene-authoring.md):

- ``<numeric name="lane:<id>" data="x0 y0 x1 y1 ...">``: a lane centre line (world frame, metres, >= 2
  vertices, in driving direction). Optional ``<text name="lane:<id>" data="key=value ...">`` with keys
  ``speed_limit_mps``, ``merge_into`` (the lane it ends into), ``closed`` (1 for a loop), ``next`` (the
  lanes, comma-separated, that start where it ends), ``signal`` (``<junction>/<phase>``: its end is that
  signal's stop line) and ``junction`` (it is a connector through that junction).
- ``<text name="junction:<id>" data="offset_s=...">``: optional settings of a signalled junction.
- ``<numeric name="parking:<id>" data="x0 y0 x1 y1 ...">``: a parking row along a curb (vehicles face its
  direction).
- ``<numeric name="route:<id>" data="x0 y0 x1 y1 ...">``: a UAV patrol route (flown at the UAV's altitude).
- geoms named ``road:<id>`` (boxes or planes): the drivable surface; every lane must lie on one.
- sites named ``mount:rsu:<k>``: where the builder places RSUs (x axis towards the road).
- bodies named ``agent:rsu:<id>`` holding a site ``agent:rsu:<id>/lidar``: hand-built static RSUs.

Every problem raises ``SceneError`` naming the element, before MuJoCo is asked to simulate anything.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from agcp_mj.agents import AGENT_NAMES, AGENT_TYPES
from agcp_mj.scene.junctions import Topology
from agcp_mj.scene.lanes import Lane, LaneNetwork

LANE_KEYS = {"speed_limit_mps": float, "merge_into": str, "closed": int, "next": str, "signal": str, "junction": str}
JUNCTION_KEYS = {"offset_s": float}
MOUNT_TYPES = ("rsu",)
"""Agent types the builder places on ``mount:<type>:<k>`` sites."""
STATIC_AGENT_TYPES = tuple(t.name for t in AGENT_TYPES if t.static)
"""Agent types that a scene may contain as hand-built bodies (``agent:<type>:<id>``)."""
ROAD_TOLERANCE_M = 0.25
JOINT_TOLERANCE_M = 0.5
"""A lane's successors must start within this distance of its end ..."""
JOINT_TOLERANCE_DEG = 10.0
"""... and within this angle of its end heading."""


class SceneError(ValueError):
    """A scene file that breaks the conventions; the message names the file and the element."""


@dataclass(frozen=True)
class Place:
    """A pose in the world frame where an agent stands (an RSU mount or a hand-built agent's LiDAR)."""

    name: str
    pos: np.ndarray
    """[3] metres."""
    quat: np.ndarray
    """[4] wxyz."""
    body: str | None = None
    """Name of the hand-built agent body, ``None`` for a mount site."""


@dataclass(frozen=True)
class RoadPatch:
    """Footprint of a ``road:*`` geom: centre [2], half extents [2] (inf for a plane), yaw."""

    name: str
    center: np.ndarray
    half: np.ndarray
    yaw: float

    def contains(self, xy: np.ndarray, tol: float = ROAD_TOLERANCE_M) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        d = xy - self.center
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        return np.all(np.abs(local) <= self.half + tol, axis=1)


@dataclass
class SceneInfo:
    """What the builder needs from a validated scene file."""

    path: Path
    lanes: list[Lane]
    routes: dict[str, np.ndarray]
    roads: list[RoadPatch]
    rsu_places: list[Place]
    """Hand-built RSUs first (by name), then mounts in the order of their index."""
    parking: list[Lane] = field(default_factory=list)
    """Parking rows (``parking:<id>``), as lanes in the direction parked vehicles face."""
    junctions: dict[str, float] = field(default_factory=dict)
    """Signalled junctions (named by a ``signal`` of some lane) and their cycle offsets [s]."""


def _fail(path: Path, message: str) -> SceneError:
    return SceneError(f"{path}: {message}")


def _parse_meta(path: Path, element: str, text: str, keys: dict) -> dict:
    meta = {}
    for token in text.split():
        key, sep, value = token.partition("=")
        if not sep or key not in keys:
            raise _fail(path, f"text '{element}': bad entry {token!r}; expected key=value with key in {sorted(keys)}")
        try:
            meta[key] = keys[key](value)
        except ValueError as exc:
            raise _fail(path, f"text '{element}': {key}={value!r} is not a {keys[key].__name__}") from exc
    return meta


def _polyline(path: Path, element: str, data: np.ndarray) -> np.ndarray:
    data = np.asarray(data, dtype=float)
    if data.size < 4 or data.size % 2:
        raise _fail(path, f"numeric '{element}': needs an even number >= 4 of values (x y pairs), got {data.size}")
    if not np.all(np.isfinite(data)):
        raise _fail(path, f"numeric '{element}': values must be finite")
    pts = data.reshape(-1, 2)
    if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) < 1e-3):
        raise _fail(path, f"numeric '{element}': two consecutive vertices coincide")
    return pts


def _signal(path: Path, name: str, value: str | None) -> tuple[str, int] | None:
    if value is None:
        return None
    junction, sep, phase = value.partition("/")
    if not sep or not junction or not phase.isdigit():
        raise _fail(path, f"lane '{name}': signal={value!r} must be <junction>/<phase>, e.g. signal=j0/2")
    return junction, int(phase)


def _lanes(path: Path, spec: mujoco.MjSpec) -> list[Lane]:
    metas = {t.name[5:]: _parse_meta(path, t.name, t.data, LANE_KEYS) for t in spec.texts if t.name.startswith("lane:")}
    raw = {n.name[5:]: _polyline(path, n.name, n.data) for n in spec.numerics if n.name.startswith("lane:")}
    if not raw:
        raise _fail(path, 'no lane: add at least one <numeric name="lane:<id>" data="x0 y0 x1 y1 ..."/>')
    for name in metas:
        if name not in raw:
            raise _fail(path, f"text 'lane:{name}' describes a missing lane (no numeric 'lane:{name}')")
    lanes = []
    for name, pts in raw.items():
        meta = metas.get(name, {})
        target = meta.get("merge_into")
        if target is not None and target not in raw:
            raise _fail(path, f"lane '{name}' merges into missing lane '{target}'")
        if target == name:
            raise _fail(path, f"lane '{name}' merges into itself")
        closed = bool(meta.get("closed", 0))
        if closed and target is not None:
            raise _fail(path, f"lane '{name}': a closed lane cannot merge into another")
        successors = tuple(n for n in meta.get("next", "").split(",") if n)
        for other in successors:
            if other not in raw:
                raise _fail(path, f"lane '{name}' continues into missing lane '{other}'")
        if successors and (closed or target is not None):
            raise _fail(path, f"lane '{name}': next= excludes closed=1 and merge_into=")
        signal = _signal(path, name, meta.get("signal"))
        if signal is not None and not successors:
            raise _fail(path, f"lane '{name}': a signal's stop line must lead somewhere (add next=...)")
        speed = meta.get("speed_limit_mps", 27.8)
        if speed <= 0:
            raise _fail(path, f"lane '{name}': speed_limit_mps must be > 0, got {speed}")
        lanes.append(
            Lane.from_polyline(
                name,
                pts,
                closed=closed,
                speed_limit_mps=speed,
                merge_into=target,
                successors=successors,
                signal=signal,
                junction=meta.get("junction"),
            )
        )
    _check_joints(path, {lane.name: lane for lane in lanes})
    return lanes


def _check_joints(path: Path, lanes: dict[str, Lane]) -> None:
    """Every successor starts where its lane ends, in the direction the lane ends in."""
    for lane in lanes.values():
        for name in lane.successors:
            other = lanes[name]
            gap = float(np.linalg.norm(other.points[0] - lane.points[-1]))
            if gap > JOINT_TOLERANCE_M:
                raise _fail(
                    path,
                    f"lane '{lane.name}' continues into '{name}', which starts {gap:.2f} m from where "
                    f"'{lane.name}' ends (at most {JOINT_TOLERANCE_M} m)",
                )
            turn = abs(np.degrees(np.angle(np.exp(1j * (other.heading[0] - lane.heading[-1])))))
            if turn > JOINT_TOLERANCE_DEG:
                raise _fail(
                    path,
                    f"lane '{lane.name}' continues into '{name}' with a {turn:.0f} deg kink "
                    f"(at most {JOINT_TOLERANCE_DEG:.0f} deg)",
                )


def _junctions(path: Path, spec: mujoco.MjSpec, lanes: list[Lane]) -> dict[str, float]:
    """Signalled junctions and their offsets; every junction's phases 0..P-1 each hold a lane."""
    phases: dict[str, set[int]] = {}
    for lane in lanes:
        if lane.signal is not None:
            phases.setdefault(lane.signal[0], set()).add(lane.signal[1])
    offsets = {}
    for t in spec.texts:
        if not t.name.startswith("junction:"):
            continue
        name = t.name[9:]
        meta = _parse_meta(path, t.name, t.data, JUNCTION_KEYS)
        if name not in phases:
            raise _fail(path, f"text 'junction:{name}' describes a junction no lane signals (no signal={name}/...)")
        offsets[name] = meta.get("offset_s", 0.0)
    for name, used in sorted(phases.items()):
        missing = sorted(set(range(max(used) + 1)) - used)
        if missing:
            raise _fail(
                path, f"junction '{name}': no lane has the signal of phase {missing[0]} (phases 0..{max(used)})"
            )
    return {name: offsets.get(name, 0.0) for name in sorted(phases)}


def _parking(path: Path, spec: mujoco.MjSpec) -> list[Lane]:
    rows = []
    for n in spec.numerics:
        if n.name.startswith("parking:"):
            rows.append(Lane.from_polyline(n.name[8:], _polyline(path, n.name, n.data)))
    return rows


def _roads(model: mujoco.MjModel, data: mujoco.MjData) -> list[RoadPatch]:
    roads = []
    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith("road:"):
            continue
        xmat = data.geom_xmat[g].reshape(3, 3)
        yaw = float(np.arctan2(xmat[1, 0], xmat[0, 0]))
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            sx, sy = model.geom_size[g, :2]
            half = np.array([sx if sx > 0 else np.inf, sy if sy > 0 else np.inf])
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            half = model.geom_size[g, :2].copy()
        else:
            raise SceneError(f"geom '{name}': road surfaces must be boxes or planes")
        roads.append(RoadPatch(name, data.geom_xpos[g, :2].copy(), half, yaw))
    return roads


def _check_lanes_on_road(path: Path, lanes: list[Lane], roads: list[RoadPatch], what: str = "lane") -> None:
    if not roads:
        raise _fail(path, "no road surface: name the drivable geoms 'road:<id>' (boxes or planes)")
    for lane in lanes:
        pts = lane.points[:: max(1, int(2.0 / lane.spacing_m))]
        on = np.zeros(len(pts), dtype=bool)
        for road in roads:
            on |= road.contains(pts)
        if not on.all():
            x, y = pts[np.argmin(on)]
            raise _fail(
                path,
                f"{what} '{lane.name}' leaves the road at (x, y) = ({x:.1f}, {y:.1f}) m: no 'road:*' geom under it",
            )


def _agent_name(path: Path, kind: str, name: str, allowed: tuple[str, ...]) -> tuple[str, str]:
    parts = name.split(":")
    if len(parts) != 3 or not parts[2]:
        raise _fail(path, f"{kind} '{name}': expected '{parts[0]}:<type>:<id>'")
    if parts[1] not in AGENT_NAMES:
        raise _fail(path, f"{kind} '{name}': unknown agent type '{parts[1]}' (known: {', '.join(AGENT_NAMES)})")
    if parts[1] not in allowed:
        raise _fail(
            path,
            f"{kind} '{name}': agents of type '{parts[1]}' are added by the builder from config; "
            f"a scene may only hold {', '.join(allowed)}",
        )
    return parts[1], parts[2]


def _rsu_places(path: Path, model: mujoco.MjModel, data: mujoco.MjData) -> list[Place]:
    hand_built, mounts = [], []
    for b in range(model.nbody):
        name = model.body(b).name
        if not name.startswith("agent:"):
            continue
        _agent_name(path, "body", name, STATIC_AGENT_TYPES)
        site_name = f"{name}/lidar"
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
        if site < 0:
            raise _fail(path, f"body '{name}': missing LiDAR site '{site_name}'")
        if model.site_bodyid[site] != b:
            raise _fail(path, f"site '{site_name}' must belong to body '{name}'")
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[site])
        hand_built.append(Place(name, data.site_xpos[site].copy(), quat, body=name))
    for s in range(model.nsite):
        name = model.site(s).name
        if not name.startswith("mount:"):
            continue
        _, index = _agent_name(path, "site", name, MOUNT_TYPES)
        if not index.isdigit():
            raise _fail(path, f"site '{name}': mount index must be a number")
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[s])
        mounts.append((int(index), Place(name, data.site_xpos[s].copy(), quat)))
    return sorted(hand_built, key=lambda p: p.name) + [p for _, p in sorted(mounts, key=lambda t: t[0])]


def load_scene_spec(path: str | Path) -> mujoco.MjSpec:
    """Parses a scene file into an ``MjSpec``; a parse error becomes a ``SceneError`` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: no such scene file")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise SceneError(f"{path}: not a valid MJCF file: {exc}") from exc


def read_scene(path: str | Path, spec: mujoco.MjSpec | None = None) -> SceneInfo:
    """Validates a scene file and reads its lanes, junctions, parking rows, routes, road surfaces and RSU
    places."""
    path = Path(path)
    spec = load_scene_spec(path) if spec is None else spec
    lanes = _lanes(path, spec)
    junctions = _junctions(path, spec, lanes)
    if junctions:  # conflicting connectors that get green together must be able to give way
        network = LaneNetwork(lanes)
        try:
            Topology(network).bind_signals(network, list(junctions))
        except ValueError as exc:
            raise _fail(path, str(exc)) from exc
    parking = _parking(path, spec)
    routes = {n.name[6:]: _polyline(path, n.name, n.data) for n in spec.numerics if n.name.startswith("route:")}
    try:
        model = spec.copy().compile()
    except ValueError as exc:
        raise SceneError(f"{path}: MuJoCo cannot compile the scene: {exc}") from exc
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    roads = _roads(model, data)
    _check_lanes_on_road(path, lanes, roads)
    _check_lanes_on_road(path, parking, roads, what="parking row")
    return SceneInfo(path, lanes, routes, roads, _rsu_places(path, model, data), parking, junctions)
