"""The lane graph of a road network and its fixed-time signals.

``Topology`` turns the lanes' ``next`` / ``junction`` / ``signal`` attributes (docs/scene-authoring.md) into
arrays the vehicle controller reads: successors, connectors and the approach lane each leaves, which
connectors of a junction conflict (their paths cross or join) and where along each, how far siblings
(connectors leaving one lane) overlap, which lanes lead only to map exits, where the network begins and
ends. Conflicting connectors whose approaches get green together (one signal phase) are permissive: the one
that turns more to the left (across the oncoming traffic, in right-hand traffic) yields, waiting at a yield
point just before the first conflict until the way is clear. ``Signals`` gives the state (green / yellow /
red) of every stop line at a time.
"""

from __future__ import annotations

import numpy as np

from agcp_mj.scene.config import SignalCfg
from agcp_mj.scene.lanes import LaneNetwork

GREEN, YELLOW, RED = 0, 1, 2
"""Signal states of a stop line."""
CONFLICT_M = 3.0
"""Two connectors of a junction whose centre lines come closer than this conflict (a vehicle may not enter
one while the other is occupied), unless they leave the same lane: those diverge."""
DIVERGE_M = 3.0
"""Sibling connectors (leaving one lane) overlap until their centre lines are this far apart: up to there a
vehicle on one follows a vehicle on the other."""
YIELD_MARGIN_M = 1.5
"""A yielding connector's yield point lies this far before its first conflict."""
SAME_TURN_RAD = 0.3
"""Two permissive conflicting connectors must differ by more than this in how far they turn left."""


def _sample(points: np.ndarray, step: int) -> np.ndarray:
    return np.concatenate([points[::step], points[-1:]])


class Topology:
    """Successors, connectors, conflicts and dead ends of a ``LaneNetwork``; arrays indexed by lane [L]."""

    def __init__(self, network: LaneNetwork):
        lanes, index = network.lanes, network.index
        n = len(lanes)
        self.successors = [np.array([index[s] for s in lane.successors], dtype=int) for lane in lanes]
        self.num_successors = np.array([len(s) for s in self.successors], dtype=int)
        predecessors: list[list[int]] = [[] for _ in range(n)]
        for i, succ in enumerate(self.successors):
            for j in succ:
                predecessors[j].append(i)
        self.is_connector = np.array([lane.junction is not None for lane in lanes], dtype=bool)
        self.connector_pred = np.array(
            [p[0] if c and len(p) == 1 else -1 for p, c in zip(predecessors, self.is_connector, strict=True)]
        )
        self.is_exit = np.array(
            [not lane.closed and lane.merge_into is None and not lane.successors for lane in lanes], dtype=bool
        )
        """Lanes that lead nowhere: the network ends there (vehicles leave the map)."""
        self.is_entry = np.array([not p for p in predecessors], dtype=bool)
        """Lanes nothing leads into: the network begins there."""
        self.dead = self._dead_ends()
        """Lanes from which every path ends at a map exit."""
        self.signal_junction = np.full(n, -1)
        self.signal_phase = np.full(n, -1)
        self.diverge_m = np.zeros(n)
        self.conflict = np.zeros((n, n), dtype=bool)
        """[L, L]: the two connectors' paths come closer than ``CONFLICT_M``."""
        self.conflict_from_m = np.full((n, n), np.inf)
        """[a, b]: arc length along a where it first comes that close to b."""
        self.conflict_to_m = np.full((n, n), -np.inf)
        """[a, b]: arc length along a where it last is that close to b."""
        self.turn_rad = np.array([float(np.angle(np.exp(1j * (lane.heading[-1] - lane.heading[0])))) for lane in lanes])
        """How far each lane turns, left positive."""
        self.yields = np.zeros((n, n), dtype=bool)
        """[a, b]: a vehicle on connector a gives way to traffic on b (same junction and phase; set with the
        signals by ``bind_signals``)."""
        self.yield_m = np.full(n, np.inf)
        """Arc length of each yielding connector's yield point (inf where it yields to none)."""
        self._siblings(network)
        self._conflicts(network)

    def _dead_ends(self) -> np.ndarray:
        dead = self.is_exit.copy()
        changed = True
        while changed:
            changed = False
            for i, succ in enumerate(self.successors):
                if not dead[i] and len(succ) and dead[succ].all():
                    dead[i] = changed = True
        return dead

    def _siblings(self, network: LaneNetwork) -> None:
        for succ in self.successors:
            for a in succ:
                pa = network.lanes[a].points
                for b in succ:
                    if a == b:
                        continue
                    pb = network.lanes[b].points
                    k = min(len(pa), len(pb))
                    apart = np.flatnonzero(np.linalg.norm(pa[:k] - pb[:k], axis=1) >= DIVERGE_M)
                    s = (apart[0] if len(apart) else k - 1) * network.lanes[a].spacing_m
                    self.diverge_m[a] = max(self.diverge_m[a], s)

    def _conflicts(self, network: LaneNetwork) -> None:
        by_junction: dict[str, list[int]] = {}
        for i, lane in enumerate(network.lanes):
            if lane.junction is not None:
                by_junction.setdefault(lane.junction, []).append(i)
        for members in by_junction.values():
            step = {i: 2 * network.lanes[i].spacing_m for i in members}
            pts = {i: _sample(network.lanes[i].points, 2) for i in members}
            for a in members:
                for b in members:
                    if b <= a or (self.connector_pred[a] == self.connector_pred[b] >= 0):
                        continue
                    close = np.linalg.norm(pts[a][:, None, :] - pts[b][None, :, :], axis=-1) < CONFLICT_M
                    if not close.any():
                        continue
                    self.conflict[a, b] = self.conflict[b, a] = True
                    for x, y, near in ((a, b, close.any(1)), (b, a, close.any(0))):
                        idx = np.flatnonzero(near)
                        self.conflict_from_m[x, y] = min(idx[0] * step[x], network.lanes[x].length_m)
                        self.conflict_to_m[x, y] = min(idx[-1] * step[x], network.lanes[x].length_m)

    def bind_signals(self, network: LaneNetwork, junctions: list[str]) -> None:
        """Fills ``signal_junction`` / ``signal_phase`` (indices into ``junctions``) from the lanes, and the
        permissive pairs: conflicting connectors whose approaches share a phase, the one turning more to the
        left yielding. Raises ``ValueError`` for such a pair that turns alike (neither can yield)."""
        for i, lane in enumerate(network.lanes):
            if lane.signal is not None:
                self.signal_junction[i] = junctions.index(lane.signal[0])
                self.signal_phase[i] = lane.signal[1]
        pred = self.connector_pred
        for a, b in zip(*np.nonzero(np.triu(self.conflict)), strict=True):
            pa, pb = pred[a], pred[b]
            if pa < 0 or pb < 0 or self.signal_junction[pa] < 0 or self.signal_junction[pb] < 0:
                continue
            if (self.signal_junction[pa], self.signal_phase[pa]) != (self.signal_junction[pb], self.signal_phase[pb]):
                continue
            ta, tb = self.turn_rad[a], self.turn_rad[b]
            if abs(ta - tb) <= SAME_TURN_RAD:
                names = network.lanes[a].name, network.lanes[b].name
                raise ValueError(
                    f"connectors '{names[0]}' and '{names[1]}' cross and get green together (phase "
                    f"{self.signal_phase[pa]} of junction '{junctions[self.signal_junction[pa]]}'), but turn alike, "
                    "so neither can yield: give their approaches different phases"
                )
            y, p = (a, b) if ta > tb else (b, a)
            self.yields[y, p] = True
            self.yield_m[y] = min(self.yield_m[y], max(self.conflict_from_m[y, p] - YIELD_MARGIN_M, 0.0))


