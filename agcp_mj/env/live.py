"""Live mode: a slot source that runs the whole pipeline every slot — physics, every agent's LiDAR, the
perception model (encode, confidence, messages), CAV-CAV visibility from the scene geometry — and fuses the
chosen subset for its AP. Also what traces are recorded from (``agcp_mj.env.record``).

One ``World`` per env; the ego is the world's ego CAV (agent 0), the candidates its other agents.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch

from agcp_mj.agents import type_code
from agcp_mj.comm import sample_episode_params
from agcp_mj.comm.visibility import cav_link_states
from agcp_mj.compute import count_flops, fusion_flops_table
from agcp_mj.env.config import EnvCfg
from agcp_mj.env.delivery import delayed_targets
from agcp_mj.env.slot import SlotInputs, link_geometry
from agcp_mj.env.trace import confidence_features
from agcp_mj.lidar import WorldLidar
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.perception.boxmerge import BoxMerger, detections_in_ego
from agcp_mj.perception.dataset import record_frame
from agcp_mj.perception.message import confidence_map
from agcp_mj.perception.model import AgentFeatures, CoopDetector
from agcp_mj.perception.novelty import novelty_features
from agcp_mj.perception.operating_points import operating_point
from agcp_mj.perception.pillars import crop
from agcp_mj.perception.samples import Frame, frame_from_record, relative_poses
from agcp_mj.perception.subsets import (
    PartnerMessages,
    SubsetFuser,
    all_subsets,
    ego_detections,
    make_fuser,
    many_subset_aps,
    partner_messages,
    subset_codes,
)
from agcp_mj.scene import World
from agcp_mj.scene.config import WorldCfg

STAGE_PREFIX = "live::"
"""Name prefix of a stage's ``torch.profiler.record_function`` range while ``StageTimer`` is enabled."""


class StageTimer:
    """Wall time per named stage of the live pipeline, summed since the last ``reset`` (off unless
    ``enabled``). With a CUDA ``device`` each stage synchronizes before and after, so GPU work is charged to
    the stage that launched it (which slows the pipeline slightly: use it to profile, not to benchmark).
    Enabled, each stage is also a ``record_function`` range named ``STAGE_PREFIX + stage``."""

    def __init__(self, device: torch.device, enabled: bool = False):
        self.device, self.enabled = device, enabled
        self.seconds: dict[str, float] = {}

    def reset(self) -> None:
        self.seconds = {}

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    @contextlib.contextmanager
    def __call__(self, stage: str):
        if not self.enabled:
            yield
            return
        self._sync()
        t0 = time.perf_counter()
        with torch.profiler.record_function(STAGE_PREFIX + stage):  # the stage's range in a torch profile
            yield
        self._sync()
        self.seconds[stage] = self.seconds.get(stage, 0.0) + time.perf_counter() - t0


@dataclass
class LiveSlot:
    """The perception state of one env at its current slot."""

    gt: torch.Tensor  # [D, G, 7] cooperative ground truth, ego level frame, at each delivery delay
    messages: list[PartnerMessages]  # per tau
    bits: torch.Tensor  # [T, C] each candidate's payload per tau (CPU)
    conf_feat: torch.Tensor  # [C, D_g]
    conf_peak: torch.Tensor  # [C]
    novelty: torch.Tensor  # [C, D_n] (``agcp_mj.perception.novelty``)
    cav_state: torch.Tensor  # [C]
    pos: torch.Tensor  # [A, 3]
    yaw_roll: torch.Tensor  # [A, 2]
    speed: torch.Tensor  # [A]
    ap_cache: dict[tuple[int, int], tuple[float, ...]]  # (tau, subset) -> AP at each delivery delay
    fusers: dict[int, SubsetFuser | BoxMerger] = field(default_factory=dict)
    """The slot's subset fusers by tau index, built when an AP is first asked for."""
    view: dict | None = None
    """With ``LiveSource.keep_views``: the raw frame (``record_frame``'s arrays: sensor-frame points, world
    poses and boxes) and every agent's confidence map [A, H, W] (visualisation)."""


