"""``LidarCaster``: every sensor of many worlds scanned against the MuJoCo geometry in one Warp launch."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
import warp as wp

from agcp_mj.lidar import kernels
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.lidar.patterns import ScanPattern, get_pattern
from agcp_mj.verbosity import configure_warp

configure_warp()  # quiet unless verbose, before the first kernel loads

_LUMA = np.array([0.2126, 0.7152, 0.0722])


@dataclass
class Scan:
    """One scan of B worlds x S sensors x R rays; torch views of the caster's buffers (zero copy),
    overwritten by the next scan: ``clone()`` what you keep."""

    points: torch.Tensor
    """[B, S, R, 4] x, y, z (sensor or world frame, ``LidarCfg.frame``) and intensity; zeros where invalid."""
    dist: torch.Tensor
    """[B, S, R] range in metres, -1 where invalid."""
    valid: torch.Tensor
    """[B, S, R] bool: the ray returned a point."""
    geom: torch.Tensor
    """[B, S, R] int32 MuJoCo geom id of the hit, -1 where invalid."""
    body: torch.Tensor
    """[B, S, R] int32 MuJoCo body id of the hit, -1 where invalid."""


@dataclass
class SegmentHits:
    """First blocker along each segment [B, L]."""

    dist: torch.Tensor
    """Distance from the segment start, -1 where the segment is clear."""
    geom: torch.Tensor
    body: torch.Tensor
    blocker: torch.Tensor
    """0: clear, 1: static structure (buildings, poles, barriers, ground), 2: a vehicle or other moving agent."""


BLOCKER_NONE, BLOCKER_STATIC, BLOCKER_DYNAMIC = kernels.CLASS_NONE, kernels.CLASS_STATIC, kernels.CLASS_DYNAMIC


def _as_numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def geom_colour(model: mujoco.MjModel) -> np.ndarray:
    """The rgba [ngeom, 4] a geom shows: its material's where it has one, else its own."""
    rgba = model.geom_rgba.copy()
    has_mat = model.geom_matid >= 0
    rgba[has_mat] = model.mat_rgba[model.geom_matid[has_mat]]
    return rgba


def reflectivity(model: mujoco.MjModel) -> np.ndarray:
    """Per-geom reflectivity [ngeom] (see ``LidarCfg``): 0.05 + 0.9 * luminance of the geom's colour."""
    return (0.05 + 0.9 * geom_colour(model)[:, :3] @ _LUMA).astype(np.float32)


