"""Ray-primitive intersections in the geom's local frame, mirroring MuJoCo's ``engine_ray.c``.

Each function takes the ray origin ``p`` and unit direction ``v`` in the geom frame and the geom's
``size``; it returns the distance to the first intersection at or beyond the origin, or -1 for none. As in
``mj_ray``, a ray that starts inside a solid primitive hits its far side, a plane is hit only from its front
(+z) side, and a plane with positive size is bounded to that rectangle.
"""

from __future__ import annotations

import warp as wp

MINVAL = 1.0e-12

# MuJoCo's mjtGeom values.
GEOM_PLANE = wp.constant(0)
GEOM_HFIELD = wp.constant(1)
GEOM_SPHERE = wp.constant(2)
GEOM_CAPSULE = wp.constant(3)
GEOM_ELLIPSOID = wp.constant(4)
GEOM_CYLINDER = wp.constant(5)
GEOM_BOX = wp.constant(6)
GEOM_MESH = wp.constant(7)


@wp.func
def smallest_root(a: float, b: float, c: float) -> float:
    """Smallest non-negative root of a x^2 + 2 b x + c = 0, or -1."""
    det = b * b - a * c
    if det < MINVAL:
        return -1.0
    det = wp.sqrt(det)
    x0 = (-b - det) / a
    if x0 >= 0.0:
        return x0
    x1 = (-b + det) / a
    if x1 >= 0.0:
        return x1
    return -1.0


