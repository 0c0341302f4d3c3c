"""Latency that costs AP: the ego's fused detections are delivered L_total after the slot's scans, and by then
the vehicles have moved.

The detections are made from scans of time t; the ego uses them at t + L_total. It knows its own motion, so
it compensates it (equivalently: the detections keep their place in the world); the other vehicles it does
not, so the detections are scored against the boxes of the same vehicles (those of the slot's cooperative
ground truth at t) where they are at t + L_total. Live mode computes each subset's AP at the delays of a
fixed grid (``EnvCfg.delays_s``; the world is stepped ahead and put back, ``World.future_boxes``), traces
record the same grid, and both interpolate between its points with ``delivered_ap``, so they agree bit for
bit. Off (``EnvCfg.delivery_delay = False``), the AP is the grid's first column, delay 0: the paper's model,
in which messages are fused as if they arrived instantly.
"""

from __future__ import annotations

import torch

from agcp_mj.perception.samples import Frame, boxes_in_level_frame


def delivered_ap(ap_at_delays: torch.Tensor, delays_s: torch.Tensor, latency_s: torch.Tensor) -> torch.Tensor:
    """AP [E] of detections delivered ``latency_s`` [E] after the scans, from their AP ``ap_at_delays``
    [E, D] at the grid's delays ``delays_s`` [D] (ascending, the first 0): linear between the grid's points,
    the last point's beyond it (so L_max should not exceed the grid's last delay)."""
    d = delays_s.to(ap_at_delays)
    if len(d) == 1:
        return ap_at_delays[:, 0]
    lat = latency_s.to(ap_at_delays).clamp(min=0.0, max=float(d[-1]))
    hi = torch.searchsorted(d, lat.contiguous(), right=True).clamp(min=1, max=len(d) - 1)
    lo = hi - 1
    w = ((lat - d[lo]) / (d[hi] - d[lo])).clamp(0.0, 1.0)
    a_lo = torch.gather(ap_at_delays, 1, lo[:, None])[:, 0]
    a_hi = torch.gather(ap_at_delays, 1, hi[:, None])[:, 0]
    return a_lo + w * (a_hi - a_lo)


def delayed_targets(frame: Frame, future_boxes: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    """The cooperative ground truth of the ego (agent 0) [D, G, 7] at each delay: the vehicles ``keep`` [V]
    (the slot's ground truth at delay 0) with their world boxes ``future_boxes`` [D, V, 7] at the delays,
    in the ego's level frame of the scan's time (its own motion compensated)."""
    return torch.stack([boxes_in_level_frame(b.to(frame.boxes), frame.poses[0])[keep] for b in future_boxes])
