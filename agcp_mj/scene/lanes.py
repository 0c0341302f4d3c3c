"""Lanes: centre lines resampled into smooth, uniformly spaced paths, and batched projection onto them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LANE_SPACING_M = 0.5
"""Arc-length spacing of a lane's resampled points."""


TURN_RAMP = 0.2
"""Share of a connector turn's length over which its curvature rises from 0 (and falls back at its end)."""

CORNER_SMOOTHING_M = 20.0
"""Corners of a lane polyline are rounded by a moving average over at most this length (and at most twice
the median vertex spacing, so that a densely sampled curve keeps its radius); straight runs stay straight."""


def _smooth_polyline(points: np.ndarray, closed: bool, window_m: float) -> np.ndarray:
    """Moving average of a densely, uniformly resampled polyline [P, 2] over ``window_m``."""
    dense, length = _resample(points, closed, 0.1)
    half = int(min(window_m / 2, 0.25 * length) / 0.1)
    if half < 1:
        return dense
    if closed:
        padded = np.concatenate([dense[-half:], dense, dense[:half]])
    else:  # extend along the end tangents so the ends stay where they are
        head = dense[0] + (dense[0] - dense[1]) * np.arange(half, 0, -1)[:, None]
        tail = dense[-1] + (dense[-1] - dense[-2]) * np.arange(1, half + 1)[:, None]
        padded = np.concatenate([head, dense, tail])
    # Two passes of a box filter: a triangular kernel, so that curvature (not only heading) is continuous.
    kernel = np.convolve(np.ones(half + 1), np.ones(half + 1))
    kernel /= kernel.sum()
    return np.stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(2)], axis=1)


def _resample(points: np.ndarray, closed: bool, spacing: float) -> tuple[np.ndarray, float]:
    """Uniform resampling of a polyline [P, 2]; returns (points [Q, 2], length)."""
    pts = np.concatenate([points, points[:1]]) if closed else points
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(cum[-1])
    n = max(round(length / spacing), 1)
    s = np.linspace(0.0, length, n, endpoint=not closed) if closed else np.linspace(0.0, length, n + 1)
    return np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1), length


def _unit_turn(samples: int) -> tuple[np.ndarray, float]:
    """A 90 degree left turn of unit forward displacement: points [samples, 2] (x forward, y left) and its
    peak curvature."""
    u = np.linspace(0.0, 1.0, 20001)
    w = np.ones_like(u)
    a, b = u < TURN_RAMP, u > 1.0 - TURN_RAMP
    w[a] = 0.5 * (1.0 - np.cos(np.pi * u[a] / TURN_RAMP))
    w[b] = 0.5 * (1.0 - np.cos(np.pi * (1.0 - u[b]) / TURN_RAMP))
    heading = 0.5 * np.pi * np.cumsum(w) / np.sum(w)
    du = u[1] - u[0]
    xy = np.stack([np.cumsum(np.cos(heading)), np.cumsum(np.sin(heading))], axis=1) * du
    xy -= xy[0]
    scale = 1.0 / xy[-1, 0]
    peak = 0.5 * np.pi / (np.mean(w) * scale)
    idx = np.linspace(0, len(u) - 1, samples).astype(int)
    return xy[idx] * scale, peak


