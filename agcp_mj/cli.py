"""The ``agcp`` command, grouped by noun: ``agcp <noun> <verb> [options]``; ``agcp demo`` and ``agcp view``
stand alone. A command's options are generated from its config dataclass (tyro): ``--help`` imports only the
config's module, the command's code is imported when it runs.

``--world.preset NAME`` anywhere on a command line makes the preset's settings the defaults of every other
``--world.*`` and ``--env.*`` option (``agcp_mj.presets``: its world and its decision env); ``--verbose``
shows Warp's module-load lines and rsl-rl's network printouts.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import sys
import typing
from collections.abc import Callable
from dataclasses import dataclass

NOUNS = {
    "scene": "scene files: check them, measure what the ego and its partners see",
    "perception": "the cooperative detector: record datasets, train, evaluate, the whole pipeline",
    "traces": "decision-env traces recorded from live worlds",
    "rl": "the decision learners: train, evaluate, export, reproduce the paper's tables",
    "bench": "benchmarks (a table and JSON)",
}
"""Command groups and what each is about."""


@dataclass(frozen=True)
class Command:
    """A command: its config class (``module:Class``) and what runs it, with the config as its argument."""

    config: str
    run: Callable[[object], None]

    @property
    def summary(self) -> str:
        """The first line of the command's description."""
        return (self.run.__doc__ or "").strip().split("\n")[0]

    def config_class(self) -> type:
        module, name = self.config.split(":")
        return getattr(importlib.import_module(module), name)


def demo(cfg) -> None:
    """Simulate one episode of the default world live and print what happened.

    Builds the scene, runs one 20 s episode (100 slots) with a non-learning policy deciding the partners
    and prints AP, latency, Tchebycheff distance and scene statistics.
    """
    from agcp_mj.demo import run_demo

    run_demo(cfg)


def view(cfg) -> None:
    """Record a live or trace episode for the rerun viewer.

    Writes an .rrd (--connect streams to a running viewer too): scene, agents, point clouds, GT and fused
    detections, confidence maps and masks, links, metrics, decisions.
    """
    from agcp_mj.viz.recorder import record_episode

    print(f"wrote {record_episode(cfg)} (open it with: rerun {cfg.out})")


def scene_validate(cfg) -> None:
    """Check scene files against the conventions of docs/scene-authoring.md.

    One line naming the problem and exit status 1 for each broken file; with --build, each scene is also
    composed into a world.
    """
    from agcp_mj.scene.validate import validate_scenes

    validate_scenes(cfg)


def scene_stats(cfg) -> None:
    """Measure what the ego, its partners, UAVs and RSUs see in each preset.

    Over seeds x slots: vehicles in the ego's grid, what only partners, UAVs or the RSU see, CAV-CAV link
    states, physics cost. Table, JSON and, with --doc, the markdown page.
    """
    from agcp_mj.scene_stats import run_scenario_stats

    run_scenario_stats(cfg)


def perception_record(cfg) -> None:
    """Record a perception dataset from live worlds.

    Seeded and resumable; one .npz per episode.
    """
    from agcp_mj.perception.dataset import generate_dataset

    paths = generate_dataset(cfg)
    print(f"{len(paths)} episodes in {cfg.out}")


def perception_train(cfg) -> None:
    """Train the cooperative detector.

    Single-agent pretraining, then cooperative steps; resumable (rerun with the same --out).
    """
    from agcp_mj.perception.training import train

    print(train(cfg))


def perception_eval(cfg) -> None:
    """Evaluate a detector checkpoint on held-out episodes.

    AP by partner set and mask ratio, AP against tau, encode and fuse time.
    """
    from agcp_mj.perception.evaluate import evaluate, report_table

    print(report_table(evaluate(cfg)))


def perception_pipeline(cfg) -> None:
    """Make the shipped detectors: datasets, training of both fusions, evaluation, export.

    Resumable.
    """
    from agcp_mj.perception.pipeline import run_pipeline

    run_pipeline(cfg)


def traces_record(cfg) -> None:
    """Record decision-env traces from live worlds.

    Per slot the AP of every partner subset at every operating point of tau, payloads, confidence
    features, geometry, FLOPs. Seeded and resumable.
    """
    from agcp_mj.env.record import generate_traces

    paths = generate_traces(cfg)
    print(f"{len(paths)} trace episodes in {cfg.out}")


def traces_suite(cfg) -> None:
    """Record the benchmark's trace sets: per preset and fusion a training and a held-out set.

    Held-out sets first; resumable.
    """
    from agcp_mj.env.record import record_suite

    folders = record_suite(cfg)
    print(f"{len(folders)} trace sets under {cfg.out}")


