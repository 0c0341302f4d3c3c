"""The training recipes of ``train/``: each runs on the library and agrees with the command it spells out."""

import dataclasses

import pytest
import torch

from agcp_mj.env.config import EnvCfg
from agcp_mj.paths import asset_path
from agcp_mj.perception.runtime import load_model
from agcp_mj.perception.training import train
from agcp_mj.rl.config import ReproduceCfg, TrainCfg
from tests.perception.test_training_loop import tiny_data, train_cfg  # noqa: F401 (a fixture)
from tests.rl.tiny import TINY
from train import hppo, perception, reproduce

SHORT = EnvCfg(episode_slots=20)


def test_the_perception_recipe_trains_the_same_weights_as_the_command(tiny_data, tmp_path):  # noqa: F811
    cfg = train_cfg(tiny_data, tmp_path / "command", pretrain_steps=6, coop_steps=4)
    library = load_model(train(cfg)).state_dict()
    recipe = perception.main(dataclasses.replace(cfg, out=tmp_path / "recipe")).state_dict()
    assert all(torch.equal(library[k], recipe[k]) for k in library)
    assert (tmp_path / "recipe" / "model.pt").exists()


def test_the_hppo_recipe_trains_and_scores_the_learner_beside_the_rules(tmp_path, capsys):
    run = TrainCfg(algo="hppo-at", iterations=1, out=tmp_path, env=SHORT, hppo=TINY, progress=False)
    results = hppo.main(hppo.RecipeCfg(train=run, test_envs=2))
    assert set(results) == {"hppo-at", "no-coop", "full-coop", "all-random"}
    assert results["full-coop"]["ap"] > results["no-coop"]["ap"]  # cooperation sees more
    assert (tmp_path / "last.pt").exists() and "iteration 0:" in capsys.readouterr().out


@pytest.mark.slow  # the default suite stays under 5 minutes on the 2-core CPU
def test_the_table_recipe_reports_every_row_with_an_interval(tmp_path, capsys):
    run = ReproduceCfg(traces=asset_path("traces/attention"), out=tmp_path, learners=("hppo",), iterations=1,
                       eval_seeds=2, envs=2, env=SHORT, hppo=TINY, progress=False)  # fmt: skip
    table = reproduce.main(reproduce.TableCfg(mask_ratio=0.98, run=run))
    assert "hppo" in table and "no-coop" in table
    mean, half = table["no-coop"]["latency_s"]
    assert mean > 0 and half >= 0
    assert "Table III at mask ratio 0.98" in capsys.readouterr().out
