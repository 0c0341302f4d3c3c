"""Writes assets/scenes/urban.xml, the urban road network, from a few documented numbers.

The XML is the shipped artifact (users read and copy it); this script records how its geometry was laid
out, so that the numbers below can be changed and the scene regenerated:

    python tools/gen_urban.py            # rewrites assets/scenes/urban.xml
    python tools/gen_urban.py OUT.xml    # writes it elsewhere

Layout (world frame, metres, x east, y north, right-hand traffic): a grid of 4 x 4 streets 100 m apart
(3 x 3 inner blocks), every street two 3.5 m lanes each way with a 2.5 m parking strip and a 3 m sidewalk on
both sides, extended 80 m beyond the outer junctions to the map edge. Each of the 16 four-way junctions has
a connector lane for every movement (left from the inner lane, straight from both, right from the outer
lane) with continuous curvature, stop lines 20 m from its centre and two signal phases (east-west, then
north-south, in step at every junction; a left turn gives way to oncoming traffic). Buildings 10-60 m tall
(at most 25 m at the corners) line every block face from the back of the sidewalk, 12.5 m off the street
centre line, so a vehicle at a stop line does not see into the cross street; parking rows run along 70 % of
the curbs; an RSU mount stands at a corner of every junction (mount 0 at the junction the ego drives
towards); two UAV patrol routes follow the streets the ego starts on.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from agcp_mj.scene.lanes import connector_polyline

STREETS = 4
SPACING_M = 100.0
STUB_M = 80.0
LANE_WIDTH_M = 3.5
LANES = 2
STOP_LINE_M = 20.0
"""Distance from a junction's centre to its stop lines (and to where its exit lanes start)."""
PARKING_WIDTH_M = 2.5
SIDEWALK_WIDTH_M = 3.0
BUILDING_LINE_M = 12.5
"""Nearest distance of a building face from the street centre line (the back of the sidewalk)."""
CORNER_M = 30.0
"""Buildings within this distance of a junction's centre (both ways) are at most ``CORNER_HEIGHT_M`` tall,
so that a UAV escorting a turning vehicle at 30 m or more never meets one."""
CORNER_HEIGHT_M = 25.0
BUILDING_DEPTH_M = (12.0, 28.0)
BUILDING_FRONTAGE_M = (14.0, 40.0)
BUILDING_HEIGHT_M = (10.0, 60.0)
SPEED_LIMIT_MPS = 13.9  # 50 km/h
TURN_LATERAL_ACCEL_MPS2 = 2.5
"""Connector speed limits: lateral acceleration at the tightest point of the turn."""
PARKING_CLEAR_M = 4.0
"""Parking rows stop this far from stop lines and from where exit lanes begin."""
PARKING_SHARE = 0.7
SEED = 11

CENTRES = (np.arange(STREETS) - (STREETS - 1) / 2) * SPACING_M
EDGE_M = CENTRES[-1] + STOP_LINE_M + STUB_M
CARRIAGEWAY_M = LANES * LANE_WIDTH_M
HEADINGS = {"e": (1.0, 0.0), "n": (0.0, 1.0), "w": (-1.0, 0.0), "s": (0.0, -1.0)}
LEFT = {"e": "n", "n": "w", "w": "s", "s": "e"}
RIGHT = {v: k for k, v in LEFT.items()}
PHASES = {"e": 0, "w": 0, "n": 1, "s": 1}
"""Signal phase of each approach: east-west first, then north-south (left turns give way to oncoming
traffic)."""


def fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in np.asarray(values, dtype=float).ravel())


def lane_offset(k: int) -> float:
    """Distance of lane k (0 next to the centre line) from the street centre line."""
    return (k + 0.5) * LANE_WIDTH_M


def right_of(d: str) -> np.ndarray:
    hx, hy = HEADINGS[d]
    return np.array([hy, -hx])


def street_of(d: str) -> str:
    return "ew" if d in "ew" else "ns"


def segment_bounds() -> list[tuple[float, float]]:
    """(start, end) along a street of its five segments, west/south first."""
    cuts = [-EDGE_M, *[c for x in CENTRES for c in (x - STOP_LINE_M, x + STOP_LINE_M)], EDGE_M]
    return [(cuts[2 * i], cuts[2 * i + 1]) for i in range(STREETS + 1)]