def traces_merge(cfg) -> None:
    """Merge trace sets of the same episodes recorded at different operating points.

    Refuses sets that are not the same episodes.
    """
    from agcp_mj.env.record import merge_trace_sets

    paths = merge_trace_sets(cfg)
    print(f"{len(paths)} merged trace episodes in {cfg.out}")


def rl_train(cfg) -> None:
    """Train a hierarchical learner on traces or live worlds.

    HPPO-AT, its baselines and the off-policy learners: progress bar, tensorboard, metrics.jsonl,
    checkpoints; rerun with the same --out to resume.
    """
    from agcp_mj.rl.train import train_hierarchical

    rows = train_hierarchical(cfg)
    if rows:
        r = rows[-1]
        print(f"iteration {r['iteration']}: AP {r['ap']:.3f}, latency {r['latency_ms']:.2f} ms, "
              f"Tchebycheff {r['tchebycheff']:.3f}; run in {cfg.out}")  # fmt: skip


def rl_eval(cfg) -> None:
    """Evaluate the non-learning policies and a trained learner on the same trace replays.

    Per-slot AP, latency and Tchebycheff distance: a table, and JSON with --out.
    """
    from agcp_mj.rl.evaluate import evaluate_policies

    evaluate_policies(cfg)


def rl_export(cfg) -> None:
    """Export both levels of a trained learner as TorchScript and ONNX policies.

    Deterministic ``low_policy`` and ``high_policy``; their inputs and outputs in ``policies.json``.
    """
    from agcp_mj.rl.export import export_policies

    export_policies(cfg)


def rl_reproduce(cfg) -> None:
    """Regenerate the paper's Tables III-V and Figs. 4 and 6-9.

    Trains every learned row on the training traces, evaluates every row on held-out traces and writes the
    report; resumable.
    """
    from agcp_mj.rl.reproduce import run_reproduce

    run_reproduce(cfg)


def _bench(module: str, function: str, doc: str) -> Callable[[object], None]:
    def run(cfg) -> None:
        getattr(importlib.import_module(module), function)(cfg)

    run.__doc__ = doc
    return run


COMMANDS: dict[str, Command] = {
    "demo": Command("agcp_mj.env.config:DemoCfg", demo),
    "view": Command("agcp_mj.viz.config:ViewCfg", view),
    "scene validate": Command("agcp_mj.scene.config:ValidateCfg", scene_validate),
    "scene stats": Command("agcp_mj.bench.config:ScenarioStatsCfg", scene_stats),
    "perception record": Command("agcp_mj.perception.config:DatasetCfg", perception_record),
    "perception train": Command("agcp_mj.perception.config:PerceptionTrainCfg", perception_train),
    "perception eval": Command("agcp_mj.perception.config:PerceptionEvalCfg", perception_eval),
    "perception pipeline": Command("agcp_mj.perception.config:PipelineCfg", perception_pipeline),
    "traces record": Command("agcp_mj.env.config:TraceGenCfg", traces_record),
    "traces merge": Command("agcp_mj.env.config:TraceMergeCfg", traces_merge),
    "traces suite": Command("agcp_mj.env.config:TraceSuiteCfg", traces_suite),
    "rl train": Command("agcp_mj.rl.config:TrainCfg", rl_train),
    "rl eval": Command("agcp_mj.rl.config:EvalCfg", rl_eval),
    "rl export": Command("agcp_mj.rl.config:ExportCfg", rl_export),
    "rl reproduce": Command("agcp_mj.rl.config:ReproduceCfg", rl_reproduce),
    "bench physics": Command(
        "agcp_mj.bench.config:PhysicsBenchCfg",
        _bench(
            "agcp_mj.bench.physics",
            "run_physics_bench",
            "Physics steps per second of a world, against a bare MuJoCo model of the same bodies.",
        ),
    ),
    "bench lidar": Command(
        "agcp_mj.bench.config:LidarBenchCfg",
        _bench(
            "agcp_mj.bench.lidar",
            "run_lidar_bench",
            "LiDAR rays per second against mj_multiRay and mujoco_warp (--sweep: the CUDA launch settings).",
        ),
    ),
    "bench perception": Command(
        "agcp_mj.bench.config:PerceptionBenchCfg",
        _bench("agcp_mj.bench.perception", "run_perception_bench", "Encode and fuse time of the detector."),
    ),
    "bench subsets": Command(
        "agcp_mj.bench.config:SubsetBenchCfg",
        _bench(
            "agcp_mj.bench.subsets",
            "run_subset_bench",
            "The AP of all 2^C partner subsets of a slot, timed against fusing each subset on its own.",
        ),
    ),
    "bench env": Command(
        "agcp_mj.bench.config:EnvBenchCfg",
        _bench("agcp_mj.bench.env", "run_env_bench", "Decision-env slot-steps per second in trace and live mode."),
    ),
    "bench power": Command(
        "agcp_mj.bench.config:PowerBenchCfg",
        _bench("agcp_mj.bench.power", "run_power_bench", "How much the partner choice can matter on trace sets."),
    ),
    "bench train": Command(
        "agcp_mj.bench.config:TrainBenchCfg",
        _bench("agcp_mj.bench.train", "run_train_bench", "HPPO-AT's time to converge in trace mode."),
    ),
}
"""Every command, by its words on the command line."""

