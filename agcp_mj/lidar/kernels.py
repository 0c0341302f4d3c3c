"""Warp kernels of the caster: geom bounds for the BVH, LiDAR scans, segment queries.

Arrays are named by role: model constants first (``geom_*``, ``pattern_*``), then per-world state
(``*_in``), then outputs (``*_out``). Shapes are in the comments; B worlds, S sensors, R rays, G geoms
in the BVH (planes are handled separately, P of them), L segments.
"""

from __future__ import annotations

import warp as wp

from agcp_mj.lidar.geometry import GEOM_MESH, primitive_normal, ray_plane, ray_primitive

# -O3 and fast math: ~15 % faster scans on the CPU; results stay within the 1 mm tolerance against mj_ray.
wp.set_module_options({"optimization_level": 3, "fast_math": True})

NO_HIT = wp.constant(-1)
CLASS_NONE = wp.constant(0)
CLASS_STATIC = wp.constant(1)
CLASS_DYNAMIC = wp.constant(2)


@wp.kernel
def geom_bounds(
    bvh_geom: wp.array(dtype=int),  # [G] model geom id of each BVH item
    geom_aabb: wp.array(dtype=wp.vec3, ndim=2),  # [ngeom, 2] local box centre, half size
    geom_xpos_in: wp.array(dtype=wp.vec3, ndim=2),  # [B, ngeom]
    geom_xmat_in: wp.array(dtype=wp.mat33, ndim=2),  # [B, ngeom]
    lower_out: wp.array(dtype=wp.vec3),  # [B * G]
    upper_out: wp.array(dtype=wp.vec3),  # [B * G]
):
    world, item = wp.tid()
    g = bvh_geom[item]
    rot = geom_xmat_in[world, g]
    center = geom_xpos_in[world, g] + rot * geom_aabb[g, 0]
    half = geom_aabb[g, 1]
    # half extents of the rotated box: |R| h
    ext = wp.vec3(0.0, 0.0, 0.0)
    for i in range(3):
        ext[i] = wp.abs(rot[i, 0]) * half[0] + wp.abs(rot[i, 1]) * half[1] + wp.abs(rot[i, 2]) * half[2]
    k = world * bvh_geom.shape[0] + item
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


@wp.struct
class Hit:
    dist: float
    geom: int
    normal: wp.vec3  # world frame, for meshes (primitives get theirs after the search)


@wp.func
def test_geom(
    hit: Hit,
    g: int,
    geom_type: wp.array(dtype=int),
    geom_size: wp.array(dtype=wp.vec3),
    geom_dataid: wp.array(dtype=int),
    mesh_ids: wp.array(dtype=wp.uint64),
    geom_xpos: wp.array(dtype=wp.vec3, ndim=2),
    geom_xmat: wp.array(dtype=wp.mat33, ndim=2),
    world: int,
    origin: wp.vec3,
    direction: wp.vec3,
) -> Hit:
    """``hit`` updated with geom ``g`` if the ray meets it before ``hit.dist``."""
    rot = geom_xmat[world, g]
    local_p = wp.transpose(rot) * (origin - geom_xpos[world, g])
    local_v = wp.transpose(rot) * direction
    gt = geom_type[g]
    out = hit
    if gt == GEOM_MESH:
        t = float(0.0)
        u = float(0.0)
        v = float(0.0)
        sign = float(0.0)
        n = wp.vec3()
        face = int(0)
        if wp.mesh_query_ray(mesh_ids[geom_dataid[g]], local_p, local_v, hit.dist, t, u, v, sign, n, face):
            out.dist = t
            out.geom = g
            out.normal = rot * wp.normalize(n)
    else:
        t = ray_primitive(gt, local_p, local_v, geom_size[g])
        if t >= 0.0 and t < hit.dist:
            out.dist = t
            out.geom = g
    return out