class LidarCaster:
    """Batched LiDAR and segment queries against one MuJoCo model's geometry, for ``nworld`` worlds.

    Lifecycle: build once from the model; ``update(...)`` with each world's geom poses (refits the BVH);
    ``scan(poses)`` and ``segment_hits(a, b)`` as often as needed.

    Args:
        model: the compiled model (geometry, groups, meshes).
        cfg: LiDAR settings.
        patterns: scan pattern (name or ``ScanPattern``) of each of the S sensors.
        nworld: number of worlds B scanned together.
        seed: seed of range noise and dropout (the run's seed); each scan draws fresh noise.
        vehicle_roots: root bodies welded to the world that still count as vehicles, not static structure,
            in segment queries (parked cars: a link they block is NLoSv, not NLoS).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        cfg: LidarCfg,
        patterns: Sequence[str | ScanPattern],
        nworld: int = 1,
        seed: int = 0,
        vehicle_roots: Sequence[int] = (),
    ):
        if nworld < 1:
            raise ValueError(f"nworld must be >= 1, got {nworld}")
        if not patterns:
            raise ValueError("a caster needs at least one sensor pattern")
        self.model = model
        self.cfg = cfg
        self.nworld = nworld
        self.seed = seed
        self.vehicle_roots = np.asarray(vehicle_roots, dtype=int)
        self._scans = 0
        self.device = wp.get_device(cfg.device)
        self.patterns = [p if isinstance(p, ScanPattern) else get_pattern(p) for p in patterns]
        self._select_geoms()
        self.has_meshes = bool((model.geom_type[self.bvh_geoms] == mujoco.mjtGeom.mjGEOM_MESH).any())
        self._upload_model()
        self._upload_patterns()
        self._alloc_world_state()
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        self.update(
            np.broadcast_to(data.geom_xpos, (nworld, model.ngeom, 3)),
            np.broadcast_to(data.geom_xmat, (nworld, model.ngeom, 9)),
            build=True,
        )
        self._scan_out: Scan | None = None
        self._candidates = None
        self._lists = _sector_lists((1, 1, 1, 1), self.device)  # unused until the first sector scan

    # ------------------------------------------------------------------ set-up
    def _select_geoms(self) -> None:
        m = self.model
        enabled = np.isin(m.geom_group, self.cfg.geom_groups) & (geom_colour(m)[:, 3] > 0)
        hfield = enabled & (m.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD)
        if hfield.any():
            name = m.geom(int(np.flatnonzero(hfield)[0])).name
            raise ValueError(
                f"LidarCaster: heightfield geoms are not supported (geom '{name}'); move it to a "
                f"geom group outside LidarCfg.geom_groups={self.cfg.geom_groups}"
            )
        plane = m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
        self.plane_geoms = np.flatnonzero(enabled & plane).astype(np.int32)
        self.bvh_geoms = np.flatnonzero(enabled & ~plane).astype(np.int32)

    def _upload_model(self) -> None:
        m, dev = self.model, self.device
        arr = lambda x, dtype: wp.array(np.ascontiguousarray(x), dtype=dtype, device=dev)  # noqa: E731
        scene = kernels.Scene()
        scene.bvh_id = wp.uint64(0)
        scene.bvh_geom = arr(self.bvh_geoms, int)
        scene.plane_geom = arr(self.plane_geoms, int)
        scene.geom_type = arr(m.geom_type.astype(np.int32), int)
        scene.geom_size = arr(m.geom_size.astype(np.float32), wp.vec3)
        scene.geom_dataid = arr(np.maximum(m.geom_dataid, 0).astype(np.int32), int)
        scene.geom_root = arr(m.body_rootid[m.geom_bodyid].astype(np.int32), int)
        scene.geom_body = arr(m.geom_bodyid.astype(np.int32), int)
        welded = m.body_weldid[m.geom_bodyid] == 0
        static = welded & ~np.isin(m.body_rootid[m.geom_bodyid], self.vehicle_roots)
        scene.geom_static = arr(static.astype(np.int32), int)
        scene.geom_reflectivity = arr(reflectivity(m), float)
        self.scene = scene
        self.geom_aabb = arr(m.geom_aabb.reshape(-1, 2, 3).astype(np.float32), wp.vec3)
        # One wp.Mesh per mesh asset used by an enabled mesh geom (vertices in the geom frame).
        self._meshes = []
        ids = np.zeros(max(m.nmesh, 1), dtype=np.uint64)
        used = {int(m.geom_dataid[g]) for g in self.bvh_geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH}
        for k in sorted(used):
            v0, nv = m.mesh_vertadr[k], m.mesh_vertnum[k]
            f0, nf = m.mesh_faceadr[k], m.mesh_facenum[k]
            mesh = wp.Mesh(
                points=wp.array(m.mesh_vert[v0 : v0 + nv].astype(np.float32), dtype=wp.vec3, device=dev),
                indices=wp.array(m.mesh_face[f0 : f0 + nf].astype(np.int32).ravel(), dtype=int, device=dev),
            )
            self._meshes.append(mesh)
            ids[k] = mesh.id
        scene.mesh_ids = wp.array(ids, dtype=wp.uint64, device=dev)

    def _upload_patterns(self) -> None:
        unique = list(dict.fromkeys(self.patterns))
        self.num_rays = max(p.num_rays for p in unique)
        # Per pattern: (cos, sin) tables of the channel elevations and of the azimuth steps. Directions are
        # formed from them in the kernel: a few kilobytes per pattern, nothing per ray or per world.
        elevation = np.zeros((len(unique), max(p.channels for p in unique), 2), dtype=np.float32)
        azimuth = np.zeros((len(unique), max(p.azimuth_steps for p in unique), 2), dtype=np.float32)
        for i, p in enumerate(unique):
            el = np.radians(np.asarray(p.elevation_deg))
            az = np.radians(p.azimuth_fov_deg[0]) + p.azimuth_step_rad * np.arange(p.azimuth_steps)
            elevation[i, : p.channels] = np.stack([np.cos(el), np.sin(el)], axis=1)
            azimuth[i, : p.azimuth_steps] = np.stack([np.cos(az), np.sin(az)], axis=1)
        dev = self.device
        tables = kernels.Patterns()
        tables.elevation = wp.array(elevation, dtype=wp.vec2, device=dev)
        tables.azimuth = wp.array(azimuth, dtype=wp.vec2, device=dev)
        tables.channels = wp.array(np.array([p.channels for p in unique], np.int32), dtype=int, device=dev)
        tables.steps = wp.array(np.array([p.azimuth_steps for p in unique], np.int32), dtype=int, device=dev)
        tc, ts = self.cfg.ray_tile
        divides = [p.channels % tc == 0 and p.azimuth_steps % ts == 0 for p in unique]
        tiles = [(tc, ts) if ok else (1, p.azimuth_steps) for ok, p in zip(divides, unique, strict=True)]
        tables.tile = wp.array(np.array(tiles, np.int32), dtype=wp.vec2i, device=dev)
        tables.range = wp.array(
            np.array([[p.min_range_m, p.max_range_m] for p in unique], np.float32), dtype=wp.vec2, device=dev
        )
        tables.of_sensor = wp.array(np.array([unique.index(p) for p in self.patterns], np.int32), dtype=int, device=dev)
        self.max_range = wp.array(np.array([p.max_range_m for p in self.patterns], np.float32), dtype=float, device=dev)
        # Azimuth sector (of LidarCfg.azimuth_sectors over the full turn, from -pi) of every azimuth step.
        sectors = np.zeros((len(unique), azimuth.shape[1]), dtype=np.int32)
        n = self.cfg.azimuth_sectors
        for i, p in enumerate(unique):
            az = np.radians(p.azimuth_fov_deg[0]) + p.azimuth_step_rad * np.arange(p.azimuth_steps)
            wrapped = (az + np.pi) % (2 * np.pi)
            sectors[i, : p.azimuth_steps] = np.minimum((wrapped / (2 * np.pi) * n).astype(np.int32), n - 1)
        tables.sector = wp.array(sectors, dtype=int, device=dev)
        self.pattern_tables = tables

    def _alloc_world_state(self) -> None:
        B, G, dev = self.nworld, self.model.ngeom, self.device
        self.scene.geom_xpos = wp.zeros((B, G), dtype=wp.vec3, device=dev)
        self.scene.geom_xmat = wp.zeros((B, G), dtype=wp.mat33, device=dev)
        n = B * len(self.bvh_geoms)
        self._lower = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._upper = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._groups = wp.array(np.repeat(np.arange(B, dtype=np.int32), len(self.bvh_geoms)), dtype=int, device=dev)
        self.scene.world_root = wp.zeros(B, dtype=int, device=dev)

    # ------------------------------------------------------------------ state
    @property
    def num_sensors(self) -> int:
        return len(self.patterns)

    def update(self, geom_xpos, geom_xmat, build: bool = False) -> None:
        """Sets every world's geom poses and refits the BVH.

        Args:
            geom_xpos: [B, ngeom, 3] positions (numpy, torch or a Warp array on the caster's device).
            geom_xmat: [B, ngeom, 9] row-major rotation matrices (as ``MjData.geom_xmat``).
        """
        B, G = self.nworld, self.model.ngeom
        scene = self.scene
        if isinstance(geom_xpos, wp.array):
            wp.copy(scene.geom_xpos, geom_xpos)
            wp.copy(scene.geom_xmat, geom_xmat)
        else:
            pos, mat = _as_numpy(geom_xpos), _as_numpy(geom_xmat)
            if pos.shape != (B, G, 3) or mat.reshape(B, G, -1).shape != (B, G, 9):
                raise ValueError(f"geom poses must be [{B}, {G}, 3] and [{B}, {G}, 9], got {pos.shape}, {mat.shape}")
            scene.geom_xpos.assign(np.ascontiguousarray(pos, dtype=np.float32))
            scene.geom_xmat.assign(np.ascontiguousarray(mat.reshape(B, G, 3, 3), dtype=np.float32))
        if len(self.bvh_geoms) == 0:  # planes only: nothing for a BVH to hold
            return
        wp.launch(
            kernels.geom_bounds,
            dim=(B, len(self.bvh_geoms)),
            device=self.device,
            inputs=[scene, self.geom_aabb],
            outputs=[self._lower, self._upper],
        )
        if build:
            self.bvh = wp.Bvh(self._lower, self._upper, groups=self._groups)
            scene.bvh_id = self.bvh.id
            wp.launch(_group_roots, dim=B, inputs=[self.bvh.id], outputs=[scene.world_root], device=self.device)
        else:
            self.bvh.refit()

    def update_from_data(self, datas: Sequence[mujoco.MjData]) -> None:
        """``update`` from one ``MjData`` per world (their kinematics must be current)."""
        if len(datas) != self.nworld:
            raise ValueError(f"need {self.nworld} MjData, got {len(datas)}")
        self.update(np.stack([d.geom_xpos for d in datas]), np.stack([d.geom_xmat for d in datas]))

    # ------------------------------------------------------------------ queries
    def _exclude(self, exclude, shape: tuple[int, ...], width: int | None = None) -> np.ndarray:
        if exclude is None:
            return np.full(shape if width is None else (*shape, width), -1, dtype=np.int32)
        ex = _as_numpy(exclude).astype(np.int32)
        target = shape if width is None else (*shape, width)
        try:
            return np.ascontiguousarray(np.broadcast_to(ex, target))
        except ValueError as exc:
            raise ValueError(f"exclude must broadcast to {target}, got {ex.shape}") from exc

    def root_of(self, body_ids) -> np.ndarray:
        """Root bodies of ``body_ids`` (a sensor excludes its whole root subtree: a car never sees itself)."""
        return self.model.body_rootid[np.asarray(body_ids)].astype(np.int32)

    def scan(self, poses, exclude_root=None) -> Scan:
        """Scans every sensor of every world.

        Args:
            poses: [B, S, 7] sensor poses in the world frame: position and quaternion wxyz (numpy or torch).
            exclude_root: [B, S] or [S] root body ids each sensor does not see (``root_of(agent.body_id)``);
                ``None`` sees everything.

        Returns:
            ``Scan`` views with R = the largest ray count of the sensors' patterns (shorter patterns pad with
            invalid rays).
        """
        B, S, R = self.nworld, self.num_sensors, self.num_rays
        pose = np.ascontiguousarray(_as_numpy(poses), dtype=np.float32)
        if pose.shape != (B, S, 7):
            raise ValueError(f"poses must be [{B}, {S}, 7], got {pose.shape}")
        exclude = self._exclude(exclude_root, (B, S))
        if self._scan_out is None:
            self._buffers = {
                "points": wp.zeros((B, S, R), dtype=wp.vec4, device=self.device),
                "dist": wp.zeros((B, S, R), dtype=float, device=self.device),
                "geom": wp.zeros((B, S, R), dtype=int, device=self.device),
                "body": wp.zeros((B, S, R), dtype=int, device=self.device),
                "valid": wp.zeros((B, S, R), dtype=wp.bool, device=self.device),
            }
            b = self._buffers
            self._scan_out = Scan(
                points=wp.to_torch(b["points"]).view(B, S, R, 4),
                dist=wp.to_torch(b["dist"]),
                valid=wp.to_torch(b["valid"]),
                geom=wp.to_torch(b["geom"]),
                body=wp.to_torch(b["body"]),
            )
        b = self._buffers
        pose_wp = wp.array(pose, dtype=float, device=self.device)
        exclude_wp = wp.array(exclude, dtype=int, device=self.device)
        use_sectors = self.cfg.accel == "sectors" and len(self.bvh_geoms) > 0
        self._scans += 1
        noise_seed = (self.seed * 1_000_003 + self._scans) % (2**31 - 1)
        ray_args = [int(self.cfg.frame == "world"), float(self.cfg.range_noise_std_m), float(self.cfg.dropout_prob),
                    int(noise_seed)]  # fmt: skip
        outputs = [b["points"], b["dist"], b["geom"], b["body"], b["valid"]]
        noisy = self.cfg.range_noise_std_m > 0 or self.cfg.dropout_prob > 0
        if use_sectors:
            self._build_sector_lists(pose_wp, exclude_wp)
            wp.launch(
                kernels.scan_sectors(self.has_meshes, noisy, self.cfg.cuda_max_registers), dim=(B, S, R),
                device=self.device, block_dim=self.cfg.cuda_block_dim,
                inputs=[self.scene, self.pattern_tables, self._lists, pose_wp, *ray_args], outputs=outputs,
            )  # fmt: skip
        if use_sectors and not self.device.is_cuda and not np.isfinite(self._lists.cutoff.numpy()).any():
            return self._scan_out  # no list dropped a candidate: every ray is finished (a free check on the CPU)
        # accel="bvh": every ray; after a sector scan: the rays it left unfinished (beyond a full list's cutoff)
        wp.launch(
            kernels.scan_bvh, dim=(B, S, R), device=self.device, block_dim=self.cfg.cuda_block_dim,
            inputs=[self.scene, self.pattern_tables, pose_wp, exclude_wp, int(use_sectors), *ray_args], outputs=outputs,
        )  # fmt: skip
        return self._scan_out

    def _build_sector_lists(self, pose_wp: wp.array, exclude_wp: wp.array) -> None:
        B, S, G, dev = self.nworld, self.num_sensors, len(self.bvh_geoms), self.device
        if self._candidates is None:
            na, cap = self.cfg.azimuth_sectors, self.cfg.sector_capacity
            self._candidates = (
                wp.zeros((B, S, G), dtype=float, device=dev),
                wp.zeros((B, S, G), dtype=wp.vec2, device=dev),
                wp.zeros((B, S, G), dtype=wp.vec2, device=dev),
            )
            self._lists = _sector_lists((B, S, na, cap), dev)
        wp.launch(
            kernels.sensor_candidates,
            dim=(B, S, G),
            device=dev,
            inputs=[self.scene, self.geom_aabb, self.max_range, pose_wp, exclude_wp],
            outputs=list(self._candidates),
        )
        lists = self._lists
        wp.launch(
            kernels.sector_lists,
            dim=(B, S, self.cfg.azimuth_sectors),
            device=dev,
            inputs=[*self._candidates, self.scene.bvh_geom],
            outputs=[lists.geom, lists.near, lists.el, lists.count, lists.cutoff],
        )

    def sector_overflow_fraction(self) -> float:
        """Share of (world, sensor, sector) lists of the last scan that dropped candidates (some of their rays
        may have been finished by the BVH)."""
        if self._candidates is None:
            return 0.0
        return float(np.isfinite(self._lists.cutoff.numpy()).mean())

    def segment_hits(self, start, end, exclude_root=None, static_only: bool = False) -> SegmentHits:
        """First blocker along each segment from ``start`` [B, L, 3] to ``end`` [B, L, 3] (world frame).

        ``exclude_root`` [B, L, 2] (or broadcastable): the root bodies at the two ends (the antennas' own
        agents), which never block their own link. ``static_only``: only static structure can block.
        """
        a = np.ascontiguousarray(_as_numpy(start), dtype=np.float32)
        b = np.ascontiguousarray(_as_numpy(end), dtype=np.float32)
        if a.ndim != 3 or a.shape[0] != self.nworld or a.shape[2] != 3 or b.shape != a.shape:
            raise ValueError(f"start and end must be [{self.nworld}, L, 3], got {a.shape} and {b.shape}")
        B, L = a.shape[:2]
        ex = self._exclude(exclude_root, (B, L), 2)
        dev = self.device
        out = {
            k: wp.zeros((B, L), dtype=t, device=dev)
            for k, t in (("dist", float), ("geom", int), ("body", int), ("blocker", int))
        }
        wp.launch(
            kernels.segments, dim=(B, L), device=dev,
            inputs=[self.scene, wp.array(a, dtype=wp.vec3, device=dev), wp.array(b, dtype=wp.vec3, device=dev),
                    wp.array(ex, dtype=wp.vec2i, device=dev), int(static_only)],
            outputs=[out["dist"], out["geom"], out["body"], out["blocker"]],
        )  # fmt: skip
        return SegmentHits(**{k: wp.to_torch(v) for k, v in out.items()})


class WorldLidar:
    """Every agent's LiDAR of one ``World``: patterns by agent type (``LidarCfg``), each sensor blind to its
    own agent, poses read from the world's sites at each ``scan()``."""

    def __init__(self, world, cfg: LidarCfg | None = None, seed: int | None = None):
        cfg = LidarCfg() if cfg is None else cfg
        self.world = world
        self.agents = world.agents()
        patterns = [cfg.pattern_of(a.type) for a in self.agents]
        self.caster = LidarCaster(
            world.model,
            cfg,
            patterns,
            nworld=1,
            seed=world.cfg.seed if seed is None else seed,
            vehicle_roots=world.vehicle_body[world.num_moving :],
        )
        self.exclude_root = self.caster.root_of([a.body_id for a in self.agents])[None]

    def scan(self) -> Scan:
        """Scans all agents' sensors at the world's current state: ``Scan`` with B = 1, S = agents."""
        self.caster.update_from_data([self.world.data])
        self.agents = self.world.agents()
        poses = np.array([[a.pose for a in self.agents]])
        return self.caster.scan(poses, self.exclude_root)


def _sector_lists(shape: tuple[int, int, int, int], device) -> kernels.SectorLists:
    lists = kernels.SectorLists()
    lists.geom = wp.zeros(shape, dtype=int, device=device)
    lists.near = wp.zeros(shape, dtype=float, device=device)
    lists.el = wp.zeros(shape, dtype=wp.vec2, device=device)
    lists.count = wp.zeros(shape[:3], dtype=int, device=device)
    lists.cutoff = wp.full(shape[:3], wp.inf, dtype=float, device=device)
    return lists


@wp.kernel
def _group_roots(bvh_id: wp.uint64, root_out: wp.array(dtype=int)):
    world = wp.tid()
    root_out[world] = wp.bvh_get_group_root(bvh_id, world)
