"""Driving through a road network: which lanes a vehicle takes next (``Router``) and when it may cross the
stop line ahead of it (``StopLines``).

Routes are drawn lane by lane: when a vehicle enters a lane, the lane after its next one is drawn from the
successors (connectors: left, straight, right; uniformly, or by ``TrafficCfg.turn_weights``), so that every
vehicle always knows the two lanes ahead of it (for car following across the junction and for the room
behind it). A draw depends only on (seed, vehicle, how many draws it made before), so a world continues
bit-identically from a saved state.

Stop lines (the end of a lane with a ``signal``): a vehicle commits to crossing once it is within its
comfortable stopping distance of the line while the line is open to it: the signal is green, its connector
is clear (below) and its exit lane has room for it beyond the junction. A committed vehicle no longer looks
at the connector or the room (it could not stop gently any more). At the onset of yellow a committed
vehicle that can still stop with ``VehicleControlCfg.stop_decision_mps2`` stops; the others go on. Every
other vehicle stops at the line.

A vehicle standing at a green line whose exit lane has no room takes, if it can, another movement of its
lane whose connector is clear and whose exit has room (a driver turning away from a jammed street; the
first such in the scene's order of successors; for the CAVs none that leads only to map exits while
the planned one does not), and commits to it; the lane after it is drawn anew.

A connector is clear when no vehicle on or committed to a conflicting connector is crossing: a vehicle that
yields (a left turn across oncoming traffic of the same phase, ``Topology.yields``) drives to its yield
point and waits there, taking nothing from the traffic it yields to; it is released, and crosses, once no
vehicle on the connectors it yields to is still before their conflict and none approaching them would get
there within ``GAP_S``. In the last ``SignalCfg.turn_priority_s`` of a green the turns that give way
take the way instead: a waiting vehicle no longer looks at the vehicles approaching (only at those
already crossing or committed), and a vehicle at the stop line may not commit across the path of one that
waits, so that the turns clear the junction before the next phase. Decisions are taken one vehicle after
another, so two vehicles never claim conflicting paths in the same step.
"""

from __future__ import annotations

import numpy as np

from agcp_mj.scene.config import VehicleControlCfg
from agcp_mj.scene.junctions import GREEN, RED, Signals, Topology
from agcp_mj.scene.lanes import LaneNetwork

COMMIT_MARGIN_M = 2.0
"""Added to the comfortable stopping distance (and the IDM jam gap) to give the distance from the line at
which a vehicle commits."""
GAP_S = 5.0
"""A yielding vehicle crosses only when no vehicle approaching a connector it yields to is closer to that
connector than this many seconds (at the approaching vehicle's speed, at least ``GAP_MIN_MPS``)."""
GAP_MIN_MPS = 3.0
TURN_RAD = 0.5
"""A connector whose heading changes by more than this (either way) is a left or right turn for
``TrafficCfg.turn_weights``; the others go straight."""
DETOUR_MPS = 0.5
"""A vehicle slower than this at a green stop line whose exit lane has no room takes another movement of
its lane if one is clear and has room (``StopLines._detour``)."""
RELEASE_M = 3.0
"""A yielding vehicle is released (or not) once its front is within this of its yield point."""