def connector_polyline(start: np.ndarray, end: np.ndarray, heading_rad: float) -> tuple[np.ndarray, float]:
    """Centre line [P, 2] of a junction connector from ``start`` (driving at ``heading_rad``) to ``end``, and
    its peak curvature [1/m].

    Straight when ``end`` lies straight ahead; otherwise a 90 degree turn, which needs ``end`` as far ahead
    as to the side (as between lanes at equal distances from the junction's centre). The curvature of a turn
    rises as (1 - cos) over ``TURN_RAMP`` of its length, holds and falls back: continuous, so the steering
    never jumps. Points are 0.5 m apart, so ``Lane.from_polyline`` keeps the shape."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    fwd = np.array([np.cos(heading_rad), np.sin(heading_rad)])
    left = np.array([-fwd[1], fwd[0]])
    ahead, side = float((end - start) @ fwd), float((end - start) @ left)
    if ahead <= 0:
        raise ValueError(f"connector_polyline: the end lies {ahead:.2f} m ahead of the start; it must be ahead")
    if abs(side) < 1e-6 * max(ahead, 1.0):
        return np.stack([start, end]), 0.0
    if abs(abs(side) - ahead) > 1e-6 * ahead:
        raise ValueError(
            f"connector_polyline: a turn needs its end as far ahead as to the side, got {ahead:.3f} m ahead "
            f"and {side:.3f} m to the side"
        )
    shape, peak = _unit_turn(max(int(ahead * 1.6 / LANE_SPACING_M), 40))
    shape = shape * ahead
    pts = start + shape[:, :1] * fwd + np.sign(side) * shape[:, 1:] * left
    pts[-1] = end
    return pts, peak / ahead


@dataclass(frozen=True)
class Lane:
    """One lane centre line.

    Attributes:
        name: lane id as written in the scene (``lane:<name>``).
        points: resampled centre line [Q, 2] (x, y) in the world frame, spacing ``LANE_SPACING_M``.
        heading: tangent direction at each point [Q] (rad).
        curvature: signed curvature at each point [Q] (1/m, positive turning left).
        length_m: arc length (for a closed lane, one full loop).
        closed: whether the lane is a loop (arc length wraps).
        speed_limit_mps: the lane's speed limit; vehicles drive at min(desired speed, limit).
        merge_into: name of the lane this one ends into, or ``None``.
        successors: lanes that start where this one ends (a vehicle continues on one of them: through a junction,
            on a connector); empty for a lane that ends (a map exit) or merges.
        signal: ``(junction, phase)`` of the signal whose stop line is this lane's end, or ``None``.
        junction: the junction this lane (a connector) crosses, or ``None``.
    """

    name: str
    points: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    length_m: float
    closed: bool
    speed_limit_mps: float
    merge_into: str | None
    successors: tuple[str, ...] = ()
    signal: tuple[str, int] | None = None
    junction: str | None = None

    @staticmethod
    def from_polyline(
        name: str,
        vertices: np.ndarray,
        *,
        closed: bool = False,
        speed_limit_mps: float = 27.8,
        merge_into: str | None = None,
        successors: tuple[str, ...] = (),
        signal: tuple[str, int] | None = None,
        junction: str | None = None,
    ) -> Lane:
        """Builds a lane along ``vertices`` [P, 2], corners rounded over ``CORNER_SMOOTHING_M``."""
        vertices = np.asarray(vertices, dtype=float)
        if len(vertices) > 2:
            spacing = float(np.median(np.linalg.norm(np.diff(vertices, axis=0), axis=1)))
            dense = _smooth_polyline(vertices, closed, min(CORNER_SMOOTHING_M, 2.0 * spacing))
        else:
            dense = vertices
        points, length = _resample(dense, closed, LANE_SPACING_M)
        tangent = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0) if closed else np.gradient(points, axis=0)
        heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
        ds = length / (len(points) if closed else max(len(points) - 1, 1))
        if closed:
            dpsi = np.angle(np.exp(1j * (np.roll(heading, -1) - np.roll(heading, 1))))
            curvature = dpsi / (2 * ds)
        else:
            curvature = np.gradient(heading, ds) if len(points) > 2 else np.zeros(len(points))
        # Light smoothing: curvature of a resampled spline is noisy at the metre scale.
        kernel = np.ones(9) / 9
        padded = np.pad(curvature, 4, mode="wrap" if closed else "edge")
        curvature = np.convolve(padded, kernel, mode="valid")
        return Lane(
            name,
            points,
            np.angle(np.exp(1j * heading)),
            curvature,
            length,
            closed,
            speed_limit_mps,
            merge_into,
            tuple(successors),
            signal,
            junction,
        )

    @property
    def spacing_m(self) -> float:
        return self.length_m / (len(self.points) if self.closed else max(len(self.points) - 1, 1))


@dataclass(frozen=True)
class Projection:
    """Batched projection of positions onto lanes; every field has shape [N]."""

    index: np.ndarray
    """Index of the nearest resampled lane point (a hint for the next projection)."""
    s_m: np.ndarray
    """Arc length of the foot point along the lane."""
    lateral_m: np.ndarray
    """Signed cross-track offset, positive to the left of the lane direction."""
    heading: np.ndarray
    """Lane heading at the foot point (rad)."""
    curvature: np.ndarray
    """Lane curvature at the foot point (1/m)."""


class LaneNetwork:
    """All lanes of a scene, padded into arrays for batched projection."""

    def __init__(self, lanes: list[Lane]):
        if not lanes:
            raise ValueError("a lane network needs at least one lane")
        self.lanes = lanes
        self.index = {lane.name: i for i, lane in enumerate(lanes)}
        width = max(len(lane.points) for lane in lanes)
        self.count = np.array([len(lane.points) for lane in lanes])
        self.points = np.zeros((len(lanes), width, 2))
        self.heading = np.zeros((len(lanes), width))
        self.curvature = np.zeros((len(lanes), width))
        for i, lane in enumerate(lanes):
            n = len(lane.points)
            self.points[i, :n] = lane.points
            self.points[i, n:] = lane.points[-1]
            self.heading[i, :n] = lane.heading
            self.heading[i, n:] = lane.heading[-1]
            self.curvature[i, :n] = lane.curvature
        self.closed = np.array([lane.closed for lane in lanes])
        self.length_m = np.array([lane.length_m for lane in lanes])
        self.spacing_m = np.array([lane.spacing_m for lane in lanes])
        self.speed_limit_mps = np.array([lane.speed_limit_mps for lane in lanes])

    def __getitem__(self, name: str) -> Lane:
        return self.lanes[self.index[name]]

    def project(
        self, lane_idx: np.ndarray, xy: np.ndarray, hint: np.ndarray | None = None, window: tuple[int, int] = (-8, 24)
    ) -> Projection:
        """Projects positions ``xy`` [N, 2] onto lanes ``lane_idx`` [N].

        With ``hint`` [N] (the previous ``Projection.index``) only a window of lane points around it is
        searched; without, the whole lane is.
        """
        lane_idx = np.asarray(lane_idx)
        count = self.count[lane_idx]
        if hint is None:
            offsets = np.arange(self.points.shape[1])[None, :]
            cand = np.broadcast_to(offsets, (len(lane_idx), offsets.shape[1]))
        else:
            cand = np.asarray(hint)[:, None] + np.arange(window[0], window[1])[None, :]
        closed = self.closed[lane_idx][:, None]
        cand = np.where(closed, cand % count[:, None], np.clip(cand, 0, count[:, None] - 1))
        pts = self.points[lane_idx[:, None], cand]
        d2 = np.sum((pts - xy[:, None, :]) ** 2, axis=-1)
        best = cand[np.arange(len(lane_idx)), np.argmin(d2, axis=1)]
        # Refine on the segment towards the neighbour on the side of the point.
        heading = self.heading[lane_idx, best]
        tangent = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
        delta = xy - self.points[lane_idx, best]
        along = np.sum(delta * tangent, axis=1)
        s = best * self.spacing_m[lane_idx] + along
        s = np.where(self.closed[lane_idx], np.mod(s, self.length_m[lane_idx]), s)
        return Projection(best, s, np.sum(delta * normal, axis=1), heading, self.curvature[lane_idx, best])

    def position(self, lane_idx: np.ndarray, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points [N, 2] and headings [N] at arc lengths ``s_m`` [N] of lanes ``lane_idx`` [N]."""
        lane_idx = np.asarray(lane_idx)
        s = np.where(self.closed[lane_idx], np.mod(s_m, self.length_m[lane_idx]), s_m)
        f = s / self.spacing_m[lane_idx]
        i0 = np.floor(f).astype(int)
        n = self.count[lane_idx]
        i0 = np.where(self.closed[lane_idx], i0 % n, np.clip(i0, 0, n - 1))
        i1 = np.where(self.closed[lane_idx], (i0 + 1) % n, np.clip(i0 + 1, 0, n - 1))
        w = np.clip(f - np.floor(f), 0.0, 1.0)[:, None]
        xy = (1 - w) * self.points[lane_idx, i0] + w * self.points[lane_idx, i1]
        return xy, self.heading[lane_idx, i0]