RENAMED = {
    "validate": "scene validate",
    "scene-stats": "scene stats",
    "gen-dataset": "perception record",
    "train-perception": "perception train",
    "eval-perception": "perception eval",
    "perception-pipeline": "perception pipeline",
    "gen-traces": "traces record",
    "merge-traces": "traces merge",
    "train": "rl train",
    "eval": "rl eval",
    "export": "rl export",
    "reproduce": "rl reproduce",
}
"""Former command names, answered with the current one."""


def overview(noun: str | None = None) -> str:
    """The commands (of one noun) with one line each."""
    names = [n for n in COMMANDS if noun is None or n.startswith(noun + " ")]
    width = max(len(n) for n in names) + 2
    lines = ["usage: agcp <command> [--help] [options]" if noun is None else f"usage: agcp {noun} <verb> [--help]"]
    lines += ["", "agcp-mj: air-ground cooperative perception testbed in MuJoCo.", ""] if noun is None else [""]
    previous = None
    for name in names:
        group = name.split(" ")[0] if " " in name else None
        if noun is None and group != previous and group is not None:
            lines.append(f"{group}: {NOUNS[group]}")
        previous = group
        summary = COMMANDS[name].summary
        lines.append(f"  {name.ljust(width)}{summary[:100] + ('...' if len(summary) > 100 else '')}")
    lines += ["", "global options: --world.preset NAME (a preset's world and env as the defaults), --verbose, --debug"]
    return "\n".join(lines)


def find_command(args: list[str]) -> tuple[str, list[str]]:
    """The command named at the start of ``args`` and the rest; prints help or a one-line error and exits
    when there is none."""
    if not args or args[0] in ("-h", "--help"):
        print(overview())
        raise SystemExit(0 if args else 2)
    if len(args) > 1 and f"{args[0]} {args[1]}" in COMMANDS:
        return f"{args[0]} {args[1]}", args[2:]
    if args[0] in COMMANDS:
        return args[0], args[1:]
    if args[0] in NOUNS:
        if len(args) == 1 or args[1] in ("-h", "--help"):
            print(overview(args[0]))
            raise SystemExit(0 if len(args) > 1 else 2)
        verbs = [n.split(" ")[1] for n in COMMANDS if n.startswith(args[0] + " ")]
        _fail(f"agcp {args[0]}: unknown verb {args[1]!r}; known: {', '.join(verbs)}")
    if args[0] in RENAMED:
        _fail(f"'agcp {args[0]}' is now 'agcp {RENAMED[args[0]]}'")
    _fail(f"unknown command {args[0]!r}; commands: {', '.join(sorted({n.split(' ')[0] for n in COMMANDS}))}")
    raise AssertionError  # unreachable


def _fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def preset_in(argv: list[str]) -> str | None:
    """The value of ``--world.preset`` in a command line (``--world.preset X`` or ``--world.preset=X``)."""
    for i, arg in enumerate(argv):
        if arg == "--world.preset" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--world.preset="):
            return arg.split("=", 1)[1]
    return None


def without_preset(argv: list[str]) -> list[str]:
    """``argv`` without its ``--world.preset`` option."""
    out, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--world.preset":
            skip = True
        elif not arg.startswith("--world.preset="):
            out.append(arg)
    return out


