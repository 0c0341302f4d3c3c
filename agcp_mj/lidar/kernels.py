"""Warp kernels of the caster: geom bounds for the BVH, sensor candidate lists, LiDAR scans, segment queries.

The model's geometry and the worlds' geom poses travel together in one ``Scene`` struct; per-call arrays
are named by role (``*_in`` inputs, ``*_out`` outputs) with their shapes in comments: B worlds, S sensors,
R rays, G geoms in the BVH (planes are handled separately), NA azimuth sectors, CAP list capacity,
L segments.
"""

from __future__ import annotations

import functools

import warp as wp

from agcp_mj.lidar.geometry import GEOM_MESH, primitive_normal, ray_plane, ray_primitive

# -O3 and fast math: faster scans on the CPU; results stay within the 1 mm tolerance against mj_ray.
wp.set_module_options({"optimization_level": 3, "fast_math": True})

NO_HIT = wp.constant(-1)
CLASS_NONE = wp.constant(0)
CLASS_STATIC = wp.constant(1)
CLASS_DYNAMIC = wp.constant(2)


@wp.struct
class Scene:
    """Geometry of the model (constants) and the geom poses of every world."""

    bvh_id: wp.uint64  # grouped BVH over the world AABBs of the non-plane geoms (group = world)
    bvh_geom: wp.array(dtype=int)  # [G] model geom id of each BVH item
    plane_geom: wp.array(dtype=int)  # [P] enabled plane geoms
    geom_type: wp.array(dtype=int)  # [ngeom] mjtGeom
    geom_size: wp.array(dtype=wp.vec3)  # [ngeom]
    geom_dataid: wp.array(dtype=int)  # [ngeom] mesh id for meshes
    geom_root: wp.array(dtype=int)  # [ngeom] root body
    geom_body: wp.array(dtype=int)  # [ngeom] body
    geom_static: wp.array(dtype=int)  # [ngeom] 1 for static structure (welded to the world, not a vehicle)
    geom_reflectivity: wp.array(dtype=float)  # [ngeom]
    mesh_ids: wp.array(dtype=wp.uint64)  # [nmesh] wp.Mesh ids (geom frame vertices)
    world_root: wp.array(dtype=int)  # [B] BVH group root of each world
    geom_xpos: wp.array(dtype=wp.vec3, ndim=2)  # [B, ngeom]
    geom_xmat: wp.array(dtype=wp.mat33, ndim=2)  # [B, ngeom]


@wp.struct
class Hit:
    dist: float
    geom: int
    normal: wp.vec3  # world frame


@wp.kernel
def geom_bounds(
    scene: Scene,
    geom_aabb: wp.array(dtype=wp.vec3, ndim=2),  # [ngeom, 2] local box centre, half size
    lower_out: wp.array(dtype=wp.vec3),  # [B * G]
    upper_out: wp.array(dtype=wp.vec3),  # [B * G]
):
    world, item = wp.tid()
    g = scene.bvh_geom[item]
    rot = scene.geom_xmat[world, g]
    center = scene.geom_xpos[world, g] + rot * geom_aabb[g, 0]
    half = geom_aabb[g, 1]
    ext = wp.vec3(0.0, 0.0, 0.0)  # half extents of the rotated box: |R| h
    for i in range(3):
        ext[i] = wp.abs(rot[i, 0]) * half[0] + wp.abs(rot[i, 1]) * half[1] + wp.abs(rot[i, 2]) * half[2]
    k = world * scene.bvh_geom.shape[0] + item
    lower_out[k] = center - ext
    upper_out[k] = center + ext


@wp.func
def quat_wxyz_to_mat(q: wp.vec4) -> wp.mat33:
    w = q[0]
    x = q[1]
    y = q[2]
    z = q[3]
    return wp.mat33(
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )  # fmt: skip


@wp.func
def test_primitive(scene: Scene, hit: Hit, g: int, world: int, origin: wp.vec3, direction: wp.vec3) -> Hit:
    """``hit`` updated with primitive geom ``g`` if the ray meets it before ``hit.dist`` (normal not set)."""
    rot = scene.geom_xmat[world, g]
    t = ray_primitive(
        scene.geom_type[g], wp.transpose(rot) * (origin - scene.geom_xpos[world, g]), wp.transpose(rot) * direction,
        scene.geom_size[g],
    )  # fmt: skip
    out = hit
    if t >= 0.0 and t < hit.dist:
        out.dist = t
        out.geom = g
    return out