@wp.func
def hit_planes(
    plane_geom: wp.array(dtype=int),
    geom_size: wp.array(dtype=wp.vec3),
    geom_xpos: wp.array(dtype=wp.vec3, ndim=2),
    geom_xmat: wp.array(dtype=wp.mat33, ndim=2),
    world: int,
    origin: wp.vec3,
    direction: wp.vec3,
    max_dist: float,
) -> Hit:
    """Closest plane hit: planes are tested first, the ground then bounds every later search."""
    hit = Hit()
    hit.dist = max_dist
    hit.geom = NO_HIT
    hit.normal = wp.vec3(0.0, 0.0, 1.0)
    for k in range(plane_geom.shape[0]):
        g = plane_geom[k]
        rot = geom_xmat[world, g]
        t = ray_plane(wp.transpose(rot) * (origin - geom_xpos[world, g]), wp.transpose(rot) * direction, geom_size[g])
        if t >= 0.0 and t < hit.dist:
            hit.dist = t
            hit.geom = g
    return hit


@wp.func
def hit_bvh(
    hit: Hit,
    bvh_id: wp.uint64,
    bvh_geom: wp.array(dtype=int),
    geom_type: wp.array(dtype=int),
    geom_size: wp.array(dtype=wp.vec3),
    geom_dataid: wp.array(dtype=int),
    geom_root: wp.array(dtype=int),
    mesh_ids: wp.array(dtype=wp.uint64),
    geom_xpos: wp.array(dtype=wp.vec3, ndim=2),
    geom_xmat: wp.array(dtype=wp.mat33, ndim=2),
    world: int,
    root: int,
    origin: wp.vec3,
    direction: wp.vec3,
    exclude_a: int,
    exclude_b: int,
    geom_static: wp.array(dtype=int),
    static_only: int,
) -> Hit:
    """Closest hit through the world's BVH, pruned by the best distance so far; geoms whose root body is
    excluded are skipped, and with ``static_only`` every geom not welded to the world."""
    out = hit
    ngeom = bvh_geom.shape[0]
    if ngeom == 0:
        return out
    query = wp.bvh_query_ray(bvh_id, origin, direction, root)
    item = int(0)
    while wp.bvh_query_next(query, item, out.dist):
        g = bvh_geom[item - world * ngeom]
        r = geom_root[g]
        if r != exclude_a and r != exclude_b and (static_only == 0 or geom_static[g] != 0):
            out = test_geom(
                out, g, geom_type, geom_size, geom_dataid, mesh_ids, geom_xpos, geom_xmat, world, origin, direction
            )
    return out


@wp.func
def with_normal(
    hit: Hit,
    geom_type: wp.array(dtype=int),
    geom_size: wp.array(dtype=wp.vec3),
    geom_xpos: wp.array(dtype=wp.vec3, ndim=2),
    geom_xmat: wp.array(dtype=wp.mat33, ndim=2),
    world: int,
    origin: wp.vec3,
    direction: wp.vec3,
) -> Hit:
    """The world-frame surface normal of a primitive hit (meshes carry theirs from the query)."""
    out = hit
    if hit.geom != NO_HIT and geom_type[hit.geom] != GEOM_MESH:
        g = hit.geom
        rot = geom_xmat[world, g]
        q = wp.transpose(rot) * (origin + hit.dist * direction - geom_xpos[world, g])
        out.normal = rot * primitive_normal(geom_type[g], q, geom_size[g])
    return out