class Signals:
    """Fixed-time signals of the junctions: protected phases, one after another (``SignalCfg``).

    Args:
        offsets_s: cycle offset of each junction [J].
        num_phases: phases of each junction [J].
        cfg: green, yellow and all-red times.
    """

    def __init__(self, names: list[str], offsets_s: np.ndarray, num_phases: np.ndarray, cfg: SignalCfg):
        self.names = names
        self.offsets_s = np.asarray(offsets_s, dtype=float)
        self.num_phases = np.asarray(num_phases, dtype=int)
        self.cfg = cfg

    @property
    def cycle_s(self) -> np.ndarray:
        """Cycle length of each junction [J]."""
        return self.num_phases * self.cfg.phase_s

    @property
    def max_cycle_s(self) -> float:
        return float(self.cycle_s.max()) if len(self.names) else 0.0

    def _into(self, time_s: float, junction: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Seconds since phase ``phase`` [N] of junction ``junction`` [N] last turned green."""
        return np.mod(time_s - self.offsets_s[junction] - phase * self.cfg.phase_s, self.cycle_s[junction])

    def state(self, time_s: float, junction: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """State (``GREEN``, ``YELLOW``, ``RED``) [N] of phases ``phase`` [N] of junctions ``junction`` [N]."""
        if len(junction) == 0:
            return np.zeros(0, dtype=int)
        cfg = self.cfg
        into = self._into(time_s, junction, phase)
        return np.where(into < cfg.green_s, GREEN, np.where(into < cfg.green_s + cfg.yellow_s, YELLOW, RED))

    def turn_priority(self, time_s: float, junction: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Whether phases ``phase`` [N] of junctions ``junction`` [N] are in the last
        ``SignalCfg.turn_priority_s`` of their green, which belongs to the turns that give way [N]."""
        if len(junction) == 0 or self.cfg.turn_priority_s == 0.0:
            return np.zeros(len(junction), dtype=bool)
        into = self._into(time_s, junction, phase)
        return (into < self.cfg.green_s) & (into >= self.cfg.green_s - self.cfg.turn_priority_s)
