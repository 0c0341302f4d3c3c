"""The cooperative detector's training recipe, whole, in one file.

    agcp perception record --out outputs/dataset --episodes 16 --workers 2
    python -m train.perception --data outputs/dataset --out outputs/perception_recipe

Two phases on one step counter, on frames recorded from live worlds (``agcp perception record``):

1. pretraining: every agent of a batch of frames detects, alone, the vehicles its own LiDAR hit;
2. cooperation: per frame a random CAV is the ego and a random subset of the other agents its partners;
   each partner masks its features with a threshold tau ~ U(0, tau_max) (Eq. 1), the ego fuses what it
   receives (Eq. 3) and the fused head is trained on what the ego and those partners hit together, plus
   an auxiliary single-agent loss that keeps the confidence maps behind the masks meaningful.

AdamW, a warm-up of 5 % of each phase then cosine decay to 1 %, gradients clipped. For the same settings and
seed this script's weights equal those of ``agcp perception train``, which adds checkpoints, resuming, time
limits and the metrics log on top of the same steps.
"""

from __future__ import annotations

import time

import torch
import tyro

from agcp_mj.perception.config import PerceptionTrainCfg
from agcp_mj.perception.model import CoopDetector
from agcp_mj.perception.runtime import resolve_device, save_checkpoint
from agcp_mj.perception.samples import episode_paths, load_frames
from agcp_mj.perception.training import coop_loss, learning_rate, pretrain_loss


def main(cfg: PerceptionTrainCfg) -> CoopDetector:
    device = resolve_device(cfg.device)

    # The data: every frame of every episode, each agent's points in its level frame.
    frames = load_frames(episode_paths(cfg.data), device, cfg.model.heights)

    # The model: one pillar encoder per agent type, a shared backbone and head, the fusion of Eq. 3.
    torch.manual_seed(cfg.seed)
    model = CoopDetector(cfg.model).to(device).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sampler = torch.Generator().manual_seed(cfg.seed)  # frames, egos, partners and thresholds
    use_amp = cfg.amp and device.type == "cuda"

    t0 = time.monotonic()
    for step in range(cfg.total_steps):
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(cfg, step)
        batch = [frames[i] for i in torch.randint(len(frames), (cfg.batch_frames,), generator=sampler).tolist()]
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_amp):
            if step < cfg.pretrain_steps:  # 1. every agent alone
                loss = pretrain_loss(model, batch, cfg.min_hits)
            else:  # 2. an ego, its partners, their masked messages, the fused head
                loss = coop_loss(model, batch, sampler, cfg.tau_max, cfg.aux_weight, cfg.min_hits)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        optimizer.step()
        if cfg.progress and (step + 1) % cfg.log_every == 0:
            phase = "pretrain" if step < cfg.pretrain_steps else "coop"
            print(f"step {step + 1}/{cfg.total_steps} ({phase}): loss {float(loss):.4f}, {time.monotonic() - t0:.0f} s")

    cfg.out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(cfg.out / "model.pt", model=model.state_dict(), model_cfg=cfg.model, train_cfg=cfg)
    return model.eval()


if __name__ == "__main__":
    main(tyro.cli(PerceptionTrainCfg))