@wp.kernel
def sensor_candidates(
    bvh_geom: wp.array(dtype=int),  # [G]
    geom_aabb: wp.array(dtype=wp.vec3, ndim=2),  # [ngeom, 2]
    geom_root: wp.array(dtype=int),  # [ngeom]
    pattern_range: wp.array(dtype=wp.vec2),  # [npattern]
    sensor_pattern: wp.array(dtype=int),  # [S]
    geom_xpos_in: wp.array(dtype=wp.vec3, ndim=2),  # [B, ngeom]
    geom_xmat_in: wp.array(dtype=wp.mat33, ndim=2),  # [B, ngeom]
    sensor_pose_in: wp.array(dtype=float, ndim=3),  # [B, S, 7]
    sensor_exclude_in: wp.array(dtype=int, ndim=2),  # [B, S]
    near_out: wp.array(dtype=float, ndim=3),  # [B, S, G] nearest possible hit distance, inf: not a candidate
    az_out: wp.array(dtype=wp.vec2, ndim=3),  # [B, S, G] azimuth interval (rad, sensor frame), may wrap
    el_out: wp.array(dtype=wp.vec2, ndim=3),  # [B, S, G] sin of the elevation interval
):
    """The angular footprint, in each sensor's frame, of every geom's bounding sphere (conservative)."""
    world, sensor, item = wp.tid()
    g = bvh_geom[item]
    rot = geom_xmat_in[world, g]
    center = geom_xpos_in[world, g] + rot * geom_aabb[g, 0]
    radius = wp.length(geom_aabb[g, 1])
    pose = sensor_pose_in[world, sensor]
    srot = quat_wxyz_to_mat(wp.vec4(pose[3], pose[4], pose[5], pose[6]))
    u = wp.transpose(srot) * (center - wp.vec3(pose[0], pose[1], pose[2]))
    dist = wp.length(u)
    near = wp.max(dist - radius, 0.0)
    if geom_root[g] == sensor_exclude_in[world, sensor] or near > pattern_range[sensor_pattern[sensor]][1]:
        near_out[world, sensor, item] = wp.inf
        return
    near_out[world, sensor, item] = near
    if dist <= radius:  # the sensor is inside the bounding sphere: every direction
        az_out[world, sensor, item] = wp.vec2(-10.0, 10.0)
        el_out[world, sensor, item] = wp.vec2(-2.0, 2.0)
        return
    alpha = wp.asin(wp.min(radius / dist, 1.0))
    theta = wp.asin(wp.clamp(u[2] / dist, -1.0, 1.0))
    el_out[world, sensor, item] = wp.vec2(
        wp.sin(wp.max(theta - alpha, -0.5 * wp.pi)), wp.sin(wp.min(theta + alpha, 0.5 * wp.pi))
    )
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
    list_item_out: wp.array(dtype=int, ndim=4),  # [B, S, NA, CAP] BVH item, nearest first
    list_near_out: wp.array(dtype=float, ndim=4),  # [B, S, NA, CAP]
    list_el_out: wp.array(dtype=wp.vec2, ndim=4),  # [B, S, NA, CAP]
    list_count_out: wp.array(dtype=int, ndim=3),  # [B, S, NA]; -1: overflow, the sector's rays use the BVH
):
    """Per sensor and azimuth sector, the candidate geoms sorted by their nearest possible distance."""
    world, sensor, sector = wp.tid()
    nsector = list_count_out.shape[2]
    cap = list_item_out.shape[3]
    width = 2.0 * wp.pi / float(nsector)
    s0 = -wp.pi + width * float(sector)
    s1 = s0 + width
    count = int(0)
    overflow = int(0)
    for item in range(near_in.shape[2]):
        near = near_in[world, sensor, item]
        if near == wp.inf:
            continue
        az = az_in[world, sensor, item]
        if not _overlaps(az[0], az[1], s0, s1):
            continue
        if count == cap:
            overflow = 1
            break
        # insertion into the sorted list
        j = count
        while j > 0 and list_near_out[world, sensor, sector, j - 1] > near:
            list_item_out[world, sensor, sector, j] = list_item_out[world, sensor, sector, j - 1]
            list_near_out[world, sensor, sector, j] = list_near_out[world, sensor, sector, j - 1]
            list_el_out[world, sensor, sector, j] = list_el_out[world, sensor, sector, j - 1]
            j -= 1
        list_item_out[world, sensor, sector, j] = item
        list_near_out[world, sensor, sector, j] = near
        list_el_out[world, sensor, sector, j] = el_in[world, sensor, item]
        count += 1
    list_count_out[world, sensor, sector] = wp.where(overflow != 0, -1, count)


@wp.func
def closest_hit(
    bvh_id: wp.uint64,
    bvh_geom: wp.array(dtype=int),
    plane_geom: wp.array(dtype=int),
    geom_type: wp.array(dtype=int),
    geom_size: wp.array(dtype=wp.vec3),
    geom_dataid: wp.array(dtype=int),
    geom_root: wp.array(dtype=int),
    mesh_ids: wp.array(dtype=wp.uint64),
    geom_xpos: wp.array(dtype=wp.vec3, ndim=2),
    geom_xmat: wp.array(dtype=wp.mat33, ndim=2),
    world: int,
    root: int,
    origin: wp.vec3,
    direction: wp.vec3,
    max_dist: float,
    exclude_a: int,
    exclude_b: int,
    geom_static: wp.array(dtype=int),
    static_only: int,
) -> Hit:
    """Closest geom along a ray within ``max_dist`` (planes, then the BVH), with its surface normal."""
    hit = hit_planes(plane_geom, geom_size, geom_xpos, geom_xmat, world, origin, direction, max_dist)
    hit = hit_bvh(
        hit,
        bvh_id,
        bvh_geom,
        geom_type,
        geom_size,
        geom_dataid,
        geom_root,
        mesh_ids,
        geom_xpos,
        geom_xmat,
        world,
        root,
        origin,
        direction,
        exclude_a,
        exclude_b,
        geom_static,
        static_only,
    )
    return with_normal(hit, geom_type, geom_size, geom_xpos, geom_xmat, world, origin, direction)