def lane_name(street: int, seg: int, d: str, k: int) -> str:
    return f"{street_of(d)}{street}_{seg}_{d}{k}"


def lane_points(street: int, seg: int, d: str, k: int) -> np.ndarray:
    """Start and end [2, 2] of a straight lane of one segment."""
    u0, u1 = segment_bounds()[seg]
    if d in "ws":
        u0, u1 = u1, u0
    centre = CENTRES[street]
    off = right_of(d) * lane_offset(k)
    if d in "ew":
        return np.array([[u0, centre], [u1, centre]]) + off
    return np.array([[centre, u0], [centre, u1]]) + off


def approach(c: int, r: int, d: str, k: int) -> str:
    """The lane driving in direction d that ends at junction (c, r)."""
    if d == "e":
        return lane_name(r, c, d, k)
    if d == "w":
        return lane_name(r, c + 1, d, k)
    if d == "n":
        return lane_name(c, r, d, k)
    return lane_name(c, r + 1, d, k)


def departure(c: int, r: int, d: str, k: int) -> str:
    """The lane driving in direction d that starts at junction (c, r)."""
    if d == "e":
        return lane_name(r, c + 1, d, k)
    if d == "w":
        return lane_name(r, c, d, k)
    if d == "n":
        return lane_name(c, r + 1, d, k)
    return lane_name(c, r, d, k)


def connector(p0: np.ndarray, p1: np.ndarray, d_in: str) -> tuple[np.ndarray, float]:
    """Centre line [P, 2] from the stop line p0 (heading d_in) to the exit lane's start p1, and its speed
    limit (``TURN_LATERAL_ACCEL_MPS2`` at the tightest point of a turn)."""
    hx, hy = HEADINGS[d_in]
    pts, peak = connector_polyline(p0, p1, math.atan2(hy, hx))
    limit = SPEED_LIMIT_MPS if peak == 0 else min(SPEED_LIMIT_MPS, math.sqrt(TURN_LATERAL_ACCEL_MPS2 / peak))
    return pts, limit


def lanes_xml() -> list[str]:
    """Straight lanes of every segment and the connectors of every junction, with their attributes."""
    out = []
    for d in "enws":
        for street in range(STREETS):
            for seg in range(STREETS + 1):
                for k in range(LANES):
                    name = lane_name(street, seg, d, k)
                    attrs = [f"speed_limit_mps={SPEED_LIMIT_MPS}"]
                    ends_at = _junction_at_end(street, seg, d)
                    if ends_at is not None:
                        c, r = ends_at
                        moves = ["s", "l"] if k == 0 else ["s", "r"]
                        attrs.append("next=" + ",".join(f"j{c}{r}_{d}{k}{m}" for m in moves))
                        attrs.append(f"signal=j{c}{r}/{PHASES[d]}")
                    out.append(f'    <numeric name="lane:{name}" data="{fmt(lane_points(street, seg, d, k))}"/>')
                    out.append(f'    <text name="lane:{name}" data="{" ".join(attrs)}"/>')
    for c in range(STREETS):
        for r in range(STREETS):
            for d in "enws":
                for k in range(LANES):
                    for m in ("s", "l") if k == 0 else ("s", "r"):
                        d_out = {"s": d, "l": LEFT[d], "r": RIGHT[d]}[m]
                        src, dst = approach(c, r, d, k), departure(c, r, d_out, k)
                        p0 = _named_points(src)[-1]
                        p1 = _named_points(dst)[0]
                        pts, limit = connector(p0, p1, d)
                        name = f"j{c}{r}_{d}{k}{m}"
                        out.append(f'    <numeric name="lane:{name}" data="{fmt(pts)}"/>')
                        attrs = f"speed_limit_mps={limit:.3g} next={dst} junction=j{c}{r}"
                        out.append(f'    <text name="lane:{name}" data="{attrs}"/>')
    return out