@wp.func
def ray_plane(p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    if v[2] > -MINVAL:  # pointing away from the front face
        return -1.0
    x = -p[2] / v[2]
    if x < 0.0:
        return -1.0
    p0 = p[0] + x * v[0]
    p1 = p[1] + x * v[1]
    if (size[0] <= 0.0 or wp.abs(p0) <= size[0]) and (size[1] <= 0.0 or wp.abs(p1) <= size[1]):
        return x
    return -1.0


@wp.func
def ray_sphere(p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    return smallest_root(wp.dot(v, v), wp.dot(v, p), wp.dot(p, p) - size[0] * size[0])


@wp.func
def _take(x: float, sol: float) -> float:
    if sol >= 0.0 and (x < 0.0 or sol < x):
        return sol
    return x


@wp.func
def _quad_roots(a: float, b: float, c: float) -> wp.vec2:
    det = b * b - a * c
    if det < MINVAL:
        return wp.vec2(-1.0, -1.0)
    det = wp.sqrt(det)
    return wp.vec2((-b - det) / a, (-b + det) / a)


@wp.func
def ray_capsule(p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    r = size[0]
    h = size[1]
    x = float(-1.0)
    # cylindrical side, between the flat sides
    a = v[0] * v[0] + v[1] * v[1]
    if a > MINVAL:
        sol = smallest_root(a, v[0] * p[0] + v[1] * p[1], p[0] * p[0] + p[1] * p[1] - r * r)
        if sol >= 0.0 and wp.abs(p[2] + sol * v[2]) <= h:
            x = _take(x, sol)
    # hemispherical caps
    top = p - wp.vec3(0.0, 0.0, h)
    roots = _quad_roots(wp.dot(v, v), wp.dot(v, top), wp.dot(top, top) - r * r)
    for i in range(2):
        if roots[i] >= 0.0 and p[2] + roots[i] * v[2] >= h:
            x = _take(x, roots[i])
    bottom = p + wp.vec3(0.0, 0.0, h)
    roots = _quad_roots(wp.dot(v, v), wp.dot(v, bottom), wp.dot(bottom, bottom) - r * r)
    for i in range(2):
        if roots[i] >= 0.0 and p[2] + roots[i] * v[2] <= -h:
            x = _take(x, roots[i])
    return x


@wp.func
def ray_ellipsoid(p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    s = wp.vec3(1.0 / (size[0] * size[0]), 1.0 / (size[1] * size[1]), 1.0 / (size[2] * size[2]))
    a = s[0] * v[0] * v[0] + s[1] * v[1] * v[1] + s[2] * v[2] * v[2]
    b = s[0] * v[0] * p[0] + s[1] * v[1] * p[1] + s[2] * v[2] * p[2]
    c = s[0] * p[0] * p[0] + s[1] * p[1] * p[1] + s[2] * p[2] * p[2] - 1.0
    return smallest_root(a, b, c)


@wp.func
def ray_cylinder(p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    r = size[0]
    h = size[1]
    x = float(-1.0)
    if wp.abs(v[2]) > MINVAL:  # flat sides
        for k in range(2):
            side = float(2 * k - 1)
            sol = (side * h - p[2]) / v[2]
            if sol >= 0.0:
                p0 = p[0] + sol * v[0]
                p1 = p[1] + sol * v[1]
                if p0 * p0 + p1 * p1 <= r * r:
                    x = _take(x, sol)
    a = v[0] * v[0] + v[1] * v[1]
    if a > MINVAL:  # round side
        sol = smallest_root(a, v[0] * p[0] + v[1] * p[1], p[0] * p[0] + p[1] * p[1] - r * r)
        if sol >= 0.0 and wp.abs(p[2] + sol * v[2]) <= h:
            x = _take(x, sol)
    return x


@wp.func
def ray_box(p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    x = float(-1.0)
    for i in range(3):
        if wp.abs(v[i]) > MINVAL:
            i1 = (i + 1) % 3
            i2 = (i + 2) % 3
            for k in range(2):
                side = float(2 * k - 1)
                sol = (side * size[i] - p[i]) / v[i]
                inside = wp.abs(p[i1] + sol * v[i1]) <= size[i1] and wp.abs(p[i2] + sol * v[i2]) <= size[i2]
                if sol >= 0.0 and inside:
                    x = _take(x, sol)
    return x


@wp.func
def ray_primitive(geom_type: int, p: wp.vec3, v: wp.vec3, size: wp.vec3) -> float:
    """Dispatch on the geom type (meshes and heightfields are handled by the caller)."""
    if geom_type == GEOM_BOX:
        return ray_box(p, v, size)
    if geom_type == GEOM_CYLINDER:
        return ray_cylinder(p, v, size)
    if geom_type == GEOM_SPHERE:
        return ray_sphere(p, v, size)
    if geom_type == GEOM_CAPSULE:
        return ray_capsule(p, v, size)
    if geom_type == GEOM_ELLIPSOID:
        return ray_ellipsoid(p, v, size)
    if geom_type == GEOM_PLANE:
        return ray_plane(p, v, size)
    return -1.0


@wp.func
def primitive_normal(geom_type: int, q: wp.vec3, size: wp.vec3) -> wp.vec3:
    """Outward surface normal (geom frame) at a point ``q`` on the surface of a primitive."""
    if geom_type == GEOM_PLANE:
        return wp.vec3(0.0, 0.0, 1.0)
    if geom_type == GEOM_SPHERE:
        return wp.normalize(q)
    if geom_type == GEOM_ELLIPSOID:
        return wp.normalize(wp.cw_div(q, wp.cw_mul(size, size)))
    if geom_type == GEOM_BOX:
        # the face whose plane the point is closest to, relative to the half size
        rel = wp.vec3(wp.abs(q[0]) - size[0], wp.abs(q[1]) - size[1], wp.abs(q[2]) - size[2])
        axis = int(0)
        if rel[1] > rel[axis]:
            axis = 1
        if rel[2] > rel[axis]:
            axis = 2
        n = wp.vec3(0.0, 0.0, 0.0)
        n[axis] = wp.sign(q[axis])
        return n
    if geom_type == GEOM_CYLINDER:
        radial = wp.sqrt(q[0] * q[0] + q[1] * q[1])
        if wp.abs(wp.abs(q[2]) - size[1]) < wp.abs(radial - size[0]):
            return wp.vec3(0.0, 0.0, wp.sign(q[2]))
        return wp.normalize(wp.vec3(q[0], q[1], 0.0))
    if geom_type == GEOM_CAPSULE:
        c = wp.clamp(q[2], -size[1], size[1])
        return wp.normalize(q - wp.vec3(0.0, 0.0, c))
    return wp.vec3(0.0, 0.0, 1.0)
