"""A resumed training run rewrites no history: metrics past its checkpoint dropped, other settings refused."""

import dataclasses
import json

import pytest

from agcp_mj.env.config import EnvCfg
from agcp_mj.env.trace import save_trace, synthetic_trace
from agcp_mj.rl.config import TrainCfg
from agcp_mj.rl.train import train_hierarchical
from tests.rl.tiny import TINY


@pytest.fixture
def run(tmp_path) -> TrainCfg:
    for s in range(2):
        save_trace(tmp_path / f"episode_{s:06d}.npz", synthetic_trace(s, slots=40, candidates=7, taus=3))
    return TrainCfg(traces=tmp_path, out=tmp_path / "run", iterations=2, hppo=TINY, env=EnvCfg(episode_slots=30),
                    progress=False)  # fmt: skip


def _iterations(cfg: TrainCfg) -> list[int]:
    return [json.loads(line)["iteration"] for line in (cfg.out / "metrics.jsonl").read_text().splitlines()]


def test_a_resume_drops_the_rows_logged_after_its_checkpoint(run):
    train_hierarchical(run)  # checkpoint after iteration 2
    log = run.out / "metrics.jsonl"
    rows = log.read_text().splitlines()
    # a kill after logging two more iterations, before their checkpoint, the last line cut short
    log.write_text("\n".join([*rows, rows[-1].replace('"iteration": 1', '"iteration": 2'), '{"iteration": 3, "a']))
    train_hierarchical(dataclasses.replace(run, iterations=3))
    assert _iterations(run) == [0, 1, 2]


def test_a_run_killed_before_its_first_checkpoint_starts_its_log_again(run):
    run.out.mkdir(parents=True)
    (run.out / "metrics.jsonl").write_text('{"iteration": 0}\n{"iteration": 1}\n')  # no last.pt
    train_hierarchical(run)
    assert _iterations(run) == [0, 1]


def test_a_resume_with_another_objective_is_refused_naming_it(run):
    train_hierarchical(run)
    other = dataclasses.replace(run, iterations=3, env=dataclasses.replace(run.env, weights=(1.0, 5.0)))
    with pytest.raises(ValueError, match=r"other settings \(env\.weights\); use another --out, or --allow-changed"):
        train_hierarchical(other)
    assert _iterations(run) == [0, 1]  # nothing written
    train_hierarchical(dataclasses.replace(other, allow_changed=True))
    assert _iterations(run) == [0, 1, 2]
    assert json.loads((run.out / "config.json").read_text())["env"]["weights"] == [1.0, 5.0]


def test_a_resumed_run_follows_the_uninterrupted_curve_exactly(run, tmp_path):
    def curve(cfg: TrainCfg) -> list[dict]:
        rows = [json.loads(line) for line in (cfg.out / "metrics.jsonl").read_text().splitlines()]
        return [{k: v for k, v in r.items() if k != "time_s"} for r in rows]

    whole = dataclasses.replace(run, out=tmp_path / "whole", iterations=4)
    train_hierarchical(whole)
    train_hierarchical(dataclasses.replace(run, iterations=2))  # stopped after its checkpoint at 2
    train_hierarchical(dataclasses.replace(run, iterations=4))  # and resumed
    assert curve(run) == curve(whole)
