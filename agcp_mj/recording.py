"""Recording episodes of live worlds into a folder, as perception datasets and decision-env traces both do.

A recording folder holds ``meta.json`` (what the recording is: its format, version and the settings that
decide its contents) and one ``episode_<seed>.npz`` per world, the world of seed ``seed + e`` for episode
``e``. A rerun on the same folder records only the episodes that are missing (each file is written to a
temporary name and renamed when complete), so an interrupted recording resumes and a finished one can be
extended with ``--episodes``; a folder whose ``meta.json`` says something else is refused, naming the
settings that differ. With several workers the Warp kernels are compiled once, in this process, before the
worker processes start.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from agcp_mj.checks import check_min
from agcp_mj.jobs import run_jobs
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.output import write_text_atomic
from agcp_mj.plain import differences, to_plain
from agcp_mj.scene.config import WorldCfg


@dataclass(frozen=True, kw_only=True)
class RecordingCfg:
    """What every recording of live worlds has: where it goes, which worlds, how many, how in parallel."""

    out: Path = Path("outputs/recording")
    """Folder of ``episode_<seed>.npz`` files and ``meta.json``."""
    episodes: int = 4
    """Episodes to have in the folder (each a new world)."""
    seed: int = 0
    """World seed of episode 0; episode e is the world of seed + e."""
    world: WorldCfg = field(default_factory=WorldCfg)
    """World settings (its seed is replaced per episode)."""
    lidar: LidarCfg = field(default_factory=LidarCfg)
    workers: int = 1
    """Episodes recorded in parallel processes (each builds its own world and LiDAR caster)."""
    progress: bool = True

    RUN_ONLY = ("out", "episodes", "workers", "progress")
    """Settings that do not change what is recorded (left out of ``meta.json``)."""

    def __post_init__(self) -> None:
        check_min(self, ("episodes", "workers"), 1)
        check_min(self, ("seed",), 0)


def episode_path(out: Path, seed: int) -> Path:
    """The file of the episode of world seed ``seed``."""
    return out / f"episode_{seed:06d}.npz"


def recording_meta(cfg: RecordingCfg, **extra: object) -> dict:
    """``meta.json`` of a recording: ``extra`` (format, version, ...) and the settings that decide its
    contents (paths of shipped assets as ``assets/...``)."""
    config = {k: v for k, v in to_plain(cfg, portable=True).items() if k not in cfg.RUN_ONLY}
    return {**extra, "config": config}


def check_meta(out: Path, meta: dict) -> None:
    """Writes ``out/meta.json``, or checks that the one there says the same; ``ValueError`` naming the
    differing settings otherwise."""
    path = out / "meta.json"
    if not path.exists():
        write_text_atomic(path, json.dumps(meta, indent=2))
        return
    old = json.loads(path.read_text())
    if old != meta:
        differ = sorted(differences(old, meta))
        raise ValueError(
            f"{path}: the folder holds a recording with other settings ({', '.join(differ)}); "
            "use another --out or delete it"
        )


def record_episodes(
    cfg: RecordingCfg,
    meta: dict,
    record: Callable[[tuple[RecordingCfg, int, Path]], int],
    warm_up: Callable[[RecordingCfg], None],
    desc: str,
) -> list[Path]:
    """Records the missing episodes of ``cfg`` with ``record((cfg, seed, path))`` (which writes ``path``
    and returns 1), after ``warm_up(cfg)`` when several workers will start; returns every episode's path."""
    cfg.out.mkdir(parents=True, exist_ok=True)
    check_meta(cfg.out, meta)
    seeds = [cfg.seed + e for e in range(cfg.episodes)]
    paths = [episode_path(cfg.out, s) for s in seeds]
    todo = [(cfg, s, p) for s, p in zip(seeds, paths, strict=True) if not p.exists()]
    bar = tqdm(total=len(todo), desc=desc, unit="episode", disable=not cfg.progress)
    if todo and cfg.workers > 1:
        warm_up(cfg)
    run_jobs(record, todo, cfg.workers, bar)
    bar.close()
    return paths


def compile_lidar(cfg: RecordingCfg) -> None:
    """Builds the world and scans it once: Warp compiles the LiDAR kernels into its cache, which the worker
    processes then load instead of compiling each."""
    from agcp_mj.lidar import WorldLidar
    from agcp_mj.scene import World

    WorldLidar(World.build(cfg.world), cfg.lidar).scan()
