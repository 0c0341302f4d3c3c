"""The ``agcp`` command. Every subcommand's options are generated from its config dataclass (tyro)."""

from __future__ import annotations

import dataclasses
import inspect
import sys
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Union

import tyro

from agcp_mj.bench.env import EnvBenchCfg
from agcp_mj.bench.lidar import LidarBenchCfg
from agcp_mj.bench.perception import PerceptionBenchCfg
from agcp_mj.bench.physics import PhysicsBenchCfg
from agcp_mj.bench.subsets import SubsetBenchCfg
from agcp_mj.bench.train import TrainBenchCfg
from agcp_mj.demo import DemoCfg
from agcp_mj.env.record import TraceGenCfg, TraceMergeCfg
from agcp_mj.perception.config import PerceptionTrainCfg
from agcp_mj.perception.dataset import DatasetCfg as DatasetCfgArg
from agcp_mj.perception.evaluate import PerceptionEvalCfg
from agcp_mj.perception.pipeline import PipelineCfg
from agcp_mj.presets import world_preset
from agcp_mj.rl.evaluate import EvalCfg
from agcp_mj.rl.export import ExportCfg
from agcp_mj.rl.reproduce import ReproduceCfg
from agcp_mj.rl.train import TrainCfg
from agcp_mj.scene.config import PRESET_NAMES, WorldCfg
from agcp_mj.scene_stats import ScenarioStatsCfg
from agcp_mj.viz.recorder import ViewCfg

NoPrefix = tyro.conf.arg(name="")


def demo(cfg: Annotated[DemoCfg, NoPrefix]) -> None:
    """Build the default scene, simulate one 20 s episode (100 slots) and print a summary."""
    from agcp_mj.demo import run_demo

    run_demo(cfg)


@dataclass(frozen=True, kw_only=True)
class ValidateCfg:
    """Check scene files against the conventions of docs/scene-authoring.md."""

    scenes: Annotated[tuple[Path, ...], tyro.conf.Positional] = ()
    """Scene MJCF files to check."""
    build: bool = True
    """Also compose a world on each scene with ``world`` (agents spawned) and check the spawn."""
    world: WorldCfg = field(default_factory=WorldCfg)
    """World settings for the build check (its ``scene`` is replaced by each file)."""


def validate(cfg: Annotated[ValidateCfg, NoPrefix]) -> None:
    """Check scene files; exit status 1 and one line naming the problem for each broken file."""
    from agcp_mj.scene import SceneError, World, read_scene

    if not cfg.scenes:
        print("error: validate: name at least one scene file", file=sys.stderr)
        raise SystemExit(2)
    failed = 0
    for path in cfg.scenes:
        try:
            info = read_scene(path)
            print(f"{path}: OK: {_scene_summary(info)}")
            if cfg.build:
                world = World.from_mjcf(path, cfg.world)
                print(
                    f"{path}: OK: composed world with {len(world.plan.vehicles)} vehicles, "
                    f"{len(world.plan.uavs)} UAVs, {len(world.plan.rsus)} RSUs ({world.model.nbody} bodies)"
                )
        except (SceneError, ValueError) as exc:
            failed += 1
            print(f"error: {exc}", file=sys.stderr)
    if failed:
        raise SystemExit(1)


def _scene_summary(info) -> str:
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


def scene_stats(cfg: Annotated[ScenarioStatsCfg, NoPrefix]) -> None:
    """Scene statistics per preset over seeds x slots (vehicles in the ego's grid, what only partners, UAVs or
    the RSU see, CAV-CAV link states, physics cost): table, JSON and, with --doc, the markdown page."""
    from agcp_mj.scene_stats import run_scenario_stats

    run_scenario_stats(cfg)


