"""Recording a live episode to a rerun ``.rrd`` file (``agcp view``): the scene, every agent and point cloud,
ground truth and the ego's fused detections, each partner's confidence map and transmission mask, the chosen
links, the metrics of every slot and a text log of the decisions, with a default blueprint.

Entities (world frame, Z up, metres; timelines ``slot`` (sequence) and ``sim_time`` (duration)):

- ``/world/scene`` (static): the scene's fixed boxes (road, buildings, poles);
- ``/world/vehicles``: every vehicle's box (ego green, CAVs blue, background grey, parked brown); ``/world/uavs``;
  ``/world/rsus``;
- ``/world/signals``: a light over every signalled stop line, green, yellow or red;
- ``/world/points/<agent>``: each agent's LiDAR returns (every ``decimate``-th), coloured by agent type;
- ``/world/gt``: the cooperative ground truth (white); ``/world/detections``: the ego's fused detections at
  score >= ``score_min``, true positives (IoU >= 0.5 with a GT box) green, false positives red;
- ``/world/links``: a line from each fused partner to the ego, UAV-CAV orange, CAV-CAV blue, RSU-CAV red
  (the paper's Fig. 1), labelled with rate and payload;
- ``/bev/<agent>/confidence`` and ``/bev/<agent>/mask`` (each partner's confidence map and the cells it
  sends at the env's tau), ``/bev/fused`` (the fused confidence of the chosen set; not with box merging),
  as images (rows = y);
- ``/metrics/...``: AP, Tchebycheff distance, k, partners fused and the latency components (ms);
- ``/log``: one line per low-level decision.
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from pathlib import Path

import mujoco
import numpy as np
import torch

from agcp_mj.agents import AGENT_TYPES
from agcp_mj.perception.ap import match_frame
from agcp_mj.perception.model import model_heights_to_world
from agcp_mj.perception.subsets import SubsetFuser, make_fuser
from agcp_mj.scene.junctions import GREEN, RED, YELLOW
from agcp_mj.scene.world import quat_to_mat
from agcp_mj.viz.config import ViewCfg

TYPE_COLORS = {t.name: t.colour for t in AGENT_TYPES}
"""Agent-type colours of point clouds and links (the paper's Fig. 1: UAV orange, CAV blue, RSU red)."""
SIGNAL_COLORS = {GREEN: (40, 200, 60), YELLOW: (240, 200, 0), RED: (220, 30, 30)}
SIGNAL_HEIGHT_M = 5.0
"""Height of the drawn signal lights above their stop lines."""
ROLE_COLORS = {"ego": (40, 200, 80), "cav": (40, 110, 255), "background": (150, 150, 150), "parked": (140, 100, 60)}


def _quat_xyzw_of_yaw(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def _level_to_world(boxes: np.ndarray, ego_pose: np.ndarray, heights: str) -> np.ndarray:
    """Boxes [K, 7] in the ego's level frame (x, y, z, l, w, h, yaw) to the world frame; ``ego_pose`` [7];
    ``heights``: the model's ``PerceptionCfg.heights`` (``ground``: z is already the height above z = 0)."""
    rot = quat_to_mat(ego_pose[None, 3:])[0]
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = boxes[:, 0], boxes[:, 1]
    out = boxes.copy()
    out[:, 0] = c * x - s * y + ego_pose[0]
    out[:, 1] = s * x + c * y + ego_pose[1]
    out[:, 2] = model_heights_to_world(boxes[:, 2], ego_pose[2], heights)
    out[:, 6] = boxes[:, 6] + yaw
    return out


def _boxes(rr, boxes: np.ndarray, colors, labels=None):
    return rr.Boxes3D(centers=boxes[:, :3], half_sizes=boxes[:, 3:6] / 2, quaternions=_quat_xyzw_of_yaw(boxes[:, 6]),
                      colors=colors, labels=labels)  # fmt: skip


def signal_lights(world) -> tuple[np.ndarray, np.ndarray]:
    """Positions [N, 3] (``SIGNAL_HEIGHT_M`` over the end of every signalled lane) and states [N] (``GREEN``,
    ``YELLOW``, ``RED``) of a world's signals now."""
    lanes = np.flatnonzero(world.topology.signal_junction >= 0)
    net = world.network
    xy = net.points[lanes, net.count[lanes] - 1]
    pos = np.concatenate([xy, np.full((len(lanes), 1), SIGNAL_HEIGHT_M)], axis=1)
    return pos, world.controller.stop_lines.lane_state(world.data.time, lanes)


def _image(a: torch.Tensor) -> np.ndarray:
    """A [H, W] map in [0, 1] as an 8-bit greyscale image, rows = y (the grid's [y, x] layout, y up)."""
    return (np.clip(a.float().numpy(), 0, 1) * 255).astype(np.uint8)[::-1].copy()


def blueprint(partners: list[str], live: bool = True):
    """The default layout: the 3D scene; tabs of the partners' confidence maps, their masks and the fused
    confidence; the metrics; the decision log."""
    import rerun.blueprint as rrb

    def grid(kind: str):
        views = [rrb.Spatial2DView(origin=f"/bev/{n}/{kind}", name=n) for n in partners]
        return rrb.Grid(*views, name=kind)

    side = [rrb.TimeSeriesView(origin="/metrics", name="metrics"), rrb.TextLogView(origin="/log", name="decisions")]
    if live:
        side.insert(0, rrb.Tabs(grid("confidence"), grid("mask"), rrb.Spatial2DView(origin="/bev/fused", name="fused")))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="scene"),
            rrb.Vertical(*side, row_shares=[2, 2, 1][-len(side) :]),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed"),
    )