@wp.func
def test_geom(scene: Scene, hit: Hit, g: int, world: int, origin: wp.vec3, direction: wp.vec3) -> Hit:
    """``test_primitive`` for any geom: meshes through their ``wp.Mesh`` BVH, which gives their normal."""
    if scene.geom_type[g] != GEOM_MESH:
        return test_primitive(scene, hit, g, world, origin, direction)
    rot = scene.geom_xmat[world, g]
    t = float(0.0)
    u = float(0.0)
    v = float(0.0)
    sign = float(0.0)
    n = wp.vec3()
    face = int(0)
    mesh = scene.mesh_ids[scene.geom_dataid[g]]
    local_p = wp.transpose(rot) * (origin - scene.geom_xpos[world, g])
    out = hit
    if wp.mesh_query_ray(mesh, local_p, wp.transpose(rot) * direction, hit.dist, t, u, v, sign, n, face):
        out.dist = t
        out.geom = g
        out.normal = rot * wp.normalize(n)
    return out


@wp.func
def hit_planes(scene: Scene, world: int, origin: wp.vec3, direction: wp.vec3, max_dist: float) -> Hit:
    """Closest plane hit: planes are tested first, the ground then bounds every later search."""
    hit = Hit()
    hit.dist = max_dist
    hit.geom = NO_HIT
    hit.normal = wp.vec3(0.0, 0.0, 1.0)
    for k in range(scene.plane_geom.shape[0]):
        g = scene.plane_geom[k]
        rot = scene.geom_xmat[world, g]
        local_p = wp.transpose(rot) * (origin - scene.geom_xpos[world, g])
        t = ray_plane(local_p, wp.transpose(rot) * direction, scene.geom_size[g])
        if t >= 0.0 and t < hit.dist:
            hit.dist = t
            hit.geom = g
    return hit


@wp.func
def hit_bvh(
    scene: Scene,
    hit: Hit,
    world: int,
    origin: wp.vec3,
    direction: wp.vec3,
    exclude_a: int,
    exclude_b: int,
    static_only: int,
) -> Hit:
    """Closest hit through the world's BVH, pruned by the best distance so far; geoms whose root body is
    excluded are skipped, and with ``static_only`` every geom that is not static structure."""
    out = hit
    ngeom = scene.bvh_geom.shape[0]
    if ngeom == 0:
        return out
    query = wp.bvh_query_ray(scene.bvh_id, origin, direction, scene.world_root[world])
    item = int(0)
    while wp.bvh_query_next(query, item, out.dist):
        g = scene.bvh_geom[item - world * ngeom]
        r = scene.geom_root[g]
        if r != exclude_a and r != exclude_b and (static_only == 0 or scene.geom_static[g] != 0):
            out = test_geom(scene, out, g, world, origin, direction)
    return out


@wp.func
def with_normal(scene: Scene, hit: Hit, world: int, origin: wp.vec3, direction: wp.vec3) -> Hit:
    """The world-frame surface normal of a primitive hit (meshes carry theirs from the query)."""
    out = hit
    if hit.geom != NO_HIT and scene.geom_type[hit.geom] != GEOM_MESH:
        g = hit.geom
        rot = scene.geom_xmat[world, g]
        q = wp.transpose(rot) * (origin + hit.dist * direction - scene.geom_xpos[world, g])
        out.normal = rot * primitive_normal(scene.geom_type[g], q, scene.geom_size[g])
    return out


