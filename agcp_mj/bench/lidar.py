"""LiDAR benchmark: rays/s of the Warp caster against MuJoCo's ``mj_multiRay`` (the anchor) and, when
mujoco-warp is installed, ``mujoco_warp.rays`` with its BVH render context, on the default expressway scene
and sensor set (5 CAVs, 2 UAVs, 1 RSU: 8 sensors x 32 x 1024 rays), all measured in one run.

Timed work per scan: the caster's ``update`` (geom bounds + BVH refit) and ``scan`` (sector lists + rays);
``mj_multiRay`` once per sensor; ``mujoco_warp.refit_bvh`` + ``mujoco_warp.rays`` (its ray origins and
directions are materialized per world beforehand, untimed, as its API needs).
"""

from __future__ import annotations

import gc
import re
import time

import numpy as np
import warp as wp

from agcp_mj.bench.config import LidarBenchCfg
from agcp_mj.lidar import LidarCaster, get_pattern
from agcp_mj.lidar.config import LidarCfg
from agcp_mj.lidar.reference import multiray_scan
from agcp_mj.output import machine, print_table, write_json
from agcp_mj.scene import World


def _median_time(fn, repeats: int, sync) -> float:
    fn()
    sync()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _sensor_setup(world: World, cfg: LidarCfg):
    agents = world.agents()
    patterns = [cfg.pattern_of(a.type) for a in agents]
    poses = np.array([a.pose for a in agents])
    roots = world.model.body_rootid[[a.body_id for a in agents]].astype(np.int32)
    return agents, patterns, poses, roots


def _kernel_times(fn) -> dict[str, float]:
    """Milliseconds per CUDA kernel (summed over launches of the same kernel) of one call of ``fn``."""
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_KERNEL_BUILTIN)
    fn()
    times: dict[str, float] = {}
    for r in wp.timing_end():
        name = re.sub(r"^(forward|builtin) kernel ", "", r.name).replace("scan_sectors__locals__", "scan_sectors.")
        name = re.sub(r"_[0-9a-f]{8}$", "", name)  # the module hash
        times[name] = times.get(name, 0.0) + float(r.elapsed)
    return times


def _bench_caster(world: World, cfg: LidarCfg, nworld: int, repeats: int, sync) -> dict:
    agents, patterns, poses, roots = _sensor_setup(world, cfg)
    caster = LidarCaster(world.model, cfg, patterns, nworld=nworld)
    xpos = np.broadcast_to(world.data.geom_xpos, (nworld, *world.data.geom_xpos.shape))
    xmat = np.broadcast_to(world.data.geom_xmat, (nworld, *world.data.geom_xmat.shape))
    xpos_w = wp.array(np.ascontiguousarray(xpos, dtype=np.float32), dtype=wp.vec3, device=caster.device)
    xmat_w = wp.array(
        np.ascontiguousarray(xmat.reshape(nworld, -1, 3, 3), dtype=np.float32), dtype=wp.mat33, device=caster.device
    )
    pose = np.broadcast_to(poses, (nworld, *poses.shape)).astype(np.float32)
    exclude = np.broadcast_to(roots, (nworld, len(roots)))

    def run():
        caster.update(xpos_w, xmat_w)
        caster.scan(pose, exclude)

    seconds = _median_time(run, repeats, sync)
    rays = nworld * len(agents) * caster.num_rays
    return {
        "s_per_scan": seconds,
        "rays": rays,
        "rays_per_s": rays / seconds,
        "valid_fraction": float(caster.scan(pose, exclude).valid.float().mean()),
        "sector_overflow": caster.sector_overflow_fraction(),
        "kernel_ms": _kernel_times(run) if caster.device.is_cuda else None,
    }


def _bench_multiray(world: World, cfg: LidarCfg, repeats: int) -> dict:
    agents, patterns, poses, _ = _sensor_setup(world, cfg)
    m, d = world.model, world.data

    def run():
        for agent, name, pose in zip(agents, patterns, poses, strict=True):
            multiray_scan(m, d, get_pattern(name), pose[:3], pose[3:], cfg.geom_groups, agent.body_id)

    seconds = _median_time(run, repeats, lambda: None)
    rays = sum(get_pattern(p).num_rays for p in patterns)
    return {"s_per_scan": seconds, "rays": rays, "rays_per_s": rays / seconds}


def _bench_mujoco_warp(world: World, cfg: LidarCfg, nworld: int, repeats: int, device: str, sync) -> dict | None:
    try:
        import mujoco_warp as mjw
        from mujoco_warp._src.types import vec6
    except ImportError:
        return None
    import mujoco

    agents, patterns, poses, _ = _sensor_setup(world, cfg)
    with wp.ScopedDevice(device):
        m = mjw.put_model(world.model)
        d = mjw.put_data(world.model, world.data, nworld=nworld)
        rc = mjw.create_render_context(
            world.model, nworld=nworld, render_rgb=False, render_depth=False, enabled_geom_groups=list(cfg.geom_groups)
        )
        pnt, vec, exclude = [], [], []
        for pose, name, agent in zip(poses, patterns, agents, strict=True):
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, pose[3:])
            dirs = get_pattern(name).directions() @ rot.reshape(3, 3).T
            pnt.append(np.broadcast_to(pose[:3], dirs.shape))
            vec.append(dirs)
            exclude.append(np.full(len(dirs), agent.body_id))
        nray = sum(len(v) for v in vec)
        pnt_w = wp.array(np.broadcast_to(np.concatenate(pnt), (nworld, nray, 3)).astype(np.float32), dtype=wp.vec3)
        vec_w = wp.array(np.broadcast_to(np.concatenate(vec), (nworld, nray, 3)).astype(np.float32), dtype=wp.vec3)
        body_w = wp.array(np.concatenate(exclude).astype(np.int32), dtype=int)
        dist = wp.zeros((nworld, nray), dtype=float)
        geomid = wp.zeros((nworld, nray), dtype=int)
        normal = wp.zeros((nworld, nray), dtype=wp.vec3)
        group = vec6(-1, -1, -1, -1, -1, -1)  # all groups; the render context holds only cfg.geom_groups

        def run():
            mjw.refit_bvh(m, d, rc)
            mjw.rays(m, d, pnt_w, vec_w, group, True, body_w, dist, geomid, normal, rc)

        seconds = _median_time(run, repeats, sync)
    rays = nworld * nray
    return {
        "s_per_scan": seconds,
        "rays": rays,
        "rays_per_s": rays / seconds,
        "valid_fraction": float((geomid.numpy() >= 0).mean()),
    }