class Router:
    """The next two lanes [V] of every vehicle, -1 where its path ends.

    Args:
        topology: the network's lane graph.
        lane_idx: each vehicle's lane [V].
        avoid_dead: vehicles [V] that never choose a lane leading only to map exits while another is left
            (CAVs, which are not recycled).
        seed: the world's seed.
        turn_weights: relative chance of a left, straight and right successor; ``None`` (or equal weights)
            draws uniformly.
    """

    def __init__(
        self,
        topology: Topology,
        lane_idx: np.ndarray,
        avoid_dead: np.ndarray,
        seed: int,
        turn_weights: tuple[float, float, float] | None = None,
    ):
        self.topology = topology
        self.avoid_dead = np.asarray(avoid_dead, dtype=bool)
        self.seed = seed
        self.weight: np.ndarray | None = None
        """Draw weight of every lane as a successor [L] (``None``: uniform draws)."""
        if turn_weights is not None and len(set(turn_weights)) > 1:
            left, straight, right = turn_weights
            turn = topology.turn_rad
            self.weight = np.where(turn > TURN_RAD, left, np.where(turn < -TURN_RAD, right, straight))
        n = len(lane_idx)
        self.next = np.full(n, -1)
        self.next2 = np.full(n, -1)
        self.draws = np.zeros(n, dtype=int)
        for i, lane in enumerate(lane_idx):
            self.plan(i, int(lane))

    def choose(self, i: int, lane: int) -> int:
        """A successor of ``lane`` for vehicle ``i`` (-1 when the lane has none)."""
        succ = self.topology.successors[lane] if lane >= 0 else np.zeros(0, dtype=int)
        if len(succ) == 0:
            return -1
        if self.avoid_dead[i]:
            alive = succ[~self.topology.dead[succ]]
            succ = alive if len(alive) else succ
        rng = np.random.default_rng((self.seed, i, int(self.draws[i])))
        self.draws[i] += 1
        if len(succ) == 1:
            return int(succ[0])
        if self.weight is None:
            return int(succ[rng.integers(len(succ))])
        cum = np.cumsum(self.weight[succ])
        return int(succ[min(int(np.searchsorted(cum, rng.random() * cum[-1], side="right")), len(succ) - 1)])

    def plan(self, i: int, lane: int) -> None:
        """Draws the next two lanes of vehicle ``i``, which is now on ``lane``."""
        self.next[i] = self.choose(i, lane)
        self.next2[i] = self.choose(i, int(self.next[i]))

    def reroute(self, i: int, lane: int) -> None:
        """Vehicle ``i`` takes ``lane`` (a successor of its current lane) next instead; the lane after it is
        drawn."""
        self.next[i] = lane
        self.next2[i] = self.choose(i, lane)

    def advance(self, i: int) -> int:
        """Vehicle ``i`` moves onto its next lane (returned); the lane after that is drawn."""
        lane = int(self.next[i])
        self.next[i] = self.next2[i]
        self.next2[i] = self.choose(i, int(self.next[i]))
        return lane

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"next": self.next.copy(), "next2": self.next2.copy(), "draws": self.draws.copy()}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.next, self.next2, self.draws = (np.array(state[k]) for k in ("next", "next2", "draws"))