@wp.kernel
def scan(
    # model constants
    bvh_id: wp.uint64,
    bvh_geom: wp.array(dtype=int),  # [G]
    plane_geom: wp.array(dtype=int),  # [P]
    geom_type: wp.array(dtype=int),  # [ngeom]
    geom_size: wp.array(dtype=wp.vec3),  # [ngeom]
    geom_dataid: wp.array(dtype=int),  # [ngeom]
    geom_root: wp.array(dtype=int),  # [ngeom] root body of each geom
    geom_body: wp.array(dtype=int),  # [ngeom]
    geom_reflectivity: wp.array(dtype=float),  # [ngeom]
    mesh_ids: wp.array(dtype=wp.uint64),  # [nmesh]
    pattern_elevation: wp.array(dtype=wp.vec2, ndim=2),  # [npattern, max channels] (cos, sin) of elevation
    pattern_azimuth: wp.array(dtype=wp.vec2, ndim=2),  # [npattern, max steps] (cos, sin) of azimuth
    pattern_channels: wp.array(dtype=int),  # [npattern]
    pattern_steps: wp.array(dtype=int),  # [npattern] azimuth steps
    pattern_range: wp.array(dtype=wp.vec2),  # [npattern] (min, max) m
    sensor_pattern: wp.array(dtype=int),  # [S]
    pattern_sector: wp.array(dtype=int, ndim=2),  # [npattern, max steps] azimuth sector of each step
    # per world
    world_root: wp.array(dtype=int),  # [B] BVH group roots
    list_item: wp.array(dtype=int, ndim=4),  # [B, S, NA, CAP] per-sensor sector lists (use_sectors != 0)
    list_near: wp.array(dtype=float, ndim=4),
    list_el: wp.array(dtype=wp.vec2, ndim=4),
    list_count: wp.array(dtype=int, ndim=3),
    geom_xpos_in: wp.array(dtype=wp.vec3, ndim=2),  # [B, ngeom]
    geom_xmat_in: wp.array(dtype=wp.mat33, ndim=2),  # [B, ngeom]
    sensor_pose_in: wp.array(dtype=float, ndim=3),  # [B, S, 7] pos, quat wxyz (world frame)
    sensor_exclude_in: wp.array(dtype=int, ndim=2),  # [B, S] root body that the sensor does not see
    # options
    use_sectors: int,
    world_frame: int,
    noise_std: float,
    dropout: float,
    seed: int,
    # outputs
    points_out: wp.array(dtype=wp.vec4, ndim=3),  # [B, S, R] x, y, z, intensity
    dist_out: wp.array(dtype=float, ndim=3),  # [B, S, R] range, -1 where invalid
    geom_out: wp.array(dtype=int, ndim=3),  # [B, S, R] -1 where invalid
    body_out: wp.array(dtype=int, ndim=3),  # [B, S, R] -1 where invalid
    valid_out: wp.array(dtype=wp.bool, ndim=3),  # [B, S, R]
):
    world, sensor, ray = wp.tid()
    pat = sensor_pattern[sensor]
    steps = pattern_steps[pat]
    channel = ray / steps
    valid = channel < pattern_channels[pat]
    dist = float(-1.0)
    geom = NO_HIT
    p_out = wp.vec4(0.0, 0.0, 0.0, 0.0)
    if valid:
        el = pattern_elevation[pat, channel]
        az = pattern_azimuth[pat, ray - channel * steps]
        d_s = wp.vec3(el[0] * az[0], el[0] * az[1], el[1])
        pose = sensor_pose_in[world, sensor]
        origin = wp.vec3(pose[0], pose[1], pose[2])
        rot = quat_wxyz_to_mat(wp.vec4(pose[3], pose[4], pose[5], pose[6]))
        d_w = rot * d_s
        rng = pattern_range[pat]
        exclude = sensor_exclude_in[world, sensor]
        hit = hit_planes(plane_geom, geom_size, geom_xpos_in, geom_xmat_in, world, origin, d_w, rng[1])
        count = int(-1)
        sector = int(0)
        if use_sectors != 0:
            sector = pattern_sector[pat, ray - channel * steps]
            count = list_count[world, sensor, sector]
        if count < 0:
            hit = hit_bvh(
                hit,
                bvh_id,
                bvh_geom,
                geom_type,
                geom_size,
                geom_dataid,
                geom_root,
                mesh_ids,
                geom_xpos_in,
                geom_xmat_in,
                world,
                world_root[world],
                origin,
                d_w,
                exclude,
                exclude,
                geom_root,
                0,
            )
        else:
            for j in range(count):
                if list_near[world, sensor, sector, j] >= hit.dist:
                    break
                el_range = list_el[world, sensor, sector, j]
                if d_s[2] >= el_range[0] and d_s[2] <= el_range[1]:
                    hit = test_geom(
                        hit,
                        bvh_geom[list_item[world, sensor, sector, j]],
                        geom_type,
                        geom_size,
                        geom_dataid,
                        mesh_ids,
                        geom_xpos_in,
                        geom_xmat_in,
                        world,
                        origin,
                        d_w,
                    )
        hit = with_normal(hit, geom_type, geom_size, geom_xpos_in, geom_xmat_in, world, origin, d_w)
        dist = hit.dist
        geom = hit.geom
        if noise_std > 0.0 or dropout > 0.0:
            state = wp.rand_init(seed, (world * sensor_exclude_in.shape[1] + sensor) * points_out.shape[2] + ray)
            if noise_std > 0.0:
                dist = dist + noise_std * wp.randn(state)
            if dropout > 0.0 and wp.randf(state) < dropout:
                geom = NO_HIT
        valid = geom != NO_HIT and dist >= rng[0]
        if valid:
            intensity = geom_reflectivity[geom] * wp.abs(wp.dot(hit.normal, d_w))
            if world_frame != 0:
                q = origin + dist * d_w
                p_out = wp.vec4(q[0], q[1], q[2], intensity)
            else:
                p_out = wp.vec4(dist * d_s[0], dist * d_s[1], dist * d_s[2], intensity)
        else:
            dist = float(-1.0)
            geom = NO_HIT
    points_out[world, sensor, ray] = p_out
    dist_out[world, sensor, ray] = dist
    geom_out[world, sensor, ray] = geom
    body_out[world, sensor, ray] = wp.where(geom == NO_HIT, NO_HIT, geom_body[wp.max(geom, 0)])
    valid_out[world, sensor, ray] = valid


