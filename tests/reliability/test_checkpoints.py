"""Checkpoints lose nothing: atomic writes, a backup that a broken file falls back to, refusals by name."""

import pytest
import torch

from agcp_mj.checkpoints import CheckpointError, backup_path, read_checkpoint, save_checkpoint
from agcp_mj.paths import asset_path
from agcp_mj.rl.checkpoint import read_policy


def _save(path, step: int) -> None:
    save_checkpoint(path, "test", 1, backup=True, weights=torch.full((3,), float(step)), step=step)


@pytest.mark.parametrize("damage", ["empty", "truncated", "noise"])
def test_a_broken_last_checkpoint_falls_back_to_its_backup_naming_both(tmp_path, capsys, damage):
    last = tmp_path / "last.pt"
    _save(last, 1)
    _save(last, 2)  # 1 is now the backup
    data = last.read_bytes()
    last.write_bytes({"empty": b"", "truncated": data[: len(data) // 2], "noise": b"\x00\xff" * 64}[damage])
    ckpt = read_checkpoint(last, "test", (1,))
    assert ckpt["step"] == 1 and torch.equal(ckpt["weights"], torch.ones(3))
    err = capsys.readouterr().err
    assert str(last) in err and str(backup_path(last)) in err


def test_a_failed_write_keeps_the_previous_checkpoint(tmp_path):
    last = tmp_path / "last.pt"
    _save(last, 1)
    blocked = tmp_path / "file_not_folder"
    blocked.write_text("")
    with pytest.raises(CheckpointError, match="could not be written"):
        save_checkpoint(blocked / "last.pt", "test", 1, step=2)
    assert read_checkpoint(last, "test", (1,))["step"] == 1 and not list(tmp_path.glob("*.tmp"))


def test_a_checkpoint_of_another_kind_or_version_is_refused_by_name(tmp_path):
    _save(tmp_path / "a.pt", 1)
    with pytest.raises(CheckpointError, match=r"a\.pt: a 'test' checkpoint, not a 'agcp-policy' one"):
        read_policy(tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match=r"a\.pt: test checkpoint version 1, this agcp-mj reads 2"):
        read_checkpoint(tmp_path / "a.pt", "test", (2,))
    with pytest.raises(CheckpointError, match="not a 'agcp-policy' one"):
        read_policy(asset_path("models", "perception_attention.pt"))  # a detector given to rl eval