def perception_flops(model: CoopDetector, frame: Frame, merge: str = "features") -> dict[str, torch.Tensor]:
    """FLOPs of the model's stages on one frame (counted on the real modules, ``agcp_mj.compute``):
    ``light`` (the ego's encoder, without the head: it makes no mask), ``send`` [A] (each agent's encoder,
    head, confidence map and, counted analytically, the mask: H W compares plus H W D multiplies) and
    ``fusion`` [A] (Phi_fusion(k) for k = 1..A: warping k - 1 partners, fusion, head; with ``merge``
    ``boxes``: the head on the ego's and k - 1 partners' maps, NMS not counted)."""
    types = frame.types
    grid = model.cfg.grid

    def encoder(i: int):
        cloud = frame.points[i][crop(frame.points[i], model.grids[types[i]])]
        batch = torch.zeros(len(cloud), dtype=torch.long, device=cloud.device)
        return lambda: model.neck(model.backbone(model.encoders[types[i]](cloud, batch, 1)))

    enc = model.encode(frame.points, types)
    head = count_flops(lambda: confidence_map(model.head(enc.features[:1])[:, :1]))
    mask = grid.nx * grid.ny * (1 + model.cfg.features)
    send = torch.tensor([count_flops(encoder(i)) + head + mask for i in range(len(types))], dtype=torch.float64)
    light = float(count_flops(encoder(0)))
    A = len(types)
    poses = relative_poses(frame.poses[0], frame.poses[1:])

    def fuse(k: int):
        if merge == "boxes":
            return lambda: model.head(enc.features[:k])
        feats, masks = enc.features[1:k], torch.ones_like(enc.confidence[1:k], dtype=torch.bool)
        return lambda: model.fuse(enc.features[:1], feats, masks, poses[: k - 1].float())

    fusion = fusion_flops_table(fuse, A)
    return {"light": torch.tensor(light, dtype=torch.float64), "send": send, "fusion": fusion}