def with_preset(cfg: object, world: object, preset: str) -> object:
    """``cfg`` (a config dataclass) with every ``WorldCfg`` inside it, at any depth, replaced by ``world``,
    every ``EnvCfg`` given preset ``preset``'s env settings (``agcp_mj.presets.env_preset``) and every
    detector left at the shipped default (a ``model`` or ``live_model`` field) the preset's
    (``agcp_mj.presets.preset_model``)."""
    from agcp_mj.env.config import EnvCfg
    from agcp_mj.paths import asset_path
    from agcp_mj.presets import env_preset, preset_model

    changes = {}
    default_model = asset_path("models", "perception_attention.pt")
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if f.name in ("model", "live_model") and value == default_model:
            changes[f.name] = preset_model(preset)
        elif type(value) is type(world):
            changes[f.name] = world
        elif isinstance(value, EnvCfg):
            changes[f.name] = env_preset(preset, value)
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            new = with_preset(value, world, preset)
            if new is not value:
                changes[f.name] = new
    return dataclasses.replace(cfg, **changes) if changes else cfg


def _holds(cls: type, target: type) -> bool:
    hints = typing.get_type_hints(cls)
    return any(h is target or (dataclasses.is_dataclass(h) and _holds(h, target)) for h in hints.values())


def holds_world(cls: type) -> bool:
    """Whether the config class ``cls`` has a ``WorldCfg`` at some depth."""
    from agcp_mj.scene.config import WorldCfg

    return _holds(cls, WorldCfg)


def has_world_option(cls: type) -> bool:
    """Whether ``--world.preset`` is an option of the config class ``cls`` itself (a ``WorldCfg`` field named
    ``world``); where its world sits deeper (``rl train``'s ``live.world``) the preset only sets defaults."""
    from agcp_mj.scene.config import WorldCfg

    return typing.get_type_hints(cls).get("world") is WorldCfg


def holds_env(cls: type) -> bool:
    """Whether the config class ``cls`` has an ``EnvCfg`` at some depth."""
    from agcp_mj.env.config import EnvCfg

    return _holds(cls, EnvCfg)


def parse(name: str, args: list[str]) -> object:
    """The config of command ``name`` from its options ``args`` (tyro; ``--help`` prints and exits)."""
    import tyro

    cls = COMMANDS[name].config_class()
    default = None
    preset = preset_in(args)
    if preset is not None:
        from agcp_mj.presets import world_preset
        from agcp_mj.scene.config import PRESET_NAMES

        if preset not in PRESET_NAMES:
            _fail(f"--world.preset: unknown preset {preset!r}; known: {', '.join(PRESET_NAMES)}")
        if holds_world(cls) or holds_env(cls):
            default = with_preset(cls(), world_preset(preset), preset)
        if not has_world_option(cls):  # the preset named only defaults: not an option of this command
            args = without_preset(args)
    doc = COMMANDS[name].run.__doc__
    return tyro.cli(cls, args=args, default=default, prog=f"agcp {name}", description=inspect.cleandoc(doc or ""))


OUTPUT_FIELDS = ("out", "root", "export", "results", "doc")
"""Config fields that name where a command writes: checked writable before the work starts."""


def check_outputs(cfg: object) -> None:
    """Creates the output folders of ``cfg`` (the folder of an output file) and writes a probe file in each,
    so that a path that cannot be written fails now, not after the work."""
    for name in OUTPUT_FIELDS:
        path = getattr(cfg, name, None)
        if path is None:
            continue
        folder = path.parent if path.suffix else path
        existing = next(p for p in (folder, *folder.parents) if p.exists())
        if not existing.is_dir():
            raise NotADirectoryError(f"--{name} {path}: {existing} is a file, not a folder")
        probe = folder / ".agcp-write-check"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            probe.write_text("")
            probe.unlink()
        except OSError as exc:
            raise OSError(f"--{name.replace('_', '-')} {path}: cannot be written ({exc.strerror or exc})") from None


def is_user_error(exc: BaseException) -> bool:
    """Errors of the project's own checks, bad inputs and the file system (one line each on the command
    line); anything else is a bug and keeps its traceback."""
    return isinstance(exc, ValueError | OSError) or type(exc).__name__ == "SimulationError"


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``agcp`` console script. An error of the user's input or the file system prints
    one line and exits with status 2 (``--debug``: the traceback instead)."""
    args = sys.argv[1:] if argv is None else list(argv)
    verbose, debug = "--verbose" in args, "--debug" in args
    args = [a for a in args if a not in ("--verbose", "--debug")]
    name, rest = find_command(args)
    try:
        cfg = parse(name, rest)
        check_outputs(cfg)
        from agcp_mj.verbosity import set_verbose

        set_verbose(verbose)
        COMMANDS[name].run(cfg)
    except Exception as exc:
        if debug or not is_user_error(exc):
            raise
        print(f"error: {' '.join(str(exc).split())} (--debug shows where)", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