def bench(
    cfg: Annotated[
        Annotated[PhysicsBenchCfg, tyro.conf.subcommand("physics")]
        | Annotated[LidarBenchCfg, tyro.conf.subcommand("lidar")]
        | Annotated[PerceptionBenchCfg, tyro.conf.subcommand("perception")]
        | Annotated[SubsetBenchCfg, tyro.conf.subcommand("subsets")]
        | Annotated[EnvBenchCfg, tyro.conf.subcommand("env")]
        | Annotated[TrainBenchCfg, tyro.conf.subcommand("train")],
        NoPrefix,
    ],
) -> None:
    """Benchmarks (table + JSON): ``physics`` (default world, steps/s), ``lidar`` (rays/s against
    mj_multiRay and mujoco_warp), ``perception`` (encode / fuse time of the detector), ``subsets`` (the AP of
    all 2^C partner subsets of a slot, tabulated against per-subset fusion), ``env`` (decision-env
    slot-steps/s in trace and live mode) or ``train`` (HPPO-AT's time to converge in trace mode)."""
    if isinstance(cfg, PhysicsBenchCfg):
        from agcp_mj.bench.physics import run_physics_bench

        run_physics_bench(cfg)
    elif isinstance(cfg, TrainBenchCfg):
        from agcp_mj.bench.train import run_train_bench

        run_train_bench(cfg)
    elif isinstance(cfg, EnvBenchCfg):
        from agcp_mj.bench.env import run_env_bench

        run_env_bench(cfg)
    elif isinstance(cfg, SubsetBenchCfg):
        from agcp_mj.bench.subsets import run_subset_bench

        run_subset_bench(cfg)
    elif isinstance(cfg, LidarBenchCfg):
        from agcp_mj.bench.lidar import run_lidar_bench

        run_lidar_bench(cfg)
    else:
        from agcp_mj.bench.perception import run_perception_bench

        run_perception_bench(cfg)


def gen_dataset(cfg: Annotated[DatasetCfgArg, NoPrefix]) -> None:
    """Record a perception dataset from the live simulator (seeded, resumable; one .npz per episode)."""
    from agcp_mj.perception.dataset import generate_dataset

    paths = generate_dataset(cfg)
    print(f"{len(paths)} episodes in {cfg.out}")


def train_perception(cfg: Annotated[PerceptionTrainCfg, NoPrefix]) -> None:
    """Train the cooperative detector (single-agent pretraining, then cooperative steps); resumable."""
    from agcp_mj.perception.training import train

    print(train(cfg))


def eval_perception(cfg: Annotated[PerceptionEvalCfg, NoPrefix]) -> None:
    """Evaluate a detector checkpoint on held-out episodes: AP by partner set, mask ratio and AP vs tau,
    encode / fuse time."""
    from agcp_mj.perception.evaluate import evaluate, report_table

    print(report_table(evaluate(cfg)))


def perception_pipeline(cfg: Annotated[PipelineCfg, NoPrefix]) -> None:
    """Datasets, training of both fusions, evaluation and export of the shipped checkpoints; resumable."""
    from agcp_mj.perception.pipeline import run_pipeline

    run_pipeline(cfg)


def gen_traces(cfg: Annotated[TraceGenCfg, NoPrefix]) -> None:
    """Record decision-env traces from live mode: per slot the AP of every partner subset at every operating
    point of tau, payloads, confidence features, geometry, FLOPs (seeded, resumable; one .npz per episode)."""
    from agcp_mj.env.record import generate_traces

    paths = generate_traces(cfg)
    print(f"{len(paths)} trace episodes in {cfg.out}")


def merge_traces(cfg: Annotated[TraceMergeCfg, NoPrefix]) -> None:
    """Merge trace sets of the same episodes recorded at different operating points of tau (e.g. a 0 % set
    made later on another device) into one set with all of them; refuses sets that are not the same episodes."""
    from agcp_mj.env.record import merge_trace_sets

    paths = merge_trace_sets(cfg)
    print(f"{len(paths)} merged trace episodes in {cfg.out}")


def train(cfg: Annotated[TrainCfg, NoPrefix]) -> None:
    """Train a hierarchical learner (HPPO-AT, HPPO, HPPO-GRU, Fix-Frequency) on traces: progress bar,
    tensorboard, metrics.jsonl, checkpoints; rerun with the same --out to resume."""
    from agcp_mj.rl.train import train_hierarchical

    rows = train_hierarchical(cfg)
    if rows:
        r = rows[-1]
        print(f"iteration {r['iteration']}: AP {r['ap']:.3f}, latency {r['latency_ms']:.2f} ms, "
              f"Tchebycheff {r['tchebycheff']:.3f}; run in {cfg.out}")  # fmt: skip


def eval_(cfg: Annotated[EvalCfg, NoPrefix]) -> None:
    """Evaluate the non-learning policies and, with --checkpoint, a trained learner on the same trace
    replays: per-slot AP, latency and Tchebycheff distance (table + JSON with --out)."""
    from agcp_mj.rl.evaluate import evaluate_policies

    evaluate_policies(cfg)


def export(cfg: Annotated[ExportCfg, NoPrefix]) -> None:
    """Export both levels of an ``agcp train`` checkpoint as deterministic TorchScript and ONNX policies
    (``low_policy``, ``high_policy``; inputs and outputs in ``policies.json``)."""
    from agcp_mj.rl.export import export_policies

    export_policies(cfg)


