"""Rewrites perception checkpoints of the first format (configs pickled as classes) in the current one
(plain data, loadable with ``weights_only=True``), in place. The weights are copied unchanged.

    python tools/upgrade_checkpoints.py assets/models/*.pt
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from agcp_mj.perception.runtime import read_checkpoint, save_checkpoint


def upgrade(path: Path) -> None:
    ckpt = read_checkpoint(path)
    state = {k: v for k, v in ckpt.items() if k not in ("kind", "version")}
    save_checkpoint(path, **state)
    again = read_checkpoint(path)
    for name, tensor in ckpt["model"].items():
        if not torch.equal(tensor, again["model"][name]) or tensor.dtype != again["model"][name].dtype:
            raise SystemExit(f"{path}: weight {name} changed on rewriting")
    print(f"{path}: written in the current format")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit("usage: python tools/upgrade_checkpoints.py CHECKPOINT.pt ...")
    for arg in sys.argv[1:]:
        upgrade(Path(arg))
