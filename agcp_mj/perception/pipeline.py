"""The full perception recipe behind the shipped checkpoints (``agcp perception pipeline``): training and
held-out datasets, single-agent pretraining, cooperative training of the attention and the max-fusion
model from the same pretrained weights, their evaluation and the float16 export to ``assets/models``. With
``presets`` the datasets are recorded per world preset and the models train on all of them together; each
model is evaluated on every preset's held-out set together (its operating points) and on each alone, by
partner set and, agent type by agent type, alone (the model card).

Every stage is resumable: run it again (on the same ``root``) after an interruption or a ``deadline_s`` stop
and it carries on where it stopped. With ``parallel`` the two cooperative trainings, and the
evaluations two at a time, run as processes sharing the device.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import time

import torch

from agcp_mj.output import write_text_atomic
from agcp_mj.perception.config import PerceptionEvalCfg, PerceptionTrainCfg, PipelineCfg
from agcp_mj.perception.dataset import generate_dataset
from agcp_mj.perception.evaluate import evaluate, report_table
from agcp_mj.perception.runtime import export_model
from agcp_mj.perception.training import train
from agcp_mj.presets import world_preset

FUSIONS = ("attention", "max")
TRAINING_OPTIONS = ("device", "seed", "batch_frames", "balance_types", "turn_deg")
"""``PipelineCfg`` fields passed to both training stages as they are (the steps, model and progress bar
are set per stage)."""


def _run_all(fn, cfgs: list, parallel: bool, processes: int = len(FUSIONS)) -> None:
    """``fn`` on each of ``cfgs``: with ``parallel`` as spawned processes, at most ``processes`` at a time
    (one per fusion: every evaluation of a multi-preset card at once would oversubscribe the machine)."""
    if not (parallel and len(cfgs) > 1):
        for c in cfgs:
            fn(c)
        return
    ctx = multiprocessing.get_context("spawn")
    for i in range(0, len(cfgs), processes):
        procs = [ctx.Process(target=fn, args=(c,)) for c in cfgs[i : i + processes]]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        failed = [p.exitcode for p in procs if p.exitcode]
        if failed:  # the rest is not started
            raise RuntimeError(f"a parallel stage failed (exit codes {failed})")


def run_pipeline(cfg: PipelineCfg) -> dict:
    """Runs (or resumes) every stage; returns the evaluations by fusion (empty when stopped early)."""
    t0 = time.monotonic()
    left = lambda: max(cfg.deadline_s - (time.monotonic() - t0), 1.0) if cfg.deadline_s else 0.0  # noqa: E731
    root = cfg.root

    def done(stage: str) -> None:
        print(f"[pipeline] {stage} done at {time.monotonic() - t0:.0f} s", flush=True)

    worlds = {p: world_preset(p) for p in cfg.presets} or {"": cfg.data.world}
    folders: dict[str, list] = {"train": [], "test": []}
    for name, episodes, seed in (
        ("train", cfg.data.episodes, cfg.data.seed),
        ("test", cfg.test_episodes, cfg.test_seed),
    ):
        for preset, world in worlds.items():
            out = root / f"dataset_{name}" / preset if preset else root / f"dataset_{name}"
            generate_dataset(dataclasses.replace(cfg.data, out=out, episodes=episodes, seed=seed, world=world,
                                                 grid=cfg.model.grid, progress=cfg.progress))  # fmt: skip
            folders[name].append(out)
            done(f"dataset_{name}{' ' + preset if preset else ''}")
    common = {"data": tuple(folders["train"]), **{name: getattr(cfg, name) for name in TRAINING_OPTIONS}}
    pre = PerceptionTrainCfg(
        out=root / "pretrain",
        model=cfg.model,
        pretrain_steps=cfg.pretrain_steps,
        coop_steps=0,
        time_limit_s=left(),
        progress=cfg.progress,
        **common,
    )
    if not (pre.out / "model.pt").exists():
        train(pre)
        if torch.cuda.is_available():
            torch.cuda.empty_cache()  # the cooperative trainings may run as other processes on the same GPU
        if not (pre.out / "model.pt").exists():
            return {}
    done("pretrain")
    coops = [
        PerceptionTrainCfg(
            out=root / f"coop_{fusion}",
            init=pre.out / "model.pt",
            model=dataclasses.replace(cfg.model, fusion=fusion),
            pretrain_steps=0,
            coop_steps=cfg.coop_steps,
            time_limit_s=left(),
            progress=cfg.progress and not cfg.parallel,
            **common,
        )
        for fusion in FUSIONS
    ]
    todo = [c for c in coops if not (c.out / "model.pt").exists()]
    _run_all(train, todo, cfg.parallel)
    if any(not (c.out / "model.pt").exists() for c in coops):
        return {}
    done("coop")
    tests = {"": tuple(folders["test"])}  # every held-out set together (its operating points), then each
    if cfg.presets:
        tests |= {p: (f,) for p, f in zip(cfg.presets, folders["test"], strict=True)}
    evals = {
        (preset, f): PerceptionEvalCfg(
            model=c.out / "model.pt",
            data=data,
            out=root / f"eval_{f}{'_' + preset if preset else ''}.json",
            device=cfg.device,
            progress=cfg.progress and not cfg.parallel,
        )
        for preset, data in tests.items()
        for c, f in zip(coops, FUSIONS, strict=True)
    }
    singles = {  # the model card: each agent type's own detector on each preset
        key: dataclasses.replace(e, out=e.out.with_name(e.out.stem + "_single.json"), single_agent=True)
        for key, e in evals.items()
        if key[0]
    }
    _run_all(evaluate, [e for e in [*evals.values(), *singles.values()] if not e.out.exists()], cfg.parallel)
    done("eval")

    def read(e: PerceptionEvalCfg) -> dict:
        return json.loads(e.out.read_text())

    results = {}
    for c, f in zip(coops, FUSIONS, strict=True):
        result = read(evals["", f])
        if cfg.presets:
            result["presets"] = {
                p: read(evals[p, f]) | {"single_agent": read(singles[p, f])["single_agent"]} for p in cfg.presets
            }
        results[f] = result
        dst = export_model(c.out / "model.pt", cfg.export / f"perception_{f}.pt", evaluation=result)
        write_text_atomic(cfg.export / f"perception_{f}.eval.json", json.dumps(result, indent=2))
        print(f"\n## {f} fusion ({dst}, {dst.stat().st_size / 1e6:.2f} MB)\n\n{report_table(result)}")
        for p, r in result.get("presets", {}).items():
            print(f"\n### {f} fusion on {p}\n\n{report_table(r)}")
    return results
