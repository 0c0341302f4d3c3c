"""The ``agcp`` command: grouped by noun, every command's help, presets as defaults, one-line errors."""

import subprocess
import sys

import pytest

from agcp_mj.cli import COMMANDS, NOUNS, RENAMED, main, parse, preset_in, with_preset
from agcp_mj.presets import world_preset
from agcp_mj.rl.config import TrainCfg


def help_of(capsys, *args: str) -> str:
    with pytest.raises(SystemExit) as info:
        main([*args, "--help"])
    assert info.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_prints_its_help(capsys, name):
    out = help_of(capsys, *name.split(" "))
    assert f"usage: agcp {name}" in out and COMMANDS[name].summary in out


def test_the_overview_lists_every_noun_and_command(capsys):
    out = help_of(capsys)
    assert all(f"{noun}: " in out for noun in NOUNS) and all(f"  {name} " in out for name in COMMANDS)
    assert "rl train" in help_of(capsys, "rl") and "scene validate" not in help_of(capsys, "rl")


def test_help_imports_neither_torch_nor_warp_nor_mujoco():
    code = "import sys; from agcp_mj.cli import main\ntry: main(['rl', 'train', '--help'])\nexcept SystemExit: pass\n"
    code += "print(sorted(m for m in ('torch', 'warp', 'mujoco', 'rsl_rl') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().endswith("[]")


@pytest.mark.parametrize("command", [("demo",), ("view",), ("traces", "record"), ("perception", "record"),
                                     ("bench", "physics")])  # fmt: skip
def test_a_preset_becomes_the_default_world_of_a_command(capsys, command):
    assert "expressway.xml" in help_of(capsys, *command)
    out = help_of(capsys, *command, "--world.preset", "urban")
    assert "urban.xml" in out and "ew1_1_e0" in out  # the urban scene and its ego lane are the defaults


def test_other_commands_keep_their_defaults_under_a_preset(capsys):
    assert "--presets" in help_of(capsys, "scene", "stats", "--world.preset=urban")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["demo", "--world.preset", "mars"], "unknown preset 'mars'; known: expressway, expressway-dense, urban"),
        (["rl", "fly"], "agcp rl: unknown verb 'fly'; known: train, eval, export, reproduce"),
        (["gen-traces"], "'agcp gen-traces' is now 'agcp traces record'"),
        (["paint"], "unknown command 'paint'"),
    ],
)
def test_a_wrong_command_line_is_one_line_with_exit_status_2(capsys, argv, message):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_every_former_name_points_at_a_command():
    assert set(RENAMED.values()) <= set(COMMANDS)


def test_preset_reaches_nested_worlds():
    assert preset_in(["demo", "--world.preset", "urban"]) == "urban"
    assert preset_in(["demo", "--world.preset=expressway-dense", "--slots", "3"]) == "expressway-dense"
    assert preset_in(["demo", "--slots", "3"]) is None
    urban = world_preset("urban")
    cfg = with_preset(TrainCfg(), urban, "urban")
    assert cfg.live.world == urban
    # the preset's decision env: latency costs AP, noisy partner poses, L_max for the 0 % mask ratio
    assert cfg.env.delivery_delay and cfg.env.pose_error_m == 0.2 and cfg.env.l_max_s == 0.25
    assert cfg.env.intervals == TrainCfg().env.intervals
    assert with_preset(TrainCfg(), world_preset("expressway"), "expressway").env == TrainCfg().env


def test_a_preset_reaches_a_world_nested_in_the_command_line():
    cfg = parse("rl train", ["--world.preset", "urban", "--env.mask-ratio", "0.98"])
    assert cfg.live.world == world_preset("urban") and cfg.env.delivery_delay and cfg.env.mask_ratio == 0.98


def test_a_preset_sets_the_env_of_trace_commands_and_an_option_still_wins():
    cfg = parse("rl eval", ["--world.preset", "urban", "--env.l-max-s", "0.3"])
    assert cfg.env.delivery_delay and cfg.env.l_max_s == 0.3
    assert not parse("rl eval", []).env.delivery_delay


def test_a_preset_picks_its_detector_unless_one_is_given():
    from agcp_mj.paths import asset_path

    urban = parse("traces record", ["--world.preset", "urban"])
    assert urban.model == asset_path("models", "perception_mixed_axis_attention.pt") and urban.env.merge == "boxes"
    assert parse("traces record", ["--world.preset", "expressway"]).model.name == "perception_attention.pt"
    given = parse("traces record", ["--world.preset", "urban", "--model", "assets/models/perception_max.pt"])
    assert given.model.name == "perception_max.pt"


def test_extra_output_is_quiet_unless_verbose(capsys):
    import warp

    from agcp_mj.verbosity import is_verbose, quiet_unless_verbose, set_verbose

    try:
        for verbose in (False, True):
            set_verbose(verbose)
            with quiet_unless_verbose():
                print("Actor Model: MLP(...)")  # what rsl-rl prints as it builds a network
            assert ("Actor Model" in capsys.readouterr().out) is verbose
            assert (warp.config.log_level <= warp.LOG_INFO) is verbose and is_verbose() is verbose
    finally:
        set_verbose(False)