def reproduce(cfg: Annotated[ReproduceCfg, NoPrefix]) -> None:
    """Regenerate the paper's Tables III-V and Figs. 4 and 6-9: train every learned row on the training
    traces, evaluate every row on held-out traces, write docs/RESULTS.md (resumable)."""
    from agcp_mj.rl.reproduce import run_reproduce

    run_reproduce(cfg)


def view(cfg: Annotated[ViewCfg, NoPrefix]) -> None:
    """Record a live episode for the rerun viewer (.rrd; --connect streams to a running viewer too): scene,
    agents, point clouds, GT and fused detections, confidence maps and masks, links, metrics, decisions."""
    from agcp_mj.viz.recorder import record_episode

    print(f"wrote {record_episode(cfg)} (open it with: rerun {cfg.out})")


COMMANDS: dict[str, Callable[..., None]] = {
    "demo": demo,
    "validate": validate,
    "scene-stats": scene_stats,
    "bench": bench,
    "gen-dataset": gen_dataset,
    "train-perception": train_perception,
    "eval-perception": eval_perception,
    "perception-pipeline": perception_pipeline,
    "gen-traces": gen_traces,
    "merge-traces": merge_traces,
    "train": train,
    "eval": eval_,
    "export": export,
    "reproduce": reproduce,
    "view": view,
}


def preset_in(argv: list[str]) -> str | None:
    """The value of ``--world.preset`` in a command line (``--world.preset X`` or ``--world.preset=X``)."""
    for i, arg in enumerate(argv):
        if arg == "--world.preset" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--world.preset="):
            return arg.split("=", 1)[1]
    return None


def with_world(cfg: object, world: WorldCfg) -> object:
    """``cfg`` (a config dataclass) with every ``WorldCfg`` inside it, at any depth, replaced by ``world``."""
    changes = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if isinstance(value, WorldCfg):
            changes[f.name] = world
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            new = with_world(value, world)
            if new is not value:
                changes[f.name] = new
    return dataclasses.replace(cfg, **changes) if changes else cfg


def _holds_world(cls: type) -> bool:
    hints = typing.get_type_hints(cls)
    return any(h is WorldCfg or (dataclasses.is_dataclass(h) and _holds_world(h)) for h in hints.values())


def _preset_command(fn: Callable[..., None], world: WorldCfg) -> Callable[..., None]:
    """``fn`` whose config defaults carry ``world`` (the preset's): a wrapper with a default argument, or, for
    a command of subcommands (``bench``), each subcommand's default."""
    (param,) = inspect.signature(fn).parameters.values()
    annotation = typing.get_type_hints(fn, include_extras=True)["cfg"]
    cls, *extras = typing.get_args(annotation)
    if typing.get_origin(cls) is Union:
        members = []
        for member in typing.get_args(cls):
            sub_cls, sub = typing.get_args(member)
            if _holds_world(sub_cls):
                sub = tyro.conf.subcommand(sub.name, default=with_world(sub_cls(), world))
            members.append(Annotated[sub_cls, sub])
        annotation, default = Annotated[Union[tuple(members)], *extras], inspect.Parameter.empty  # noqa: UP007
    elif _holds_world(cls):
        default = with_world(cls(), world)
    else:
        return fn

    def command(cfg):
        return fn(cfg)

    command.__name__, command.__doc__ = fn.__name__, fn.__doc__
    command.__annotations__ = {"cfg": annotation, "return": None}
    command.__signature__ = inspect.Signature([param.replace(annotation=annotation, default=default)])
    return command


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``agcp`` console script. ``--world.preset NAME`` anywhere on the command line makes
    the preset's settings the defaults of every other ``--world.*`` option of the command."""
    args = sys.argv[1:] if argv is None else list(argv)
    commands = COMMANDS
    preset = preset_in(args)
    if preset is not None:
        if preset not in PRESET_NAMES:
            print(
                f"error: --world.preset: unknown preset {preset!r}; known: {', '.join(PRESET_NAMES)}", file=sys.stderr
            )
            raise SystemExit(2)
        world = world_preset(preset)
        commands = {name: _preset_command(fn, world) for name, fn in COMMANDS.items()}
    tyro.extras.subcommand_cli_from_dict(
        commands, args=args, description="agcp-mj: air-ground cooperative perception testbed in MuJoCo."
    )


if __name__ == "__main__":
    main()
