"""Single-agent pretraining of the RSU and UAV views only, with heights from the sensor or from the ground
(``PerceptionCfg.heights``), then their single-agent AP on held-out frames: the experiment behind the
"heights" paragraph of docs/perception.md.

    agcp perception record --out outputs/exp14/dataset_train --episodes 8 --seed 0 --workers 2
    agcp perception record --out outputs/full/dataset_test --episodes 4 --seed 100000 --workers 2
    python tools/exp_heights.py --heights sensor --out docs/experiments/bench/perception_heights_sensor.json
    python tools/exp_heights.py --heights ground --out docs/experiments/bench/perception_heights_ground.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch
from tqdm import tqdm

from agcp_mj.perception.config import HEIGHTS, BevGridCfg, PerceptionCfg
from agcp_mj.perception.evaluate import single_agent_ap
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.samples import Frame, episode_paths, load_frames
from agcp_mj.perception.training import pretrain_loss


def only_types(frames: list[Frame], types: tuple[str, ...]) -> list[Frame]:
    """The frames cut to the agents of ``types``."""
    out = []
    for f in frames:
        idx = [s for s, t in enumerate(f.types) if t in types]
        out.append(Frame([f.points[s] for s in idx], [f.types[s] for s in idx], f.poses[idx], f.boxes,
                         f.hits[idx], f.own_vehicle[idx]))  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--heights", choices=HEIGHTS, required=True)
    ap.add_argument("--train", type=Path, default=Path("outputs/exp14/dataset_train"))
    ap.add_argument("--test", type=Path, default=Path("outputs/full/dataset_test"))
    ap.add_argument("--test-episodes", type=int, default=2)
    ap.add_argument("--types", nargs="+", default=["uav", "rsu"])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--batch-frames", type=int, default=4)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    types = tuple(args.types)
    cfg = PerceptionCfg(
        grid=BevGridCfg(pillar_m=0.8), channels=32, widths=(32, 64), depth=2, up_channels=32, heights=args.heights
    )  # the shipped CPU config
    model = CoopDetector(cfg)
    train = only_types(load_frames(episode_paths(args.train), heights=args.heights), types)
    test = only_types(load_frames(episode_paths(args.test)[: args.test_episodes], heights=args.heights), types)
    test = test[::2]  # every other frame: 20 of two episodes' 40
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-2)
    gen = torch.Generator().manual_seed(args.seed)
    losses, t0 = [], time.monotonic()
    for step in tqdm(range(args.steps), desc=f"heights={args.heights}", unit="step"):
        for g in opt.param_groups:  # cosine decay to 1 % of the rate
            g["lr"] = args.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * step / args.steps)))
        batch = [train[i] for i in torch.randint(len(train), (args.batch_frames,), generator=gen).tolist()]
        loss = pretrain_loss(model, batch, 1)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        losses.append(float(loss.detach()))
    train_s = time.monotonic() - t0
    model.eval()
    with torch.no_grad():
        result = single_agent_ap(model, test)
    record = {
        "args": {k: v if isinstance(v, (int, float, list)) else str(v) for k, v in vars(args).items()},
        "train_frames": len(train),
        "test_frames": len(test),
        "train_s": round(train_s, 1),
        "loss_first_50": sum(losses[:50]) / len(losses[:50]),
        "loss_last_50": sum(losses[-50:]) / len(losses[-50:]),
        "single_agent": result,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2))
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