class StopLines:
    """Who may cross the stop line at the end of their lane, and who waits at a yield point inside a junction
    (module docstring); records stop lines crossed on red."""

    def __init__(
        self, network: LaneNetwork, topology: Topology, signals: Signals, cfg: VehicleControlCfg, num_vehicles: int
    ):
        self.network = network
        self.topology = topology
        self.signals = signals
        self.cfg = cfg
        self.committed = np.zeros(num_vehicles, dtype=bool)
        self.saw_green = np.zeros(num_vehicles, dtype=bool)
        self.released = np.zeros(num_vehicles, dtype=bool)
        """Yielding vehicles allowed past their yield point (reset when they leave the connector)."""
        self.red_crossings: list[tuple[int, int, float]] = []
        """(vehicle, lane, time) of every stop line crossed while its signal was red."""

    def _signalled(self, lanes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which of ``lanes`` [N] end at a signal, and the junction and phase of those."""
        junction = self.topology.signal_junction[lanes]
        has = junction >= 0
        return has, junction[has], self.topology.signal_phase[lanes[has]]

    def lane_state(self, time_s: float, lanes: np.ndarray) -> np.ndarray:
        """Signal state [N] at the end of ``lanes`` [N] (``GREEN`` where a lane has no signal)."""
        has, junction, phase = self._signalled(lanes)
        state = np.full(len(lanes), GREEN)
        state[has] = self.signals.state(time_s, junction, phase)
        return state

    def lane_turn_priority(self, time_s: float, lanes: np.ndarray) -> np.ndarray:
        """Whether the stop line at the end of ``lanes`` [N] is in the last ``SignalCfg.turn_priority_s`` of
        its green [N] (``False`` where a lane has no signal)."""
        has, junction, phase = self._signalled(lanes)
        priority = np.zeros(len(lanes), dtype=bool)
        priority[has] = self.signals.turn_priority(time_s, junction, phase)
        return priority

    def entered(self, which: np.ndarray, old_lanes: np.ndarray, time_s: float) -> None:
        """Vehicles ``which`` left lanes ``old_lanes``: records those that crossed on red; clears their
        commitments and releases."""
        state = self.lane_state(time_s, old_lanes)
        for i, lane in zip(which[state == RED], old_lanes[state == RED], strict=True):
            self.red_crossings.append((int(i), int(lane), float(time_s)))
        self.committed[which] = False
        self.saw_green[which] = False
        self.released[which] = False

    def update(
        self,
        time_s: float,
        lane: np.ndarray,
        s_m: np.ndarray,
        speed: np.ndarray,
        half_length_m: np.ndarray,
        router: Router,
    ) -> None:
        """Commits and releases vehicles in front of signalled stop lines and at yield points."""
        topo, cfg, net = self.topology, self.cfg, self.network
        approach = np.flatnonzero(topo.signal_junction[lane] >= 0)
        v_all = np.maximum(speed, 0.0)
        to_end = net.length_m[lane] - s_m - half_length_m
        state = self.lane_state(time_s, lane[approach])
        v = v_all[approach]
        to_line = to_end[approach] - cfg.stop_line_gap_m
        can_stop = v**2 / (2.0 * np.maximum(to_line, 0.1)) <= cfg.stop_decision_mps2
        green = state == GREEN
        onset = ~green & self.saw_green[approach]
        self.committed[approach] &= ~(onset & can_stop)
        self.saw_green[approach] = green
        near = to_line <= v**2 / (2.0 * cfg.stop_decision_mps2) + cfg.idm_min_gap_m + COMMIT_MARGIN_M
        ask = approach[green & ~self.committed[approach] & near]
        wait = np.flatnonzero(
            topo.is_connector[lane]
            & np.isfinite(topo.yield_m[lane])
            & ~self.released
            & (s_m + half_length_m >= topo.yield_m[lane] - RELEASE_M)
        )
        if len(ask) == 0 and len(wait) == 0:
            return
        claims = _Claims(self, lane, s_m, half_length_m, router)
        ask_priority = self.lane_turn_priority(time_s, lane[ask])
        for i, priority in zip(ask, ask_priority, strict=True):
            may_enter = claims.may_enter(int(router.next[i]), bool(priority))
            standing = v_all[i] < DETOUR_MPS
            if not (may_enter or standing):
                continue
            has_room = self._room(i, lane, s_m, half_length_m, router)
            if may_enter and has_room:
                self.committed[i] = True
                claims.add(int(i), int(router.next[i]))
            elif standing and not has_room:
                detour = self._detour(int(i), bool(priority), lane, s_m, half_length_m, router, claims)
                if detour >= 0:
                    router.reroute(int(i), detour)
                    self.committed[i] = True
                    claims.add(int(i), detour)
        lane_green = self.lane_state(time_s, lane) == GREEN
        # a connector yields only where its one approach lane has a signal (Topology.bind_signals)
        wait_priority = self.lane_turn_priority(time_s, topo.connector_pred[lane[wait]])
        for i, priority in zip(wait, wait_priority, strict=True):
            if claims.may_cross(int(i), int(lane[i]), bool(priority), lane_green, lane, to_end, v_all, router):
                self.released[i] = True
                claims.release(int(i))

    def _detour(
        self,
        i: int,
        turn_priority: bool,
        lane: np.ndarray,
        s_m: np.ndarray,
        half_length_m: np.ndarray,
        router: Router,
        claims: _Claims,
    ) -> int:
        """Another connector from vehicle ``i``'s lane that is clear and whose exit lane has room (in the
        scene's order of successors; for a vehicle that avoids map exits, none leading only to them unless
        its planned one does), -1 if none."""
        topo = self.topology
        keep_alive = router.avoid_dead[i] and not topo.dead[router.next[i]]
        for c in topo.successors[lane[i]]:
            c = int(c)
            if c == router.next[i] or (keep_alive and topo.dead[c]) or topo.num_successors[c] != 1:
                continue
            exit_lane = int(topo.successors[c][0])
            if claims.may_enter(c, turn_priority) and self._room(i, lane, s_m, half_length_m, router, exit_lane):
                return c
        return -1

    def _room(
        self,
        i: int,
        lane: np.ndarray,
        s_m: np.ndarray,
        half_length_m: np.ndarray,
        router: Router,
        exit_lane: int | None = None,
    ) -> bool:
        """Whether vehicle ``i``'s exit lane (the lane after its connector, or ``exit_lane``) has room for
        it."""
        e = int(router.next2[i]) if exit_lane is None else exit_lane
        if e < 0:
            return True
        net = self.network
        on_exit = lane == e
        heading_in = self.topology.is_connector[lane] & (router.next == e)
        first = float((s_m - half_length_m)[on_exit].min()) if on_exit.any() else float(net.length_m[e])
        reserved = float(np.sum(2.0 * half_length_m[heading_in] + self.cfg.idm_min_gap_m))
        room = min(first, float(net.length_m[e])) - reserved
        return room >= 2.0 * half_length_m[i] + self.cfg.idm_min_gap_m + COMMIT_MARGIN_M

    def gaps(self, time_s: float, lane: np.ndarray, s_m: np.ndarray, half_length_m: np.ndarray, router: Router):
        """Bumper gap [V] to the closed stop line or yield point ahead (on its own lane or the next one),
        placed so that IDM's jam gap stops the bumper ``stop_line_gap_m`` before it; inf where none."""
        topo, net, cfg = self.topology, self.network, self.cfg
        shift = cfg.idm_min_gap_m - cfg.stop_line_gap_m
        to_end = net.length_m[lane] - s_m - half_length_m
        gap = np.full(len(lane), np.inf)
        own = (topo.signal_junction[lane] >= 0) & ~self.committed
        gap[own] = to_end[own] + shift
        waits = topo.is_connector[lane] & np.isfinite(topo.yield_m[lane]) & ~self.released
        gap[waits] = (topo.yield_m[lane] - s_m - half_length_m)[waits] + shift
        nxt = router.next
        safe = np.maximum(nxt, 0)
        ahead = (nxt >= 0) & (topo.signal_junction[safe] >= 0) & ~own & ~waits
        if ahead.any():
            closed = self.lane_state(time_s, nxt[ahead]) != GREEN
            idx = np.flatnonzero(ahead)[closed]
            gap[idx] = to_end[idx] + net.length_m[nxt[idx]] + shift
        yield_ahead = (nxt >= 0) & np.isfinite(topo.yield_m[safe]) & ~own & ~waits
        gap[yield_ahead] = np.minimum(gap[yield_ahead], (to_end + topo.yield_m[safe] + shift)[yield_ahead])
        return gap

    def state_dict(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k).copy() for k in ("committed", "saw_green", "released")}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        self.committed, self.saw_green, self.released = (
            np.array(state[k]) for k in ("committed", "saw_green", "released")
        )