@wp.kernel
def sensor_candidates(
    scene: Scene,
    geom_aabb: wp.array(dtype=wp.vec3, ndim=2),  # [ngeom, 2]
    max_range: wp.array(dtype=float),  # [S]
    sensor_pose_in: wp.array(dtype=float, ndim=3),  # [B, S, 7]
    sensor_exclude_in: wp.array(dtype=int, ndim=2),  # [B, S]
    near_out: wp.array(dtype=float, ndim=3),  # [B, S, G] nearest possible hit distance, inf: not a candidate
    az_out: wp.array(dtype=wp.vec2, ndim=3),  # [B, S, G] azimuth interval (rad, sensor frame), may wrap
    el_out: wp.array(dtype=wp.vec2, ndim=3),  # [B, S, G] sin of the elevation interval
):
    """The angular footprint, in each sensor's frame, of every geom's bounding sphere (conservative)."""
    world, sensor, item = wp.tid()
    g = scene.bvh_geom[item]
    rot = scene.geom_xmat[world, g]
    center = scene.geom_xpos[world, g] + rot * geom_aabb[g, 0]
    radius = wp.length(geom_aabb[g, 1])
    pose = sensor_pose_in[world, sensor]
    srot = quat_wxyz_to_mat(wp.vec4(pose[3], pose[4], pose[5], pose[6]))
    u = wp.transpose(srot) * (center - wp.vec3(pose[0], pose[1], pose[2]))
    dist = wp.length(u)
    near = wp.max(dist - radius, 0.0)
    if scene.geom_root[g] == sensor_exclude_in[world, sensor] or near > max_range[sensor]:
        near_out[world, sensor, item] = wp.inf
        return
    near_out[world, sensor, item] = near
    if dist <= radius:  # the sensor is inside the bounding sphere: every direction
        az_out[world, sensor, item] = wp.vec2(-10.0, 10.0)
        el_out[world, sensor, item] = wp.vec2(-2.0, 2.0)
        return
    alpha = wp.asin(wp.min(radius / dist, 1.0))
    theta = wp.asin(wp.clamp(u[2] / dist, -1.0, 1.0))
    lo = wp.sin(wp.max(theta - alpha, -0.5 * wp.pi))
    hi = wp.sin(wp.min(theta + alpha, 0.5 * wp.pi))
    el_out[world, sensor, item] = wp.vec2(lo, hi)
    phi = wp.atan2(u[1], u[0])
    if wp.cos(theta) <= wp.sin(alpha) + 1.0e-6:  # the cap reaches a pole: every azimuth
        az_out[world, sensor, item] = wp.vec2(-10.0, 10.0)
    else:
        half = wp.asin(wp.min(wp.sin(alpha) / wp.cos(theta), 1.0))
        az_out[world, sensor, item] = wp.vec2(phi - half, phi + half)


@wp.func
def _overlaps(lo: float, hi: float, s0: float, s1: float) -> bool:
    """Whether [lo, hi] meets the sector [s0, s1] (angles, with one wrap either way)."""
    two_pi = 2.0 * wp.pi
    return (
        (lo <= s1 and hi >= s0)
        or (lo - two_pi <= s1 and hi - two_pi >= s0)
        or (lo + two_pi <= s1 and hi + two_pi >= s0)
    )


@wp.kernel
def sector_lists(
    near_in: wp.array(dtype=float, ndim=3),  # [B, S, G]
    az_in: wp.array(dtype=wp.vec2, ndim=3),  # [B, S, G]
    el_in: wp.array(dtype=wp.vec2, ndim=3),  # [B, S, G]
    bvh_geom: wp.array(dtype=int),  # [G]
    list_geom_out: wp.array(dtype=int, ndim=4),  # [B, S, NA, CAP] model geom id, nearest first
    list_near_out: wp.array(dtype=float, ndim=4),  # [B, S, NA, CAP]
    list_el_out: wp.array(dtype=wp.vec2, ndim=4),  # [B, S, NA, CAP]
    list_count_out: wp.array(dtype=int, ndim=3),  # [B, S, NA]
    list_cutoff_out: wp.array(dtype=float, ndim=3),  # [B, S, NA] nearest distance of a dropped candidate
):
    """Per sensor and azimuth sector, the CAP candidate geoms of smallest nearest-possible distance, sorted.

    When more candidates meet the sector, the farthest are dropped and ``cutoff`` is the nearest possible
    distance of those dropped (inf when none was): a ray of the sector whose best hit lies beyond it is
    finished by the BVH."""
    world, sensor, sector = wp.tid()
    cap = list_geom_out.shape[3]
    width = 2.0 * wp.pi / float(list_count_out.shape[2])
    s0 = -wp.pi + width * float(sector)
    s1 = s0 + width
    count = int(0)
    cutoff = float(wp.inf)
    for item in range(near_in.shape[2]):
        near = near_in[world, sensor, item]
        if near == wp.inf:
            continue
        az = az_in[world, sensor, item]
        if not _overlaps(az[0], az[1], s0, s1):
            continue
        if count == cap:  # full: the new candidate or the list's farthest is dropped
            last = list_near_out[world, sensor, sector, cap - 1]
            if near >= last:
                cutoff = wp.min(cutoff, near)
                continue
            cutoff = wp.min(cutoff, last)
            count = cap - 1
        j = count  # insertion into the sorted list
        while j > 0 and list_near_out[world, sensor, sector, j - 1] > near:
            list_geom_out[world, sensor, sector, j] = list_geom_out[world, sensor, sector, j - 1]
            list_near_out[world, sensor, sector, j] = list_near_out[world, sensor, sector, j - 1]
            list_el_out[world, sensor, sector, j] = list_el_out[world, sensor, sector, j - 1]
            j -= 1
        list_geom_out[world, sensor, sector, j] = bvh_geom[item]
        list_near_out[world, sensor, sector, j] = near
        list_el_out[world, sensor, sector, j] = el_in[world, sensor, item]
        count += 1
    list_count_out[world, sensor, sector] = count
    list_cutoff_out[world, sensor, sector] = cutoff