def _junction_at_end(street: int, seg: int, d: str) -> tuple[int, int] | None:
    """(c, r) of the junction where a lane of this segment and direction ends, or None at the map edge."""
    along = (seg if seg < STREETS else None) if d in "en" else (seg - 1 if seg > 0 else None)
    if along is None:
        return None
    return (along, street) if d in "ew" else (street, along)


def _named_points(name: str) -> np.ndarray:
    street, seg, dk = name[2:].split("_")
    return lane_points(int(street), int(seg), dk[0], int(dk[1]))


def roads_xml() -> list[str]:
    half = CARRIAGEWAY_M + PARKING_WIDTH_M
    out = []
    for i, c in enumerate(CENTRES):
        out.append(
            f'    <geom name="road:ew{i}" class="road" type="box" size="{EDGE_M} {half} 0.01" pos="0 {c:g} 0.01"/>'
        )
        out.append(
            f'    <geom name="road:ns{i}" class="road" type="box" size="{half} {EDGE_M} 0.01" pos="{c:g} 0 0.01"/>'
        )
    return out


def sidewalks_xml() -> list[str]:
    """Raised walks (0.15 m, seen by the LiDAR, no contact) along both sides of every street, between the
    carriageways of the cross streets."""
    inner = CARRIAGEWAY_M + PARKING_WIDTH_M
    mid, half_w = inner + SIDEWALK_WIDTH_M / 2, SIDEWALK_WIDTH_M / 2
    cuts = [-EDGE_M, *[c for x in CENTRES for c in (x - inner, x + inner)], EDGE_M]
    out = []
    for i, c in enumerate(CENTRES):
        for j in range(0, len(cuts), 2):
            u0, u1 = cuts[j], cuts[j + 1]
            um, hl = (u0 + u1) / 2, (u1 - u0) / 2
            for side, sign in (("a", 1.0), ("b", -1.0)):
                out.append(
                    f'    <geom name="sidewalk:ew{i}_{j // 2}{side}" class="walk" type="box" '
                    f'size="{hl:g} {half_w:g} 0.075" pos="{um:g} {c + sign * mid:g} 0.075"/>'
                )
                out.append(
                    f'    <geom name="sidewalk:ns{i}_{j // 2}{side}" class="walk" type="box" '
                    f'size="{half_w:g} {hl:g} 0.075" pos="{c + sign * mid:g} {um:g} 0.075"/>'
                )
    return out


def markings_xml() -> list[str]:
    """Centre lines, lane dividers and stop lines (paint: group 3, invisible to sensors)."""
    out = []
    for street in range(STREETS):
        for seg, (u0, u1) in enumerate(segment_bounds()):
            um, hl = (u0 + u1) / 2, (u1 - u0) / 2
            c = CENTRES[street]
            for tag, off, w in (("c", 0.0, 0.15), ("dp", LANE_WIDTH_M, 0.08), ("dm", -LANE_WIDTH_M, 0.08)):
                out.append(
                    f'    <geom name="marking:ew{street}_{seg}{tag}" class="marking" type="box" '
                    f'size="{hl:g} {w:g} 0.005" pos="{um:g} {c + off:g} 0.022"/>'
                )
                out.append(
                    f'    <geom name="marking:ns{street}_{seg}{tag}" class="marking" type="box" '
                    f'size="{w:g} {hl:g} 0.005" pos="{c + off:g} {um:g} 0.022"/>'
                )
    for c in range(STREETS):
        for r in range(STREETS):
            centre = np.array([CENTRES[c], CENTRES[r]])
            for d in "enws":
                fwd = np.array(HEADINGS[d])
                pos = centre - fwd * (STOP_LINE_M + 0.3) + right_of(d) * CARRIAGEWAY_M / 2
                size = f"0.3 {CARRIAGEWAY_M / 2:g}" if d in "ew" else f"{CARRIAGEWAY_M / 2:g} 0.3"
                out.append(
                    f'    <geom name="marking:stop_j{c}{r}{d}" class="marking" type="box" size="{size} 0.005" '
                    f'pos="{pos[0]:g} {pos[1]:g} 0.022"/>'
                )
    return out


