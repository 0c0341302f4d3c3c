"""Live mode on several processes: ``ParallelLiveSource`` steps its worlds in ``workers`` processes, each
holding its share of the worlds, their LiDAR and its own copy of the perception model (on the CPU or the
GPU), so that the physics, LiDAR, encoding and fusion of different worlds run at the same time.

It is a ``LiveSource`` for the decision core: the same world seeds in the same order, the same per-episode
radio and compute parameters (drawn here, from the same generator) and the same per-world computations, so
a run gives what ``LiveSource`` gives with the same arguments (tested: bit-identical on the CPU). The front
keeps a light copy of each env's slot (poses, availability inputs, payloads, confidence features); the
messages and fusers stay in the process that owns the world and answer the AP queries there.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import traceback
from dataclasses import dataclass
from pathlib import Path

import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.live import LiveSlot, LiveSource
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.perception.runtime import checkpoint_points, load_detector
from agcp_mj.scene.config import WorldCfg


@dataclass(frozen=True)
class _Spec:
    """What a worker process needs to build its worlds."""

    cfg: EnvCfg
    model: Path
    mask_ratios: tuple[float, ...]
    device: str
    num_envs: int
    world: WorldCfg
    lidar: LidarCfg
    chunk: int
    threads: int


def _light(slot: LiveSlot) -> LiveSlot:
    """The slot without what only AP queries need (ground truth, messages, fusers)."""
    return dataclasses.replace(slot, gt=None, messages=[], ap_cache={}, fusers={}, view=None)


class _Worlds(LiveSource):
    """A worker's share of the worlds: local env ids 0.., started with the seeds the front chooses."""

    def __init__(self, spec: _Spec):
        detector = load_detector(spec.model, spec.device)
        model, taus = detector.model, detector.points.select(spec.mask_ratios)
        self._init_state(spec.cfg, taus, spec.num_envs, spec.world, spec.lidar, spec.chunk)
        self._set_model(model)
        self.keep_views = False
        self.worlds = [None] * spec.num_envs
        self.lidars = [None] * spec.num_envs

    def handle(self, cmd: str, arg):
        if cmd == "start":
            self._start(arg)
            envs = [e for e, _ in arg]
            agents = [(a.name, a.type) for a in self.worlds[envs[0]].agents()]
            return {"slots": {e: _light(self.slots[e]) for e in envs}, "flops": self.flops, "agents": agents}
        if cmd == "advance":
            self._advance(arg)
            return {e: _light(self.slots[e]) for e in arg}
        if cmd == "aps":
            return self.subset_aps_of(arg)
        if cmd == "profile":
            return self.profile(arg)
        if cmd == "stages":
            return self.stage_seconds()
        raise ValueError(f"unknown command {cmd!r}")


def _serve(conn, spec: _Spec) -> None:
    """A worker's loop: (command, argument) in, ("ok", result) or ("error", traceback) out."""
    try:
        torch.set_num_threads(spec.threads)
        worlds = _Worlds(spec)
        conn.send(("ok", None))
        while True:
            cmd, arg = conn.recv()
            if cmd == "close":
                break
            try:
                conn.send(("ok", worlds.handle(cmd, arg)))
            except Exception:  # reported to the front, which raises it
                conn.send(("error", traceback.format_exc()))
    except Exception:
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