@wp.struct
class Patterns:
    """Scan patterns: directions are formed in the kernel from these tables."""

    elevation: wp.array(dtype=wp.vec2, ndim=2)  # [npattern, max channels] (cos, sin) of elevation
    azimuth: wp.array(dtype=wp.vec2, ndim=2)  # [npattern, max steps] (cos, sin) of azimuth
    sector: wp.array(dtype=int, ndim=2)  # [npattern, max steps] azimuth sector of each step
    channels: wp.array(dtype=int)  # [npattern]
    steps: wp.array(dtype=int)  # [npattern] azimuth steps
    tile: wp.array(dtype=wp.vec2i)  # [npattern] (channels, steps) of the ray tile a thread block walks
    range: wp.array(dtype=wp.vec2)  # [npattern] (min, max) m
    of_sensor: wp.array(dtype=int)  # [S] pattern of each sensor


@wp.struct
class SectorLists:
    geom: wp.array(dtype=int, ndim=4)  # [B, S, NA, CAP]
    near: wp.array(dtype=float, ndim=4)  # [B, S, NA, CAP]
    el: wp.array(dtype=wp.vec2, ndim=4)  # [B, S, NA, CAP]
    count: wp.array(dtype=int, ndim=3)  # [B, S, NA]
    cutoff: wp.array(dtype=float, ndim=3)  # [B, S, NA]


@wp.struct
class Ray:
    """One thread's ray: where its result goes and where it points."""

    index: int  # output slot: channel * steps + step (a padding slot past the pattern's rays when invalid)
    valid: wp.bool  # the slot is one of the pattern's rays
    step: int
    origin: wp.vec3  # world frame
    d_s: wp.vec3  # direction, sensor frame
    d_w: wp.vec3  # direction, world frame
    range: wp.vec2  # (min, max) m


@wp.func
def make_ray(patterns: Patterns, pose: wp.array(dtype=float), sensor: int, thread: int, tiled: bool) -> Ray:
    """The ray of a thread. In row order thread r casts ray r; ``tiled``, threads walk the pattern in tiles of
    (channels x steps) rays, so that the threads of a warp share an azimuth sector and its candidate list."""
    pat = patterns.of_sensor[sensor]
    steps = patterns.steps[pat]
    ray = Ray()
    ray.valid = thread < patterns.channels[pat] * steps
    ray.index = thread
    if not ray.valid:
        return ray
    channel = thread / steps
    step = thread - channel * steps
    if tiled:
        tile = patterns.tile[pat]
        size = tile[0] * tile[1]
        t = thread / size
        w = thread - t * size
        per_row = steps / tile[1]
        row = t / per_row
        channel = row * tile[0] + w / tile[1]
        step = (t - row * per_row) * tile[1] + w % tile[1]
        ray.index = channel * steps + step
    ray.step = step
    el = patterns.elevation[pat, channel]
    az = patterns.azimuth[pat, step]
    ray.d_s = wp.vec3(el[0] * az[0], el[0] * az[1], el[1])
    ray.origin = wp.vec3(pose[0], pose[1], pose[2])
    ray.d_w = quat_wxyz_to_mat(wp.vec4(pose[3], pose[4], pose[5], pose[6])) * ray.d_s
    ray.range = patterns.range[pat]
    return ray