def parking_xml(rng: np.random.Generator) -> list[str]:
    """Parking rows along the curbs (70 % of them), in the direction of the adjacent traffic."""
    out = []
    offset = CARRIAGEWAY_M + PARKING_WIDTH_M / 2
    for d in "enws":
        for street in range(STREETS):
            for seg in range(STREETS + 1):
                if rng.random() > PARKING_SHARE:
                    continue
                a, b = lane_points(street, seg, d, 0)
                fwd = (b - a) / np.linalg.norm(b - a)
                shift = right_of(d) * (offset - lane_offset(0))
                start = a + shift + fwd * (PARKING_CLEAR_M if _junction_at_start(street, seg, d) else 10.0)
                end = b + shift - fwd * (PARKING_CLEAR_M if _junction_at_end(street, seg, d) else 10.0)
                out.append(
                    f'    <numeric name="parking:{lane_name(street, seg, d, 0)[:-1]}" data="{fmt([start, end])}"/>'
                )
    return out


def _junction_at_start(street: int, seg: int, d: str) -> bool:
    return (seg > 0) if d in "en" else (seg < STREETS)


def building_blocks() -> list[tuple[float, float, float, float]]:
    """Every block between building lines (x0, x1, y0, y1), the outer ones to the map edge."""
    cuts = [-EDGE_M - 20.0, *[c for x in CENTRES for c in (x - BUILDING_LINE_M, x + BUILDING_LINE_M)], EDGE_M + 20.0]
    spans = [(cuts[2 * i], cuts[2 * i + 1]) for i in range(STREETS + 1)]
    return [(x0, x1, y0, y1) for (x0, x1) in spans for (y0, y1) in spans]


def buildings_xml(rng: np.random.Generator) -> list[str]:
    """Rows of buildings along every block face that fronts a street (each block: a ring of buildings)."""
    out, k = [], 0
    lo_edge, hi_edge = -EDGE_M - 20.0, EDGE_M + 20.0
    for x0, x1, y0, y1 in building_blocks():
        depth_cap = min(BUILDING_DEPTH_M[1], (min(x1 - x0, y1 - y0) - 2.0) / 2)
        # faces: (name, fronting a street, along-axis range, the street side)
        faces = [
            ("s", y0 > lo_edge, (x0, x1), ("y", y0, +1.0)),
            ("n", y1 < hi_edge, (x0, x1), ("y", y1, -1.0)),
            ("w", x0 > lo_edge, (y0 + depth_cap + 3.0, y1 - depth_cap - 3.0), ("x", x0, +1.0)),
            ("e", x1 < hi_edge, (y0 + depth_cap + 3.0, y1 - depth_cap - 3.0), ("x", x1, -1.0)),
        ]
        for _, fronts, (a0, a1), (axis, line, inward) in faces:
            if not fronts or a1 - a0 < BUILDING_FRONTAGE_M[0]:
                continue
            a = a0
            while a1 - a >= BUILDING_FRONTAGE_M[0]:
                length = min(rng.uniform(*BUILDING_FRONTAGE_M), a1 - a)
                depth = rng.uniform(BUILDING_DEPTH_M[0], max(depth_cap, BUILDING_DEPTH_M[0] + 0.1))
                depth = min(depth, depth_cap)
                setback = rng.uniform(0.0, 3.0)
                height = rng.choice([rng.uniform(10.0, 20.0), rng.uniform(20.0, 35.0), rng.uniform(35.0, 60.0)],
                                    p=[0.6, 0.3, 0.1])  # fmt: skip
                if _near_corner(axis, line, a, a + length):
                    height = min(height, CORNER_HEIGHT_M)
                near = line + inward * setback
                far = near + inward * depth
                mid_n, half_n = (near + far) / 2, abs(far - near) / 2
                mid_a, half_a = a + length / 2, length / 2
                cx, cy, sx, sy = (mid_a, mid_n, half_a, half_n) if axis == "y" else (mid_n, mid_a, half_n, half_a)
                material = rng.choice(["building_concrete", "building_glass", "building_brick"])
                out.append(
                    f'    <geom name="building:{k}" class="static" type="box" size="{sx:.3g} {sy:.3g} '
                    f'{height / 2:.3g}" pos="{cx:.4g} {cy:.4g} {height / 2:.3g}" material="{material}"/>'
                )
                k += 1
                a += length + rng.uniform(0.0, 4.0)
    return out