class ParallelLiveSource(LiveSource):
    """``num_envs`` live worlds (seeds ``seed``, ``seed + 1``, ... as ``LiveSource``) shared out over
    ``workers`` processes, env e to process e % workers. ``model`` is a perception checkpoint, loaded by every
    process onto ``device``; ``threads`` torch threads per process."""

    def __init__(
        self,
        cfg: EnvCfg,
        model: str | Path,
        num_envs: int = 1,
        seed: int = 0,
        world: WorldCfg | None = None,
        lidar: LidarCfg | None = None,
        chunk: int = 16,
        workers: int = 2,
        device: str = "cpu",
        threads: int = 1,
    ):
        if workers < 1:
            raise ValueError(f"ParallelLiveSource.workers must be >= 1, got {workers}")
        taus = checkpoint_points(model).select((cfg.mask_ratio,))
        self._init_state(cfg, taus, num_envs, world, lidar, chunk)
        self.workers = min(workers, num_envs)
        self.owner = [(e % self.workers, e // self.workers) for e in range(num_envs)]
        """Env e lives in process owner[e][0] as its local env owner[e][1]."""
        ctx = multiprocessing.get_context("spawn")
        self._conns, self._procs = [], []
        for w in range(self.workers):
            local = sum(1 for p, _ in self.owner if p == w)
            spec = _Spec(cfg, Path(model), (cfg.mask_ratio,), device, local, self.world_cfg, self.lidar_cfg, chunk,
                         threads)  # fmt: skip
            front, back = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(back, spec), daemon=True)
            proc.start()
            back.close()
            self._conns.append(front)
            self._procs.append(proc)
        for w in range(self.workers):
            self._receive(w)
        self.reseed(seed)
        self.reset(torch.arange(num_envs))

    # ------------------------------------------------------------------ the worker processes
    def _receive(self, w: int):
        try:
            status, result = self._conns[w].recv()
        except EOFError as exc:
            raise RuntimeError(f"live worker {w} died (exit code {self._procs[w].exitcode})") from exc
        if status == "error":
            raise RuntimeError(f"live worker {w} failed:\n{result}")
        return result

    def _ask(self, per_worker: dict[int, tuple[str, object]]) -> dict[int, object]:
        """Sends each worker its command, then collects the answers (the workers run meanwhile)."""
        for w, message in per_worker.items():
            self._conns[w].send(message)
        return {w: self._receive(w) for w in per_worker}

    def _split(self, envs) -> dict[int, list[tuple[int, int]]]:
        out: dict[int, list[tuple[int, int]]] = {}
        for e in envs:
            w, local = self.owner[e]
            out.setdefault(w, []).append((e, local))
        return out

    def close(self) -> None:
        """Stops the worker processes (also at garbage collection)."""
        for conn, proc in zip(self._conns, self._procs, strict=True):
            if proc.is_alive():
                with contextlib.suppress(BrokenPipeError, OSError):
                    conn.send(("close", None))
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs = [], []

    def __del__(self):
        if getattr(self, "_procs", None):
            self.close()

    # ------------------------------------------------------------------ LiveSource's per-world steps
    def _start(self, starts: list[tuple[int, int]]) -> None:
        seed_of = dict(starts)
        groups = self._split(seed_of)
        answers = self._ask({w: ("start", [(local, seed_of[e]) for e, local in g]) for w, g in groups.items()})
        for w, g in groups.items():
            ans = answers[w]
            for e, local in g:
                self.episode_seed[e] = seed_of[e]
                self.slots[e] = ans["slots"][local]
            self._describe(ans["agents"])
        if self.flops is None:  # as LiveSource: counted on the first slot of the first world started
            self.flops = answers[self.owner[starts[0][0]][0]]["flops"]

    def _advance(self, envs: list[int]) -> None:
        groups = self._split(envs)
        answers = self._ask({w: ("advance", [local for _, local in g]) for w, g in groups.items()})
        for w, g in groups.items():
            for e, local in g:
                self.slots[e] = answers[w][local]

    def subset_aps_of(
        self, requests: dict[int, list[int]], tau: int | None = None
    ) -> dict[int, list[tuple[float, ...]]]:
        if tau is not None and tau != self.tau:
            raise ValueError("ParallelLiveSource answers at its own operating point only")
        groups = self._split(requests)
        answers = self._ask({w: ("aps", {local: requests[e] for e, local in g}) for w, g in groups.items()})
        return {e: answers[w][local] for w, g in groups.items() for e, local in g}

    def profile(self, enabled: bool = True) -> None:
        self._ask({w: ("profile", enabled) for w in range(self.workers)})

    def stage_seconds(self) -> dict[str, float]:
        total: dict[str, float] = {}
        for stages in self._ask({w: ("stages", None) for w in range(self.workers)}).values():
            for name, seconds in stages.items():
                total[name] = total.get(name, 0.0) + seconds
        return total


def live_source(
    cfg: EnvCfg, model: str | Path, workers: int = 0, device: str = "cpu", threads: int = 1, **options: object
) -> LiveSource:
    """Live worlds from a perception checkpoint: in this process (``workers`` 0, ``LiveSource``, the model on
    ``device``) or in ``workers`` processes (``ParallelLiveSource``, ``threads`` torch threads each);
    ``options``: ``num_envs``, ``seed``, ``world``, ``lidar`` and ``chunk``, as both take them."""
    if workers:
        return ParallelLiveSource(cfg, model, workers=workers, device=device, threads=threads, **options)
    loaded = load_detector(model, device)
    return LiveSource(cfg, loaded.model, loaded.points.select((cfg.mask_ratio,)), **options)