@wp.func
def add_noise(hit: Hit, key: int, noise_std: float, dropout: float, seed: int) -> Hit:
    """Gaussian range noise and dropout (``geom = NO_HIT``), drawn from ``seed`` and the ray's ``key``."""
    out = hit
    if hit.geom != NO_HIT and (noise_std > 0.0 or dropout > 0.0):
        state = wp.rand_init(seed, key)
        if noise_std > 0.0:
            out.dist = hit.dist + noise_std * wp.randn(state)
        if dropout > 0.0 and wp.randf(state) < dropout:
            out.geom = NO_HIT
    return out


@wp.func
def write_ray(
    scene: Scene,
    ray: Ray,
    hit: Hit,
    world: int,
    sensor: int,
    world_frame: int,
    points_out: wp.array(dtype=wp.vec4, ndim=3),
    dist_out: wp.array(dtype=float, ndim=3),
    geom_out: wp.array(dtype=int, ndim=3),
    body_out: wp.array(dtype=int, ndim=3),
    valid_out: wp.array(dtype=wp.bool, ndim=3),
):
    """The range window, intensity and the point of a ray's final hit (world-frame normal set); writes the
    ray's outputs."""
    dist = float(-1.0)
    geom = NO_HIT
    p_out = wp.vec4(0.0, 0.0, 0.0, 0.0)
    valid = ray.valid and hit.geom != NO_HIT and hit.dist >= ray.range[0]
    if valid:
        dist = hit.dist
        geom = hit.geom
        intensity = scene.geom_reflectivity[geom] * wp.abs(wp.dot(hit.normal, ray.d_w))
        if world_frame != 0:
            q = ray.origin + dist * ray.d_w
            p_out = wp.vec4(q[0], q[1], q[2], intensity)
        else:
            p_out = wp.vec4(dist * ray.d_s[0], dist * ray.d_s[1], dist * ray.d_s[2], intensity)
    points_out[world, sensor, ray.index] = p_out
    dist_out[world, sensor, ray.index] = dist
    geom_out[world, sensor, ray.index] = geom
    body_out[world, sensor, ray.index] = wp.where(geom == NO_HIT, NO_HIT, scene.geom_body[wp.max(geom, 0)])
    valid_out[world, sensor, ray.index] = valid


@wp.func
def noise_key(world: int, sensor: int, index: int, out: wp.array(dtype=float, ndim=3)) -> int:
    return (world * out.shape[1] + sensor) * out.shape[2] + index


UNFINISHED = wp.constant(-2.0)  # dist_out of a sector-scan ray that the BVH scan must finish


@wp.kernel(enable_backward=False)
def scan_bvh(
    scene: Scene,
    patterns: Patterns,
    sensor_pose_in: wp.array(dtype=float, ndim=3),  # [B, S, 7] pos, quat wxyz (world frame)
    sensor_exclude_in: wp.array(dtype=int, ndim=2),  # [B, S] root body that the sensor does not see
    unfinished_only: int,  # 1: only the rays a sector scan left UNFINISHED
    world_frame: int,
    noise_std: float,
    dropout: float,
    seed: int,
    points_out: wp.array(dtype=wp.vec4, ndim=3),  # [B, S, R] x, y, z, intensity
    dist_out: wp.array(dtype=float, ndim=3),  # [B, S, R] range, -1 where invalid
    geom_out: wp.array(dtype=int, ndim=3),  # [B, S, R] -1 where invalid
    body_out: wp.array(dtype=int, ndim=3),  # [B, S, R] -1 where invalid
    valid_out: wp.array(dtype=wp.bool, ndim=3),  # [B, S, R]
):
    """Every ray through the world's BVH (``accel="bvh"``), or the few a sector scan could not finish."""
    world, sensor, thread = wp.tid()
    if unfinished_only != 0 and dist_out[world, sensor, thread] != UNFINISHED:
        return
    ray = make_ray(patterns, sensor_pose_in[world, sensor], sensor, thread, unfinished_only == 0)
    hit = Hit()
    hit.geom = NO_HIT
    if ray.valid:
        exclude = sensor_exclude_in[world, sensor]
        hit = hit_planes(scene, world, ray.origin, ray.d_w, ray.range[1])
        hit = hit_bvh(scene, hit, world, ray.origin, ray.d_w, exclude, exclude, 0)
        hit = with_normal(scene, hit, world, ray.origin, ray.d_w)
        hit = add_noise(hit, noise_key(world, sensor, ray.index, dist_out), noise_std, dropout, seed)
    write_ray(scene, ray, hit, world, sensor, world_frame, points_out, dist_out, geom_out, body_out, valid_out)


