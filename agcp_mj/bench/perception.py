"""Perception benchmark: time to encode one agent's scan (per agent type), all agents of a frame, and to
fuse and decode at the ego with every partner, on one live frame of the world (``--world.preset``).

Without ``--model`` the detector is an untrained one of ``--arch`` (seeded): the convolutions, warps and
attention cost the same whatever the weights; only decoding's NMS sees fewer boxes than a trained model's.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict
from pathlib import Path

import torch

from agcp_mj.bench.config import PerceptionBenchCfg
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.output import machine, print_table, to_jsonable, write_json
from agcp_mj.perception.config import DatasetCfg
from agcp_mj.perception.dataset import generate_dataset
from agcp_mj.perception.evaluate import timing
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.runtime import device_name, load_model, resolve_device
from agcp_mj.perception.samples import load_frames
from agcp_mj.plain import to_plain


def run_perception_bench(cfg: PerceptionBenchCfg) -> dict:
    device = resolve_device(cfg.device)
    if cfg.model is not None:
        model = load_model(cfg.model, device)
    else:
        torch.manual_seed(cfg.seed)
        model = CoopDetector(cfg.arch).to(device).eval()
    with tempfile.TemporaryDirectory() as tmp:
        data = DatasetCfg(
            out=Path(tmp),
            episodes=1,
            slots_per_episode=cfg.slots,
            frame_every=cfg.slots,
            seed=cfg.seed,
            world=cfg.world,
            lidar=LidarCfg(device=cfg.lidar_device),
            grid=model.cfg.grid,
            progress=False,
        )
        frame = load_frames(generate_dataset(data), device, model.cfg.heights)[0]
    with torch.no_grad():
        times = timing(model, frame, cfg.repeats, device)
    name = device_name(device) if device.type == "cuda" else machine()["cpu"]
    rows = [
        {"what": k.removesuffix("_ms").replace("_", " "), "ms": f"{v:.2f}"}
        for k, v in times.items()
        if k.endswith("_ms")
    ]
    g = model.cfg.grid
    print(f"perception timing on {name} ({device}), grid {g.nx} x {g.ny}, D = {model.cfg.features}")
    print_table(rows, ["what", "ms"])
    result = {
        "machine": machine() | {"device": name, "torch": torch.__version__},
        "config": to_plain(cfg, portable=True),
        "model_cfg": to_jsonable(asdict(model.cfg)),
        "points_per_agent": {t: len(p) for t, p in zip(frame.types, frame.points, strict=True)},
        "timing_ms": times,
    }
    write_json(cfg.out, result)
    return result