class EpisodeRecorder:
    """Logs the slots of env 0 of a live ``DecisionCore`` (its source with ``keep_views``) to ``rec``."""

    def __init__(self, rec, core, cfg: ViewCfg, names: list[str], types: list[str], world=None):
        import rerun as rr

        self.rr, self.rec, self.core, self.cfg = rr, rec, core, cfg
        self.source = core.source
        self.names, self.types = names, types
        self.live = hasattr(self.source, "worlds")
        self.world = self.source.worlds[0] if self.live else world
        self.slot = 0
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if self.world is not None:
            self._log_scene()

    def _log_scene(self) -> None:
        m, d = self.world.model, self.world.data
        centers, halves, quats = [], [], []
        vehicles = set(self.world.vehicle_body.tolist())  # parked vehicles are welded too: drawn as vehicles
        for g in range(m.ngeom):
            body = m.geom_bodyid[g]
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX or m.body_weldid[body] != 0:
                continue
            if m.body_rootid[body] in vehicles:
                continue
            centers.append(d.geom_xpos[g].copy())
            halves.append(m.geom_size[g].copy())
            q = np.zeros(4)
            mujoco.mju_mat2Quat(q, d.geom_xmat[g])
            quats.append(q[[1, 2, 3, 0]])
        if centers:
            self.rec.log("/world/scene", self.rr.Boxes3D(centers=centers, half_sizes=halves, quaternions=quats,
                                                         colors=(110, 110, 120)), static=True)  # fmt: skip

    def __call__(self, entry: dict) -> None:
        """``DecisionCore.on_slot``: logs the current slot of env 0."""
        if not bool(entry["active"][0]):
            return
        rr, rec = self.rr, self.rec
        rec.set_time("slot", sequence=self.slot)
        pos, yaw_roll, _ = self.source.kinematics()
        pos, yaw = pos[0].double().numpy(), yaw_roll[0, :, 0].double().numpy()
        if self.live:
            live = self.source.slots[0]
            raw = live.view["raw"]
            rec.set_time("sim_time", duration=float(raw["time_s"]))
            roles = [v.role for v in self.world.plan.vehicles]
            boxes = _boxes(rr, raw["boxes"], [ROLE_COLORS[r] for r in roles], list(self.world.vehicle_names))
            rec.log("/world/vehicles", boxes)
            self._log_signals()
            self._log_points(raw)
            self._log_perception(entry, live, raw)
        else:
            rec.set_time("sim_time", duration=self.slot * self.core.cfg.compute.slot_s)
            sel = [i for i, t in enumerate(self.types) if t == "cav"]
            # a CAV box under its antenna (the LiDAR site on the roof)
            b = np.array([[pos[i, 0], pos[i, 1], pos[i, 2] - 1.0, 4.6, 1.9, 1.5, yaw[i]] for i in sel])
            colors = [ROLE_COLORS["ego" if i == 0 else "cav"] for i in sel]
            rec.log("/world/vehicles", _boxes(rr, b, colors, [self.names[i] for i in sel]))
        for kind, size in (("uav", (0.8, 0.8, 0.25)), ("rsu", (0.6, 0.6, 0.6))):
            sel = [i for i, t in enumerate(self.types) if t == kind]
            if sel:
                b = np.array([[*pos[i], *size, yaw[i]] for i in sel])
                rec.log(f"/world/{kind}s", _boxes(rr, b, TYPE_COLORS[kind], [self.names[i] for i in sel]))
        self._log_links(entry, pos)
        self._log_metrics(entry)
        self.slot += 1

    def _log_signals(self) -> None:
        pos, state = signal_lights(self.world)
        if len(pos):
            colors = [SIGNAL_COLORS[int(x)] for x in state]
            self.rec.log("/world/signals", self.rr.Points3D(pos, colors=colors, radii=0.8))

    def _log_points(self, raw) -> None:
        poses = raw["poses"]
        for i, name in enumerate(self.names):
            p = raw["points"][i][:: self.cfg.decimate].astype(np.float64) / 100.0  # sensor frame, cm -> m
            w = p @ quat_to_mat(poses[i][None, 3:])[0].T + poses[i][:3]
            self.rec.log(f"/world/points/{name}", self.rr.Points3D(w, colors=TYPE_COLORS[self.types[i]], radii=0.05))

    def _log_perception(self, entry: dict, live, raw) -> None:
        rr, rec, model = self.rr, self.rec, self.source.model
        msgs = live.messages[self.source.tau]
        fused = entry["fused"][0].to(msgs.sent.device)
        with torch.no_grad():
            fuser = live.fusers.get(self.source.tau) or make_fuser(model, msgs)
            head = fuser.heads(fused[None]).float().cpu() if isinstance(fuser, SubsetFuser) else None
            det = model.decode(head)[0] if head is not None else fuser.detections(fused[None])[0]
        keep = det.scores >= self.cfg.score_min
        boxes, scores = det.boxes[keep], det.scores[keep]
        gt = live.gt[0].cpu()  # at the scans' time
        tp = match_frame(boxes, scores, gt, 0.5)
        ego, heights = raw["poses"][0], model.cfg.heights
        rec.log("/world/gt", _boxes(rr, _level_to_world(gt.double().numpy(), ego, heights), (255, 255, 255)))
        colors = [(60, 220, 60) if t else (230, 30, 30) for t in tp.tolist()]
        rec.log("/world/detections", _boxes(rr, _level_to_world(boxes.double().numpy(), ego, heights), colors,
                                            [f"{s:.2f}" for s in scores.tolist()]))  # fmt: skip
        rec.log("/metrics/detections/true_positives", rr.Scalars(float(tp.sum())))
        rec.log("/metrics/detections/false_positives", rr.Scalars(float((~tp).sum())))
        conf = live.view["confidence"]
        sent = msgs.sent.cpu()
        for c, name in enumerate(self.names[1:]):
            rec.log(f"/bev/{name}/confidence", rr.Image(_image(conf[c + 1]), color_model="L"))
            rec.log(f"/bev/{name}/mask", rr.Image(_image(sent[c].float()), color_model="L"))
        if head is not None:  # box merging makes no fused map
            rec.log("/bev/fused", rr.Image(_image(torch.sigmoid(head[0, 0])), color_model="L"))

    def _log_links(self, entry: dict, pos: np.ndarray) -> None:
        rr = self.rr
        fused = entry["fused"][0].cpu()
        bits = entry["payload_bits"][0].cpu()
        rate = entry["rate_bps"][0].cpu()
        strips, colors, labels = [], [], []
        for c, name in enumerate(self.names[1:]):
            if fused[c]:
                strips.append(np.stack([pos[c + 1], pos[0]]))
                colors.append(TYPE_COLORS[self.types[c + 1]])
                labels.append(f"{name}: {rate[c] / 1e6:.1f} Mbit/s, {bits[c] / 1e6:.3f} Mbit")
        self.rec.log("/world/links", rr.LineStrips3D(strips, colors=colors, labels=labels, radii=0.15))

    def _log_metrics(self, entry: dict) -> None:
        rr, rec = self.rr, self.rec
        scalars = {
            "ap": entry["ap"][0],
            "tchebycheff": entry["tchebycheff"][0],
            "k": entry["k"][0],
            "partners": entry["partners"][0],
            "latency_ms/total": 1e3 * entry["latency_s"][0],
            "latency_ms/data_ready": 1e3 * entry["data_ready_s"][0],
            "latency_ms/switch": 1e3 * entry["switch_s"][0],
            "latency_ms/postproc": 1e3 * entry["postproc_s"][0],
            "latency_ms/comm": 1e3 * entry["comm_s"][0],
        }
        for name, v in scalars.items():
            rec.log(f"/metrics/{name}", rr.Scalars(float(v)))

    def decision(self, k: int, selection: torch.Tensor, available: torch.Tensor) -> None:
        """Logs one low-level decision (before its slots)."""
        names = self.names[1:]
        chosen = [n for n, s in zip(names, selection.tolist(), strict=True) if s]
        picked = zip(names, selection.tolist(), available.tolist(), strict=True)
        unavailable = [n for n, s, ok in picked if s and not ok]
        text = f"slot {self.slot}: k = {k}, partners {', '.join(chosen) or 'none'}"
        if unavailable:
            text += f" (unavailable, dropped: {', '.join(unavailable)})"
        self.rec.set_time("slot", sequence=self.slot)
        sim = float(self.world.time_s) if self.live else self.slot * self.core.cfg.compute.slot_s
        self.rec.set_time("sim_time", duration=sim)
        self.rec.log("/log", self.rr.TextLog(text, level="INFO"))


