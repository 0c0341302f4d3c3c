"""The perception recipe end to end on a tiny scene: datasets, pretraining, both cooperative trainings as two
processes, held-out evaluation, float16 export; a second run finds every stage done."""

import dataclasses
import json

import pytest

from agcp_mj.paths import portable_path
from agcp_mj.perception.config import DatasetCfg, PerceptionTrainCfg, PipelineCfg
from agcp_mj.perception.pipeline import FUSIONS, TRAINING_OPTIONS, run_pipeline
from agcp_mj.perception.runtime import load_model
from tests.perception.test_dataset import small_cfg
from tests.perception.test_training_loop import TINY


def tiny_pipeline(tmp_path, data: DatasetCfg, **changes) -> PipelineCfg:
    """A pipeline of the tiny detector on the CPU, one held-out episode, writing under ``tmp_path``."""
    base = dict(root=tmp_path / "run", export=tmp_path / "export", data=data, test_episodes=1, device="cpu",
                model=TINY, progress=False)  # fmt: skip
    return PipelineCfg(**(base | changes))


@pytest.mark.slow  # the default suite stays under 5 minutes on the 2-core CPU
def test_pipeline_trains_both_fusions_in_parallel_evaluates_exports_and_resumes(tmp_path, capsys):
    world = small_cfg(tmp_path).world
    data = DatasetCfg(episodes=2, slots_per_episode=6, frame_every=2, world=world, workers=1)
    cfg = tiny_pipeline(tmp_path, data, pretrain_steps=6, coop_steps=4, batch_frames=2, parallel=True)
    results = run_pipeline(cfg)
    assert set(results) == set(FUSIONS)
    for fusion in FUSIONS:
        model = load_model(cfg.export / f"perception_{fusion}.pt")
        assert model.cfg.fusion == fusion and model.cfg.grid == TINY.grid
        assert json.loads((cfg.export / f"perception_{fusion}.eval.json").read_text()) == results[fusion]
        steps = [
            json.loads(x)["step"] for x in (cfg.root / f"coop_{fusion}" / "metrics.jsonl").read_text().splitlines()
        ]
        assert steps[-1] == 4  # the cooperative run: its own steps, from the pretrained weights
    meta = json.loads((cfg.root / "dataset_train" / "meta.json").read_text())
    assert meta["config"]["slots_per_episode"] == 6 and meta["config"]["world"]["scene"] == portable_path(world.scene)
    assert len(list((cfg.root / "dataset_train").glob("episode_*.npz"))) == 2
    capsys.readouterr()
    assert run_pipeline(cfg) == results  # every stage found done
    assert "[train]" not in capsys.readouterr().out


@pytest.mark.slow
def test_a_pipeline_over_two_presets_trains_on_both_and_reports_each(tmp_path):
    data = DatasetCfg(episodes=1, slots_per_episode=6, frame_every=3, workers=1)
    cfg = tiny_pipeline(tmp_path, data, presets=("expressway", "urban"), pretrain_steps=2, coop_steps=2,
                        batch_frames=1, parallel=False)  # fmt: skip
    results = run_pipeline(cfg)
    for preset in cfg.presets:
        meta = json.loads((cfg.root / "dataset_train" / preset / "meta.json").read_text())
        assert meta["config"]["world"]["preset"] == preset
    train = json.loads((cfg.root / "coop_attention" / "config.json").read_text())
    assert len(train["data"]) == 2  # trained on both presets' frames
    card = results["attention"]["presets"]
    assert set(card) == {"expressway", "urban"}
    assert set(card["urban"]["single_agent"]) == {"cav", "rsu", "uav"} and "ego only" in card["urban"]["partner_sets"]
    assert results["attention"]["frames"] == sum(card[p]["frames"] for p in cfg.presets)  # all held-out sets


def test_every_training_option_of_the_pipeline_reaches_both_stages():
    names = lambda cls: {f.name for f in dataclasses.fields(cls)}  # noqa: E731
    shared = names(PipelineCfg) & names(PerceptionTrainCfg)
    per_stage = {"data", "model", "pretrain_steps", "coop_steps", "progress"}  # set by the pipeline stage by stage
    assert set(TRAINING_OPTIONS) == shared - per_stage


def _count_running(folder) -> None:
    """A stage's job: marks itself running, notes how many jobs run beside it, then finishes."""
    import time
    from pathlib import Path

    folder = Path(folder)
    me = folder / f"running_{time.monotonic_ns()}"
    me.touch()
    time.sleep(0.5)
    (folder / f"seen_{me.name}").write_text(str(len(list(folder.glob("running_*")))))
    me.unlink()


@pytest.mark.slow  # five spawned interpreters
def test_parallel_stages_run_at_most_one_process_per_fusion_at_a_time(tmp_path):
    from agcp_mj.perception.pipeline import _run_all

    _run_all(_count_running, [tmp_path] * 5, parallel=True)  # a multi-preset card has 14 evaluations
    seen = [int(p.read_text()) for p in tmp_path.glob("seen_*")]
    assert len(seen) == 5 and max(seen) <= len(FUSIONS)


def _fail_on_first(folder) -> None:
    """Fails if no job has run before it, else leaves a mark."""
    from pathlib import Path

    marks = sorted(Path(folder).glob("mark_*"))
    if not (Path(folder) / "first").exists():
        (Path(folder) / "first").touch()
        raise SystemExit(3)
    (Path(folder) / f"mark_{len(marks)}").touch()


@pytest.mark.slow  # spawned interpreters
def test_a_failed_parallel_batch_stops_the_stage_before_the_next_batch(tmp_path):
    from agcp_mj.perception.pipeline import _run_all

    with pytest.raises(RuntimeError, match="exit codes"):
        _run_all(_fail_on_first, [tmp_path] * 4, parallel=True, processes=1)
    assert not list(tmp_path.glob("mark_*"))  # nothing after the failed one ran
