"""What a user gets wrong is one line naming it, exit status 2, before any work; broken files are refused by
name; nothing is lost to an output that cannot be written."""

import shutil

import pytest

from agcp_mj.cli import main
from agcp_mj.env.trace import TraceError, load_trace
from agcp_mj.paths import asset_path
from agcp_mj.perception.dataset import load_episode


def one_line_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err
    return err


def test_a_missing_folder_a_foreign_checkpoint_and_an_unwritable_output_are_one_line_each(capsys, tmp_path):
    assert str(tmp_path / "none") in one_line_error(capsys, ["rl", "eval", "--traces", str(tmp_path / "none")])
    detector = str(asset_path("models", "perception_attention.pt"))
    err = one_line_error(capsys, ["rl", "eval", "--checkpoint", detector, "--envs", "1"])
    assert detector in err and "not a 'agcp-policy' one" in err
    (tmp_path / "file").write_text("")
    err = one_line_error(capsys, ["rl", "eval", "--out", str(tmp_path / "file" / "eval.json")])
    assert "is a file, not a folder" in err  # refused before the evaluation runs


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(FileNotFoundError):
        main(["rl", "eval", "--traces", str(tmp_path / "none"), "--debug"])


def test_a_bad_value_is_refused_before_any_work(capsys):
    with pytest.raises(SystemExit) as info:
        main(["rl", "eval", "--envs", "0"])
    assert info.value.code == 2 and "EvalCfg.envs: must be >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["truncated", "deflate", "noise"])
def test_broken_trace_and_dataset_files_are_refused_by_name(tmp_path, damage):
    src = sorted(asset_path("traces", "attention_test").glob("episode_*.npz"))[0]
    path = tmp_path / "episode_000000.npz"
    shutil.copy(src, path)
    data = bytearray(path.read_bytes())
    if damage == "truncated":
        data = data[: len(data) // 2]
    elif damage == "deflate":  # flip bytes inside the first compressed member
        data[200:260] = bytes(b ^ 0xFF for b in data[200:260])
    else:
        data = bytearray(b"\x13\x37" * 512)
    path.write_bytes(bytes(data))
    with pytest.raises(TraceError, match=r"episode_000000\.npz: cannot be read as a trace"):
        load_trace(path)
    with pytest.raises(ValueError, match=r"episode_000000\.npz: cannot be read as a dataset episode"):
        load_episode(path)


def test_a_demo_shorter_than_its_lidar_period_completes(capsys):
    main(["demo", "--slots", "2", "--no-decisions", "--no-progress"])  # the LiDAR scans every 5 slots
    assert "2 slots" in capsys.readouterr().out