def _trace_names(types: list[str]) -> list[str]:
    """Agent names of a trace (it stores types only): ego, then cav_1.., uav_0.., rsu_0.. as the scene names
    them."""
    count = {"cav": 1, "uav": 0, "rsu": 0}
    names = ["ego"]
    for t in types[1:]:
        names.append(f"{t}_{count[t]}")
        count[t] += 1
    return names


def record_episode(cfg: ViewCfg, slot_log: list | None = None) -> Path:
    """Records one episode of ``cfg.slots`` slots, live or replayed from ``cfg.traces``, to ``cfg.out``;
    returns the path. With ``slot_log`` (a list), the env's per-slot details are appended to it
    (``DecisionCore.slot_log``)."""
    import rerun as rr

    from agcp_mj.agents import AGENT_NAMES
    from agcp_mj.env.policies import FixedRulePolicy
    from agcp_mj.env.vec_env import AgcpVecEnv

    env_cfg = dataclasses.replace(cfg.env, episode_slots=cfg.slots)
    scene_world = None
    if cfg.traces is not None:
        from agcp_mj.env.trace import load_trace_set
        from agcp_mj.scene import World

        env = AgcpVecEnv.from_traces(load_trace_set(cfg.traces), env_cfg, num_envs=1, seed=cfg.seed)
        types = [AGENT_NAMES[int(t)] for t in env.source.traces.agent_types]
        names = _trace_names(types)
        scene_world = World.build(cfg.world)
    else:
        from agcp_mj.env.live import LiveSource
        from agcp_mj.perception.runtime import load_detector

        detector = load_detector(cfg.model, cfg.device)
        model, taus = detector.model, detector.points.select((env_cfg.mask_ratio,))
        source = LiveSource(env_cfg, model, taus, seed=cfg.seed, world=cfg.world, lidar=cfg.lidar, chunk=1,
                            keep_views=True)  # fmt: skip
        env = AgcpVecEnv(env_cfg, source)
        names, types = source.agent_names, [a.type for a in source.lidars[0].agents]
    if cfg.checkpoint is not None:
        from agcp_mj.rl.evaluate import learned_policy

        _, act = learned_policy(cfg.checkpoint, env)
    else:
        rule = FixedRulePolicy(cfg.policy, env_cfg, env.num_candidates, seed=cfg.seed)

        def act(obs):
            return rule({"available": obs["available"] > 0.5})

    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream("agcp-mj", recording_id=str(uuid.UUID(int=cfg.seed)), send_properties=False)
    partial = cfg.out.with_name(cfg.out.name + ".tmp")  # renamed to cfg.out once the episode is complete
    sinks = [rr.FileSink(str(partial))] + ([rr.GrpcSink(cfg.connect)] if cfg.connect else [])
    rec.set_sinks(*sinks, default_blueprint=blueprint(names[1:], live=cfg.traces is None))
    rec.set_log_time_enabled(False)
    recorder = EpisodeRecorder(rec, env.core, cfg, names, types, scene_world)
    env.core.on_slot = recorder
    env.core.slot_log = slot_log
    for _ in range(cfg.slots):  # at most one decision per slot
        obs = env.get_observations()
        k, x = act(obs)
        turn = bool(obs["high_turn"][0, 0] > 0.5)
        recorder.decision(int(env_cfg.intervals[int(k[0])]) if turn else int(env.core.k[0]), x[0].cpu(),
                          obs["available"][0].cpu() > 0.5)  # fmt: skip
        _, _, done, _ = env.step(torch.cat([k[:, None].float(), x.float()], 1))
        if bool(done[0]):
            break
    rec.flush()
    rec.disconnect()
    os.replace(partial, cfg.out)
    return cfg.out