class LiveSource:
    """``num_envs`` live worlds (seeds ``seed``, ``seed + 1``, ...; each reset moves an env to a new seed).

    ``taus`` maps mask ratios (operating points) to thresholds; the env's ``EnvCfg.mask_ratio`` must be
    one of them. Messages are made at every operating point (a recording needs them all). ``keep_views``
    keeps each slot's raw frame and confidence maps for visualisation. ``delays``: give each subset's AP at
    the delivery delays ``EnvCfg.delays_s`` (default: when ``EnvCfg.delivery_delay`` is on; a recording
    needs them), else at delay 0 only."""

    def __init__(
        self,
        cfg: EnvCfg,
        model: CoopDetector,
        taus: dict[float, float],
        num_envs: int = 1,
        seed: int = 0,
        world: WorldCfg | None = None,
        lidar: LidarCfg | None = None,
        chunk: int = 16,
        keep_views: bool = False,
        delays: bool | None = None,
    ):
        self._init_state(cfg, taus, num_envs, world, lidar, chunk, delays)
        self._set_model(model)
        self.keep_views = keep_views
        """Keep each slot's raw frame and confidence maps in ``LiveSlot.view`` (``agcp view``)."""
        self.worlds: list[World | None] = [None] * num_envs
        self.lidars: list[WorldLidar | None] = [None] * num_envs
        self.reseed(seed)
        self.reset(torch.arange(num_envs))

    def _init_state(self, cfg: EnvCfg, taus: dict[float, float], num_envs: int, world: WorldCfg | None,
                    lidar: LidarCfg | None, chunk: int, delays: bool | None = None) -> None:  # fmt: skip
        """The state every live source keeps (also ``agcp_mj.env.live_parallel``'s processes and front)."""
        self.cfg = cfg
        delays = cfg.delivery_delay if delays is None else delays
        self.delays_s = torch.tensor(cfg.delays_s if delays else (0.0,), dtype=torch.float64)
        """The delivery delays (s) the subsets' APs are given at (``agcp_mj.env.delivery``)."""
        self.mask_ratios, self.taus = list(taus), list(taus.values())
        self.tau = operating_point(self.mask_ratios, cfg.mask_ratio)
        if self.tau is None:
            raise ValueError(f"EnvCfg.mask_ratio={cfg.mask_ratio} is not among the operating points {self.mask_ratios}")
        self.num_envs, self.chunk = num_envs, chunk
        self.world_cfg = world or WorldCfg()
        self.lidar_cfg = lidar or LidarCfg()
        self.device = torch.device("cpu")  # the decision tensors; the model runs on its own device
        self.generator = torch.Generator()
        self.slots: list[LiveSlot | None] = [None] * num_envs
        self.episode_seed = [0] * num_envs
        self.flops: dict[str, torch.Tensor] | None = None
        self.params_of: list[dict[str, torch.Tensor] | None] = [None] * num_envs
        self.agent_types: torch.Tensor | None = None
        self.timer = StageTimer(torch.device("cpu"))
        """Per-stage wall time of this process's worlds (``profile``)."""

    def _set_model(self, model: CoopDetector) -> None:
        """The perception model (in eval mode); its device is the one the stage timer synchronizes."""
        self.model = model.eval()
        self.model_device = next(model.parameters()).device
        self.timer.device = self.model_device

    # ------------------------------------------------------------------ episodes
    def reseed(self, seed: int) -> None:
        """The next reset starts again from world seed ``seed`` and a generator seeded with it."""
        self.seed, self._episodes = seed, 0
        self.generator.manual_seed(seed)

    def reset(self, env_ids: torch.Tensor) -> None:
        """Starts a new episode in each env of ``env_ids``: the next world seeds in order, then each env's
        radio and compute parameters drawn from the source's generator."""
        starts = []
        for e in env_ids.tolist():
            starts.append((e, self.seed + self._episodes))
            self._episodes += 1
        self._start(starts)
        for e, _ in starts:
            p = sample_episode_params(self.cfg.radio, self.cfg.compute, self.agent_types[1:], 1, self.generator)
            self.params_of[e] = {k: getattr(p, k)[0] for k in ("p_tx_dbm", "pool_hz", "tflops", "ego_tflops")}

    def _start(self, starts: list[tuple[int, int]]) -> None:
        """Builds the world of each (env, world seed) and observes their first slots."""
        for e, seed in starts:
            self.episode_seed[e] = seed
            world = World.build(dataclasses.replace(self.world_cfg, seed=seed))
            self.worlds[e] = world
            self.lidars[e] = WorldLidar(world, self.lidar_cfg)
            self._describe([(a.name, a.type) for a in world.agents()])
        self._observe([e for e, _ in starts])

    def _describe(self, agents: list[tuple[str, str]]) -> None:
        """Agent names and types (every world of a ``WorldCfg`` has the same agents)."""
        types = torch.tensor([type_code(t) for _, t in agents])
        if self.agent_types is not None and not torch.equal(types, self.agent_types):
            raise ValueError(f"a world with other agents ({types.tolist()} vs {self.agent_types.tolist()})")
        self.agent_names = [name for name, _ in agents]
        self.agent_types = types
        self.link_type = types[1:]
        self.num_candidates = len(agents) - 1

    @torch.no_grad()
    def _observe(self, envs: list[int]) -> None:
        """The perception state (``slots``) of the current slot of each env of ``envs``: every world scanned,
        then the agents of all of them encoded in one batch and their messages made and warped in one batch
        per tau (fewer, larger kernels for many worlds on a GPU; the same per-world result on the CPU, which
        tests check)."""
        if not envs:
            return
        model, stage = self.model, self.timer
        raws, frames = [], []
        for e in envs:
            world, lidar = self.worlds[e], self.lidars[e]
            with stage("lidar scan + frame"):
                raws.append(record_frame(world, lidar, model.cfg.grid))
            with stage("frame to tensors"):
                frames.append(frame_from_record(raws[-1], world, lidar, model.cfg, self.model_device))
        if self.flops is None:
            self.flops = perception_flops(model, frames[0], self.cfg.merge)
        A, n = len(frames[0].types), len(envs)
        with stage("encode all agents"):
            enc = model.encode([p for f in frames for p in f.points], [t for f in frames for t in f.types])
        partners = [i * A + k for i in range(n) for k in range(1, A)]
        with stage("own detections"):
            poses = torch.cat([self._known_poses(e, raw, f) for e, raw, f in zip(envs, raws, frames, strict=True)])
            ego_boxes = ego_detections(model, enc, [i * A for i in range(n)])
            seen = detections_in_ego(model, enc.head[partners], poses)  # each partner's own boxes, ego frame
        with stage("messages"):  # the worlds' messages in one batch (each world takes its own ego's boxes)
            batched = partner_messages(model, enc, 0, partners, self.taus, poses, self.cfg.merge, ego_boxes[0])
        for i, (e, raw, frame) in enumerate(zip(envs, raws, frames, strict=True)):
            own, theirs = slice(i * A, (i + 1) * A), slice(i * (A - 1), (i + 1) * (A - 1))
            msgs = [m.of_world(enc.features[i * A], ego_boxes[i], theirs) for m in batched]
            world_enc = AgentFeatures(enc.features[own], enc.head[own], enc.confidence[own])
            novelty = novelty_features(ego_boxes[i], seen[theirs])
            self.slots[e] = self._slot(e, raw, frame, world_enc, msgs, novelty)

    def _known_poses(self, e: int, raw: dict, frame: Frame) -> torch.Tensor:
        """The partners' poses [A - 1, 3] (x, y, yaw) in the ego's frame as the ego knows them: exact, or with
        the Gaussian errors of ``EnvCfg.pose_error_m`` / ``pose_error_deg``, drawn from a generator keyed by
        the episode's seed and the slot's time (so a world's errors do not depend on the batch it is in)."""
        poses = relative_poses(frame.poses[0], frame.poses[1:])
        std_m, std_deg = self.cfg.pose_error_m, self.cfg.pose_error_deg
        if std_m == 0.0 and std_deg == 0.0:
            return poses
        slot_ms = round(float(raw["time_s"]) * 1e3)
        generator = torch.Generator().manual_seed(self.episode_seed[e] * 1_000_003 + slot_ms)
        noise = torch.randn(poses.shape, generator=generator, dtype=torch.float64)
        scale = torch.tensor([std_m, std_m, math.radians(std_deg)], dtype=torch.float64)
        return poses + (noise * scale).to(poses)

    def _slot(
        self, e: int, raw: dict, frame: Frame, enc: AgentFeatures, msgs: list[PartnerMessages], novelty: torch.Tensor
    ) -> LiveSlot:
        """Env ``e``'s slot state from its frame, its agents' features, its messages at every tau and its
        candidates' novelty summaries [C, D_n]."""
        world, lidar, stage = self.worlds[e], self.lidars[e], self.timer
        with stage("ground truth"):
            keep = frame.coop_mask(0, list(range(len(frame.types))), self.model.cfg.grid)
            future = world.future_boxes(tuple(self.delays_s.tolist()))
            gt = delayed_targets(frame, torch.from_numpy(future.astype(np.float32)), keep)
        with stage("CAV visibility"):
            agents = lidar.agents
            pos = np.array([a.pos for a in agents])
            roots = lidar.caster.root_of([a.body_id for a in agents])
            cav = cav_link_states(lidar.caster, pos[None, 0], pos[None, 1:], roots[None, 0], roots[None, 1:])[0]
        with stage("observation features"):
            conf = enc.confidence[1:]
            return LiveSlot(
                gt=gt,
                messages=msgs,
                bits=torch.stack([m.bits.cpu() for m in msgs]),
                conf_feat=confidence_features(conf).cpu(),
                conf_peak=conf.flatten(1).amax(1).float().cpu(),
                novelty=novelty.float(),
                cav_state=cav.cpu().long(),
                pos=torch.as_tensor(pos, dtype=torch.float32).double(),  # as a trace stores it
                yaw_roll=self._yaw_roll(agents),
                speed=torch.as_tensor(self._speeds(world, agents), dtype=torch.float32),
                ap_cache={},
                view={"raw": raw, "confidence": enc.confidence.float().cpu()} if self.keep_views else None,
            )

    @staticmethod
    def _yaw_roll(agents) -> torch.Tensor:
        q = torch.tensor(np.array([a.quat for a in agents]))
        w, x, y, z = q.unbind(-1)
        yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        return torch.stack([yaw, roll], -1).float()

    @staticmethod
    def _speeds(world: World, agents) -> np.ndarray:
        out = np.zeros(len(agents))
        for i, a in enumerate(agents):
            vel = np.zeros(6)
            mujoco.mj_objectVelocity(world.model, world.data, mujoco.mjtObj.mjOBJ_BODY, a.body_id, vel, 0)
            out[i] = float(np.linalg.norm(vel[3:]))
        return out

    def profile(self, enabled: bool = True) -> None:
        """Starts (clears) or stops the per-stage timing of the worlds' pipeline (``stage_seconds``)."""
        self.timer.enabled = enabled
        self.timer.reset()

    def stage_seconds(self) -> dict[str, float]:
        """Seconds per pipeline stage since ``profile``, summed over the worlds (and over the processes of a
        ``ParallelLiveSource``, where stages of different processes overlap in time)."""
        return dict(self.timer.seconds)

    # ------------------------------------------------------------------ the SlotSource protocol
    def inputs(self) -> SlotInputs:
        p = {k: torch.stack([self.params_of[e][k] for e in range(self.num_envs)]) for k in self.params_of[0]}
        E = self.num_envs
        f = self.flops
        pos = torch.stack([s.pos for s in self.slots])
        prob, att = link_geometry(self.cfg, self.link_type, pos, torch.stack([s.cav_state for s in self.slots]))
        return SlotInputs(
            link_type=self.link_type,
            pos=pos,
            state_prob=prob,
            attenuation=att,
            conf_peak=torch.stack([s.conf_peak for s in self.slots]),
            payload_bits=torch.stack([s.bits[self.tau] for s in self.slots]),
            p_tx_dbm=p["p_tx_dbm"],
            pool_hz=p["pool_hz"],
            tflops=p["tflops"],
            ego_tflops=p["ego_tflops"],
            flops_light=f["light"].expand(E),
            flops_send=f["send"][1:].expand(E, -1),
            fusion_flops=f["fusion"].expand(E, -1),
        )

    def kinematics(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return (
            torch.stack([s.pos for s in self.slots]),
            torch.stack([s.yaw_roll for s in self.slots]),
            torch.stack([s.speed for s in self.slots]),
        )

    def conf_features(self) -> torch.Tensor:
        return torch.stack([s.conf_feat for s in self.slots])

    def novelty(self) -> torch.Tensor:
        return torch.stack([s.novelty for s in self.slots])

    def subset_ap(self, env: int, codes: list[int], tau: int | None = None) -> list[tuple[float, ...]]:
        """AP of the subsets ``codes`` at env ``env``'s current slot, at each of ``delays_s`` (cached per slot,
        as is the slot's fuser per tau: ``subsets.make_fuser``). A subset's AP does not depend on which others
        are asked for with it, so live mode and a trace of the same world agree exactly on one device."""
        return self.subset_aps_of({env: codes}, tau)[env]

    def subset_aps_of(
        self, requests: dict[int, list[int]], tau: int | None = None
    ) -> dict[int, list[tuple[float, ...]]]:
        """``subset_ap`` of several envs: {env: subset codes} -> {env: APs}; what no cache holds is decoded
        for all the envs together (``many_subset_aps``)."""
        tau = self.tau if tau is None else tau
        todo = {
            e: sorted({c for c in codes if (tau, c) not in self.slots[e].ap_cache}) for e, codes in requests.items()
        }
        todo = {e: codes for e, codes in todo.items() if codes}
        if todo:
            with self.timer("subset fusion + AP"):
                jobs, masks = [], all_subsets(self.num_candidates).to(self.model_device)
                for e, codes in todo.items():
                    slot = self.slots[e]
                    if tau not in slot.fusers:
                        slot.fusers[tau] = make_fuser(self.model, slot.messages[tau])
                    jobs.append((slot.fusers[tau], masks[codes], slot.gt))
                aps = many_subset_aps(jobs, self.chunk)
            for (e, codes), job_aps in zip(todo.items(), aps, strict=True):
                cache = self.slots[e].ap_cache
                cache.update({(tau, c): tuple(ap) for c, ap in zip(codes, job_aps.tolist(), strict=True)})
        return {e: [self.slots[e].ap_cache[(tau, c)] for c in codes] for e, codes in requests.items()}

    def ap(self, codes: torch.Tensor) -> torch.Tensor:
        aps = self.subset_aps_of({e: [int(c)] for e, c in enumerate(codes.tolist())})
        return torch.tensor([aps[e][0] for e in range(self.num_envs)], dtype=torch.float32).double()  # as a trace

    def ap_bounds(self, available: torch.Tensor, allowed: torch.Tensor, mode: str) -> tuple[torch.Tensor, torch.Tensor]:
        requests = {}
        for e, code in enumerate(subset_codes(available).tolist()):
            requests[e] = torch.nonzero(allowed[e]).flatten().tolist() if mode == "subsets" else [0, code]
        aps = self.subset_aps_of(requests)
        hi = [max(a[0] for a in aps[e]) for e in range(self.num_envs)]  # at delay 0
        lo = [min(a[0] for a in aps[e]) for e in range(self.num_envs)]
        return torch.tensor(hi, dtype=torch.float32).double(), torch.tensor(lo, dtype=torch.float32).double()

    def advance(self, active: torch.Tensor) -> None:
        self._advance(torch.nonzero(active).flatten().tolist())

    def _advance(self, envs: list[int]) -> None:
        for e in envs:
            with self.timer("physics"):
                self.worlds[e].step_slot()
        self._observe(envs)