def _sweep(world: World, cfg: LidarBenchCfg, nworld: int, sync) -> list[dict]:
    runs = []
    for tile in ((1, 1), (2, 16), (4, 8)):
        for regs in (0, 64, 80):
            for block in (128, 256):
                lidar = LidarCfg(
                    **{**cfg.lidar.__dict__, "device": cfg.device, "accel": "sectors", "ray_tile": tile,
                       "cuda_max_registers": regs, "cuda_block_dim": block}
                )  # fmt: skip
                r = _bench_caster(world, lidar, nworld, cfg.repeats, sync)
                method = f"sectors, tile {tile[0]}x{tile[1]}, regs {regs or 'auto'}, block {block}"
                runs.append({"method": method, "device": cfg.device, "worlds": nworld, **r})
                gc.collect()
    return runs


def run_lidar_bench(cfg: LidarBenchCfg) -> dict:
    world = World.build(cfg.world.replace(seed=cfg.seed))
    for _ in range(cfg.warmup_slots):
        world.step_slot()
    device = wp.get_device(cfg.device)
    sync = (lambda: wp.synchronize_device(device)) if device.is_cuda else (lambda: None)
    results: dict = {"multiray": None, "runs": []}
    rows = []
    if cfg.multiray:
        results["multiray"] = _bench_multiray(world, cfg.lidar, cfg.repeats)
        r = results["multiray"]
        rows.append(
            {
                "method": "mj_multiRay (anchor, CPU)",
                "worlds": 1,
                "rays": f"{r['rays']:,}",
                "ms/scan": f"{1e3 * r['s_per_scan']:.1f}",
                "Mrays/s": f"{r['rays_per_s'] / 1e6:.2f}",
                "x anchor": "1.00",
                "x mujoco_warp": "-",
            }
        )
    anchor = results["multiray"]["rays_per_s"] if results["multiray"] else None
    for nworld in cfg.worlds:
        for accel in ("sectors", "bvh"):
            lidar = LidarCfg(**{**cfg.lidar.__dict__, "device": cfg.device, "accel": accel})
            r = _bench_caster(world, lidar, nworld, cfg.repeats, sync)
            results["runs"].append({"method": f"agcp caster ({accel})", "device": cfg.device, "worlds": nworld, **r})
        if cfg.mujoco_warp:
            r = _bench_mujoco_warp(world, cfg.lidar, nworld, cfg.repeats, cfg.device, sync)
            if r is not None:
                results["runs"].append(
                    {"method": "mujoco_warp.rays + BVH", "device": cfg.device, "worlds": nworld, **r}
                )
    if cfg.sweep:
        results["sweep"] = _sweep(world, cfg, max(cfg.worlds), sync)
    mjw_rate = {r["worlds"]: r["rays_per_s"] for r in results["runs"] if r["method"].startswith("mujoco_warp")}
    for r in results["runs"] + results.get("sweep", []):
        rows.append(
            {
                "method": f"{r['method']} [{r['device']}]",
                "worlds": r["worlds"],
                "rays": f"{r['rays']:,}",
                "ms/scan": f"{1e3 * r['s_per_scan']:.1f}",
                "Mrays/s": f"{r['rays_per_s'] / 1e6:.2f}",
                "x anchor": f"{r['rays_per_s'] / anchor:.2f}" if anchor else "-",
                "x mujoco_warp": f"{r['rays_per_s'] / mjw_rate[r['worlds']]:.2f}" if r["worlds"] in mjw_rate else "-",
            }
        )
        if r.get("kernel_ms"):
            r["kernel_ms_text"] = ", ".join(f"{k} {v:.2f}" for k, v in r["kernel_ms"].items())
    print(
        f"default expressway world (seed {cfg.seed}, after {cfg.warmup_slots} slots), 8 sensors; "
        f"median of {cfg.repeats}"
    )
    print_table(rows, ["method", "worlds", "rays", "ms/scan", "Mrays/s", "x anchor", "x mujoco_warp"])
    for r in results["runs"] + results.get("sweep", []):
        if r.get("kernel_ms_text"):
            print(f"  kernels (ms), {r['method']}, {r['worlds']} worlds: {r.pop('kernel_ms_text')}")
    payload = {
        "benchmark": "lidar",
        "machine": machine(),
        "warp_device": str(device),
        "config": {"device": cfg.device, "worlds": list(cfg.worlds), "repeats": cfg.repeats, "seed": cfg.seed},
        **results,
    }
    if device.is_cuda:
        payload["machine"]["gpu"] = device.name
    write_json(cfg.out, payload)
    return payload