def _near_corner(axis: str, line: float, a0: float, a1: float) -> bool:
    """Whether a building fronting the street at ``line`` (on ``axis``) and spanning [a0, a1] along it reaches
    within ``CORNER_M`` of a junction's centre in both directions."""
    across = min(abs(line - c) for c in CENTRES)
    along = min(0.0 if a0 <= c <= a1 else min(abs(a0 - c), abs(a1 - c)) for c in CENTRES)
    return across < CORNER_M and along < CORNER_M


def rsu_mounts_xml() -> list[str]:
    """One mount per junction on its south-east corner, the arm towards the junction's centre; mount 0 at
    the junction the ego drives towards (c = 1, r = 1), the others by distance from it."""
    corner = CARRIAGEWAY_M + PARKING_WIDTH_M + SIDEWALK_WIDTH_M / 2
    first = np.array([CENTRES[1], CENTRES[1]])
    spots = sorted(
        ((c, r) for c in range(STREETS) for r in range(STREETS)),
        key=lambda cr: (np.linalg.norm(np.array([CENTRES[cr[0]], CENTRES[cr[1]]]) - first), cr),
    )
    out = []
    for k, (c, r) in enumerate(spots):
        x, y = CENTRES[c] + corner, CENTRES[r] - corner
        out.append(f'    <site name="mount:rsu:{k}" pos="{x:g} {y:g} 0.15" euler="0 0 135" size="0.3" group="4"/>')
    return out


def routes_xml() -> list[str]:
    y, x = CENTRES[1], CENTRES[1]
    reach = EDGE_M - 20.0
    return [
        f'    <numeric name="route:patrol_0" data="{fmt([-reach, y, reach, y])}"/>',
        f'    <numeric name="route:patrol_1" data="{fmt([x, -reach, x, reach])}"/>',
    ]


def junctions_xml() -> list[str]:
    """Simultaneous offsets (every junction's east-west phase green at once): on blocks this short, queues
    then clear at the same time as the ones behind them, and none spills back into the junction before."""
    return [f'    <text name="junction:j{c}{r}" data="offset_s=0"/>' for c in range(STREETS) for r in range(STREETS)]


def main() -> None:
    rng = np.random.default_rng(SEED)
    lines = [
        "<!-- Generated by tools/gen_urban.py; see that file for the layout. -->",
        '<mujoco model="urban">',
        '  <include file="../mjcf/materials.xml"/>',
        '  <option timestep="0.005" integrator="implicitfast"/>',
        '  <size memory="256M"/>',
        '  <visual><map zfar="2000" znear="0.05"/><quality shadowsize="4096"/>'
        '<global offwidth="1280" offheight="720"/></visual>',
        "  <default>",
        '    <default class="static"><geom group="0" contype="1" conaffinity="0"/></default>',
        '    <default class="road"><geom group="2" contype="0" conaffinity="0" material="asphalt"/></default>',
        '    <default class="walk"><geom group="2" contype="0" conaffinity="0" material="sidewalk"/></default>',
        '    <default class="marking"><geom group="3" contype="0" conaffinity="0" material="lane_paint"/></default>',
        "  </default>",
        "  <worldbody>",
        '    <light name="sun" directional="true" pos="0 0 300" dir="-0.3 0.2 -1" diffuse="0.8 0.8 0.8"/>',
        '    <geom name="ground" class="static" type="plane" size="0 0 1" material="ground"/>',
        *roads_xml(),
        *sidewalks_xml(),
        *markings_xml(),
        *buildings_xml(rng),
        *rsu_mounts_xml(),
        "  </worldbody>",
        "  <custom>",
        *lanes_xml(),
        *junctions_xml(),
        *parking_xml(rng),
        *routes_xml(),
        "  </custom>",
        "</mujoco>",
    ]
    default = Path(__file__).resolve().parents[1] / "assets" / "scenes" / "urban.xml"
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else default
    path.write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