@functools.cache
def scan_sectors(meshes: bool, noise: bool, max_registers: int = 0) -> wp.Kernel:
    """The sector-list scan (``accel="sectors"``), compiled without the mesh code when the scene has no
    meshes and without the noise code when there is no noise: fewer registers per thread, more threads in
    flight on a GPU (``max_registers`` > 0 caps them on CUDA). A ray whose best hit lies beyond its sector's
    cutoff is left UNFINISHED for ``scan_bvh``."""
    test = test_geom if meshes else test_primitive

    @wp.kernel(enable_backward=False, module="unique", cuda_max_registers=max_registers or None)
    def scan(
        scene: Scene,
        patterns: Patterns,
        lists: SectorLists,
        sensor_pose_in: wp.array(dtype=float, ndim=3),  # [B, S, 7]
        world_frame: int,
        noise_std: float,
        dropout: float,
        seed: int,
        points_out: wp.array(dtype=wp.vec4, ndim=3),  # [B, S, R]
        dist_out: wp.array(dtype=float, ndim=3),
        geom_out: wp.array(dtype=int, ndim=3),
        body_out: wp.array(dtype=int, ndim=3),
        valid_out: wp.array(dtype=wp.bool, ndim=3),
    ):
        world, sensor, thread = wp.tid()
        ray = make_ray(patterns, sensor_pose_in[world, sensor], sensor, thread, True)
        hit = Hit()
        hit.geom = NO_HIT
        if ray.valid:
            hit = hit_planes(scene, world, ray.origin, ray.d_w, ray.range[1])
            sector = patterns.sector[patterns.of_sensor[sensor], ray.step]
            for j in range(lists.count[world, sensor, sector]):
                if lists.near[world, sensor, sector, j] >= hit.dist:
                    break
                el_range = lists.el[world, sensor, sector, j]
                if ray.d_s[2] >= el_range[0] and ray.d_s[2] <= el_range[1]:
                    hit = wp.static(test)(scene, hit, lists.geom[world, sensor, sector, j], world, ray.origin, ray.d_w)
            if hit.dist > lists.cutoff[world, sensor, sector]:
                dist_out[world, sensor, ray.index] = UNFINISHED
                return
            hit = with_normal(scene, hit, world, ray.origin, ray.d_w)
            if wp.static(noise):
                hit = add_noise(hit, noise_key(world, sensor, ray.index, dist_out), noise_std, dropout, seed)
        write_ray(scene, ray, hit, world, sensor, world_frame, points_out, dist_out, geom_out, body_out, valid_out)

    return scan


@wp.kernel
def segments(
    scene: Scene,
    start_in: wp.array(dtype=wp.vec3, ndim=2),  # [B, L]
    end_in: wp.array(dtype=wp.vec3, ndim=2),  # [B, L]
    exclude_in: wp.array(dtype=wp.vec2i, ndim=2),  # [B, L] root bodies of the two ends
    static_only: int,  # 1: only static structure blocks
    dist_out: wp.array(dtype=float, ndim=2),  # [B, L] distance to the first blocker, -1 for none
    geom_out: wp.array(dtype=int, ndim=2),
    body_out: wp.array(dtype=int, ndim=2),
    class_out: wp.array(dtype=int, ndim=2),  # 0 clear, 1 static structure, 2 vehicle / agent
):
    world, seg = wp.tid()
    a = start_in[world, seg]
    d = end_in[world, seg] - a
    length = wp.length(d)
    dist = float(-1.0)
    geom = NO_HIT
    cls = CLASS_NONE
    if length > 0.0:
        ex = exclude_in[world, seg]
        direction = d / length
        hit = hit_planes(scene, world, a, direction, length)
        hit = hit_bvh(scene, hit, world, a, direction, ex[0], ex[1], static_only)
        if hit.geom != NO_HIT and hit.dist < length:
            dist = hit.dist
            geom = hit.geom
            cls = wp.where(scene.geom_static[geom] != 0, CLASS_STATIC, CLASS_DYNAMIC)
    dist_out[world, seg] = dist
    geom_out[world, seg] = geom
    body_out[world, seg] = wp.where(geom == NO_HIT, NO_HIT, scene.geom_body[wp.max(geom, 0)])
    class_out[world, seg] = cls
