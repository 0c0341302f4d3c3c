"""The ``agcp`` command: ``--world.preset`` sets the defaults of every ``--world.*`` option of a command."""

import pytest

from agcp_mj.cli import COMMANDS, main, preset_in, with_world
from agcp_mj.presets import world_preset
from agcp_mj.rl.train import TrainCfg


def help_of(capsys, *args: str) -> str:
    with pytest.raises(SystemExit) as info:
        main([*args, "--help"])
    assert info.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("command", [("demo",), ("view",), ("gen-traces",), ("gen-dataset",), ("bench", "physics")])
def test_a_preset_becomes_the_default_world_of_a_command(capsys, command):
    assert "expressway.xml" in help_of(capsys, *command)
    out = help_of(capsys, *command, "--world.preset", "urban")
    assert "urban.xml" in out and "ew1_1_e0" in out  # the urban scene and its ego lane are the defaults


def test_other_commands_keep_their_defaults_under_a_preset(capsys):
    assert "--presets" in help_of(capsys, "scene-stats", "--world.preset=urban")
    assert set(COMMANDS) >= {"demo", "view", "validate", "scene-stats", "bench", "gen-traces", "train"}


def test_unknown_preset_is_one_line_with_exit_status_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["demo", "--world.preset", "mars"])
    assert info.value.code == 2
    assert "unknown preset 'mars'; known: expressway, expressway-dense, urban" in capsys.readouterr().err


def test_preset_reaches_nested_worlds():
    assert preset_in(["demo", "--world.preset", "urban"]) == "urban"
    assert preset_in(["demo", "--world.preset=expressway-dense", "--slots", "3"]) == "expressway-dense"
    assert preset_in(["demo", "--slots", "3"]) is None
    urban = world_preset("urban")
    cfg = with_world(TrainCfg(), urban)
    assert cfg.live.world == urban and cfg.env == TrainCfg().env
