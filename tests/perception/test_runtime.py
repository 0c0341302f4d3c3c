"""Perception checkpoints: plain data, safe to load, refused by name when they are not what they claim."""

from __future__ import annotations

import dataclasses
import sys
import types

import pytest
import torch

from agcp_mj.paths import asset_path
from agcp_mj.perception.config import BevGridCfg, PerceptionCfg
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.runtime import (
    CheckpointError,
    load_detector,
    read_checkpoint,
    save_checkpoint,
    weights_sha256,
)

SMALL = PerceptionCfg(grid=BevGridCfg(x_range_m=(-12.8, 12.8), y_range_m=(-6.4, 6.4)), channels=8,
                      widths=(8, 8), depth=1, up_channels=8, features=8, heads=2)  # fmt: skip


@pytest.mark.parametrize(
    "name", ["attention", "max", "full_attention", "full_max", "mixed_axis_attention", "mixed_axis_max"]
)
def test_every_shipped_checkpoint_loads_as_plain_data_with_its_operating_points(name):
    path = asset_path("models", f"perception_{name}.pt")
    raw = torch.load(path, weights_only=True)  # no class is unpickled
    assert raw["kind"] == "agcp-perception" and isinstance(raw["model_cfg"], dict)
    detector = load_detector(path)
    assert {0.78, 0.98} <= set(detector.points.mask_ratios) and detector.points.tau(0.98) > detector.points.tau(0.78)
    assert detector.cfg.fusion == name.rsplit("_", 1)[-1]


def _stand_in(module: str, name: str, **fields: object) -> object:
    """An instance of a class called ``module.name`` holding ``fields`` (registered while it is pickled)."""
    cls = type(name, (), {"__module__": module})
    obj = cls()
    vars(obj).update(fields)
    return obj


def test_a_first_format_checkpoint_is_read_without_importing_its_classes(tmp_path, monkeypatch):
    # the first format pickled configs as classes, one of a module that no longer exists, and a model
    # config of before the ``heights`` field (its instance dict lacks it)
    grid = _stand_in("agcp_mj.config", "BevGridCfg", **dataclasses.asdict(SMALL.grid))
    legacy = {k: v for k, v in vars(SMALL).items() if k not in ("grid", "heights")}
    cfg = _stand_in("agcp_mj.perception.model", "PerceptionCfg", grid=grid, **legacy)
    old = types.ModuleType("agcp_mj.config")
    old.BevGridCfg = type(grid)
    monkeypatch.setitem(sys.modules, "agcp_mj.config", old)
    monkeypatch.setattr(sys.modules["agcp_mj.perception.model"], "PerceptionCfg", type(cfg), raising=False)
    model = CoopDetector(SMALL)
    torch.save({"version": 1, "model": model.state_dict(), "model_cfg": cfg}, tmp_path / "old.pt")
    monkeypatch.undo()
    ckpt = read_checkpoint(tmp_path / "old.pt")
    assert ckpt["model_cfg"] == dataclasses.replace(SMALL, heights="sensor")  # the rule of that format
    detector = load_detector(tmp_path / "old.pt")
    assert torch.equal(next(detector.model.parameters()), next(model.parameters()))


class _Payload:
    def __reduce__(self):
        return (print, ("a checkpoint ran code",))


def test_a_checkpoint_that_would_run_code_is_refused_and_runs_nothing(tmp_path, capsys):
    torch.save({"version": 2, "model": {}, "model_cfg": _Payload()}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match=r"evil\.pt: holds more than plain data"):
        read_checkpoint(tmp_path / "evil.pt")
    assert "ran code" not in capsys.readouterr().out


def test_unreadable_and_foreign_files_are_refused_by_name(tmp_path):
    (tmp_path / "noise.pt").write_bytes(b"\x00\x01not a checkpoint" * 10)
    with pytest.raises(CheckpointError, match=r"noise\.pt: not a"):
        read_checkpoint(tmp_path / "noise.pt")
    with pytest.raises(CheckpointError, match=r"missing\.pt: no such checkpoint"):
        read_checkpoint(tmp_path / "missing.pt")
    save_checkpoint(tmp_path / "policy.pt", low={}, high={})
    with pytest.raises(CheckpointError, match=r"policy\.pt: not a perception checkpoint"):
        read_checkpoint(tmp_path / "policy.pt")


def test_the_weights_fingerprint_ignores_the_files_other_contents(tmp_path):
    model = CoopDetector(SMALL)
    save_checkpoint(tmp_path / "a.pt", model=model.state_dict(), model_cfg=SMALL)
    save_checkpoint(tmp_path / "b.pt", model=model.state_dict(), model_cfg=SMALL, metrics={"steps": 3})
    assert weights_sha256(tmp_path / "a.pt") == weights_sha256(tmp_path / "b.pt")
    with torch.no_grad():
        next(model.parameters()).add_(1e-3)
    save_checkpoint(tmp_path / "c.pt", model=model.state_dict(), model_cfg=SMALL)
    assert weights_sha256(tmp_path / "c.pt") != weights_sha256(tmp_path / "a.pt")


def test_the_fingerprint_of_shipped_checkpoints_is_what_their_traces_recorded(tmp_path):
    """A config field added later (the yaw encoding) leaves older checkpoints' fingerprints as they were,
    and counts where it is set otherwise."""
    import numpy as np

    recorded = np.load(asset_path("traces", "attention_test", "episode_100000.npz"))["model_sha256"]
    assert weights_sha256(asset_path("models", "perception_attention.pt")) == str(recorded)  # before the field
    model = CoopDetector(SMALL)
    save_checkpoint(tmp_path / "a.pt", model=model.state_dict(), model_cfg=SMALL)
    axis = dataclasses.replace(SMALL, yaw="axis")
    save_checkpoint(tmp_path / "b.pt", model=model.state_dict(), model_cfg=axis)
    assert weights_sha256(tmp_path / "a.pt") != weights_sha256(tmp_path / "b.pt")
