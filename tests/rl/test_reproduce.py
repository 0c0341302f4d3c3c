"""agcp rl reproduce on tiny traces: trains the learned rows, evaluates every row, writes the report."""

import json

import pytest

from agcp_mj.env import EnvCfg, save_trace
from agcp_mj.env.trace import synthetic_trace
from tests.rl.tiny import TINY


def test_t_quantiles_and_intervals():
    from agcp_mj.rl.rows import summarize, t95

    assert t95(2) == pytest.approx(12.706) and t95(41) == pytest.approx(2.021) and t95(1000) == pytest.approx(1.96)
    mean, half = summarize([1.0, 2.0, 3.0])
    assert mean == pytest.approx(2.0) and half == pytest.approx(4.303 * 1.0 / 3**0.5)


def test_reproduce_writes_tables_with_intervals_and_skips_missing_max_traces(tmp_path):
    from agcp_mj.rl.config import ReproduceCfg
    from agcp_mj.rl.reproduce import run_reproduce

    for name, seed in (("attention", 0), ("attention_test", 50)):
        save_trace(tmp_path / name / "episode_000000.npz", synthetic_trace(seed, slots=30, candidates=7, taus=3))
    cfg = ReproduceCfg(traces=tmp_path / "attention", out=tmp_path / "out", results=tmp_path / "docs" / "RESULTS.md",
                       tables=("III", "V"), mask_ratios=(0.98,), learners=("hppo-at",), iterations=1,
                       eval_seeds=2, envs=2, env=EnvCfg(episode_slots=20), hppo=TINY, progress=False)  # fmt: skip
    evals = run_reproduce(cfg)
    runs = sorted(p.name for p in (tmp_path / "out" / "runs").iterdir())
    assert len(runs) == 3 and any(r.startswith("fix-frequency") for r in runs)  # hppo-at shared by III and V
    ev = evals["hppo-at_attention_mr0.98_w5-1_cav-rsu-uav"]
    assert len(ev["episodes"]["ap"]) == 4 and len(ev["stepwise_10"]["ap"]) == 2  # 2 seeds x 2 envs; 20 slots
    assert all(0.0 <= a <= 1.0 for a in ev["episodes"]["ap"])
    assert evals["no-coop_attention_mr0.98_w5-1_cav-rsu-uav"]["episodes"]["partners"] == [0.0] * 4
    text = (tmp_path / "docs" / "RESULTS.md").read_text()
    assert "## Table III" in text and "## Table V" in text and "| No-Coop | " in text and "±" in text
    assert "Required outcome at mask ratio 0.98" in text
    assert "## The paper's findings" in text and "| not run | needs Table IV's" in text  # Table IV not asked for
    assert "## Not run" in text and "NoFusionAT" in text  # no max-fusion traces here
    assert (tmp_path / "docs" / "results" / "fig4_training.png").exists()
    # resumable: a second run trains nothing and reads the stored evaluations
    before = {p: p.stat().st_mtime for p in (tmp_path / "out" / "evals").iterdir()}
    again = run_reproduce(cfg)
    assert json.dumps(again, sort_keys=True) == json.dumps(evals, sort_keys=True)
    assert {p: p.stat().st_mtime for p in (tmp_path / "out" / "evals").iterdir()} == before


def test_rows_at_an_operating_point_the_traces_lack_are_reported_not_run(tmp_path):
    from agcp_mj.rl.config import ReproduceCfg
    from agcp_mj.rl.reproduce import unrecorded_points
    from agcp_mj.rl.rows import cells

    for name in ("attention", "attention_test"):  # two operating points recorded: 0.78 and 0.98
        save_trace(tmp_path / name / "episode_000000.npz", synthetic_trace(0, slots=12, candidates=7, taus=2))
    cfg = ReproduceCfg(traces=tmp_path / "attention", tables=("IV",), progress=False)
    rows = cells(cfg)
    skipped = unrecorded_points(cfg, rows)
    assert [c.label for c, _ in skipped] == ["mask ratio 0"]  # Table IV's uncompressed row, and only it
    assert "records mask ratios [0.78, 0.98] only" in skipped[0][1]