class _Claims:
    """The junction paths taken at one step: every vehicle on a connector or committed to one, and whether it
    is crossing or waiting at a yield point (module docstring)."""

    def __init__(self, lines: StopLines, lane: np.ndarray, s_m: np.ndarray, half_length_m: np.ndarray, router: Router):
        topo = lines.topology
        self.topology = topo
        on = topo.is_connector[lane]
        coming = lines.committed & ~on
        self.vehicle = np.concatenate([np.flatnonzero(on), np.flatnonzero(coming)])
        self.connector = np.concatenate([lane[on], router.next[coming]])
        rear = s_m - half_length_m
        self.rear_m = np.concatenate([rear[on], np.full(int(coming.sum()), -np.inf)])
        yielding = np.isfinite(topo.yield_m[self.connector])
        self.waiting = yielding & ~lines.released[self.vehicle]

    def add(self, i: int, connector: int) -> None:
        self.vehicle = np.append(self.vehicle, i)
        self.connector = np.append(self.connector, connector)
        self.rear_m = np.append(self.rear_m, -np.inf)
        self.waiting = np.append(self.waiting, bool(np.isfinite(self.topology.yield_m[connector])))

    def release(self, i: int) -> None:
        self.waiting[self.vehicle == i] = False

    def may_enter(self, c: int, turn_priority: bool = False) -> bool:
        """Connector ``c`` may be entered (up to its yield point if it yields): every claim on a conflicting
        connector is one ``c`` yields to (it will wait) or one waiting for ``c`` (not in the turns'
        priority time, ``turn_priority``, when a waiting claim has the way); none other crosses."""
        topo = self.topology
        b = self.connector
        waits_for_c = topo.yields[b, c] & self.waiting & (not turn_priority)
        conflict = topo.conflict[c, b] & ~topo.yields[c, b] & ~waits_for_c
        return not conflict.any()

    def may_cross(
        self,
        i: int,
        a: int,
        turn_priority: bool,
        lane_green: np.ndarray,
        lane: np.ndarray,
        to_end: np.ndarray,
        speed: np.ndarray,
        router: Router,
    ) -> bool:
        """Yielding vehicle ``i`` on connector ``a`` may pass its yield point: nothing crosses its path and no
        vehicle is about to (module docstring; in the turns' priority time, ``turn_priority``, those about to
        are not waited for); ``lane_green`` [V]: whose stop line ahead is green."""
        topo = self.topology
        b = self.connector
        others = self.vehicle != i
        passed = self.rear_m > topo.conflict_to_m[b, a]
        crossing = topo.conflict[a, b] & others & ~passed & ~(topo.yields[b, a] & self.waiting)
        if crossing.any():
            return False
        if turn_priority:
            return True
        # vehicles on the approach lanes of the connectors ``a`` yields to, not yet committed
        priority = np.flatnonzero(topo.yields[a])
        coming = np.isin(router.next, priority) & (topo.signal_junction[lane] >= 0) & lane_green
        if not coming.any():
            return True
        gap_m = GAP_S * np.maximum(speed, GAP_MIN_MPS)
        return not np.any(coming & (to_end < gap_m))