@wp.kernel
def segments(
    bvh_id: wp.uint64,
    bvh_geom: wp.array(dtype=int),
    plane_geom: wp.array(dtype=int),
    geom_type: wp.array(dtype=int),
    geom_size: wp.array(dtype=wp.vec3),
    geom_dataid: wp.array(dtype=int),
    geom_root: wp.array(dtype=int),
    geom_body: wp.array(dtype=int),
    geom_static: wp.array(dtype=int),  # [ngeom] 1 where the geom's body is welded to the world
    mesh_ids: wp.array(dtype=wp.uint64),
    world_root: wp.array(dtype=int),
    geom_xpos_in: wp.array(dtype=wp.vec3, ndim=2),
    geom_xmat_in: wp.array(dtype=wp.mat33, ndim=2),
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
        hit = closest_hit(
            bvh_id,
            bvh_geom,
            plane_geom,
            geom_type,
            geom_size,
            geom_dataid,
            geom_root,
            mesh_ids,
            geom_xpos_in,
            geom_xmat_in,
            world,
            world_root[world],
            a,
            d / length,
            length,
            ex[0],
            ex[1],
            geom_static,
            static_only,
        )
        if hit.geom != NO_HIT and hit.dist < length:
            dist = hit.dist
            geom = hit.geom
            cls = wp.where(geom_static[geom] != 0, CLASS_STATIC, CLASS_DYNAMIC)
    dist_out[world, seg] = dist
    geom_out[world, seg] = geom
    body_out[world, seg] = wp.where(geom == NO_HIT, NO_HIT, geom_body[wp.max(geom, 0)])
    class_out[world, seg] = cls
