"""Receivers that lie inside solids (issue: hardening).

A receiver placed inside a building (a grid laid over a town puts many there) gets no light,
and would count as 0 lx and as full shade hours, which makes a shadow-hours map wrong. The rule:
a receiver is *inside* when the GL passes found it fully enclosed (no sky element and no part
of the sun disc visible) and an independent CPU ray cast confirms that it lies inside a
solid along each of the five axis rays +-x, +-y and +z (not -z: the ground under a building
is met from its front): counting the surfaces each ray meets in order, +1 for one it leaves a
solid through (seen from behind: the normal points along the ray) and -1 for one it enters
one through, the count becomes positive (`behind_every_axis_surface`). That is the inside of
closed meshes with outward-facing triangles, as trimesh's primitives, the generated town and
well-formed models have, overlapping or not. A receiver under an open canopy or a bridge deck
meets the deck's underside from the front and stays a receiver; a mesh with flipped windings
is not recognised (its receivers count as shade, as before). Frame: world, metres.
"""
from __future__ import annotations

import numpy as np

#: The axis rays of the test (axis, sign).
RAYS = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0))

def behind_every_axis_surface(vertices, triangles, points) -> np.ndarray:
    """(n,) bool: each of `points` (n, 3) lies inside the solids by the module's rule: along
    each of the five axis rays +-x, +-y, +z, counting the triangles met in order of distance,
    +1 for one seen from behind (leaving a solid) and -1 for one seen from the front (entering
    one), the count becomes positive somewhere. From outside, every solid is entered before it
    is left, so the count never does; overlapping closed meshes (the town's houses overlap,
    and each is walls plus a roof) and open surfaces met later (terrain) change nothing.
    Float64; candidates are the triangles whose bounding box the ray crosses."""
    points = np.asarray(points, float)
    out = np.zeros(len(points), bool)
    if len(points) == 0 or len(triangles) == 0:
        return out
    corners = np.asarray(vertices, float)[np.asarray(triangles)]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    for k, p in enumerate(points):
        inside = True
        for axis, sign in RAYS:
            u, v = [b for b in range(3) if b != axis]
            ahead = hi[:, axis] >= p[axis] if sign > 0 else lo[:, axis] <= p[axis]
            cand = np.nonzero((lo[:, u] <= p[u]) & (hi[:, u] >= p[u]) & (lo[:, v] <= p[v]) & (hi[:, v] >= p[v])
                              & ahead)[0]
            t, facing = _axis_hits(corners[cand], normals[cand], p, axis, u, v, sign)
            hit = np.isfinite(t) & (t > 1e-9)
            steps = np.sign(facing[hit])[np.argsort(t[hit], kind="stable")]
            if not (np.cumsum(steps) > 0).any():  # never more solids left than entered
                inside = False
                break
        out[k] = inside
    return out


def _axis_hits(corners, normals, p, axis, u, v, sign):
    """Distances t along the axis ray p + t sign e_axis to each triangle's plane where the ray
    passes through the triangle (inf elsewhere), and the normals' component along the ray."""
    a, b, c = (corners[:, i] - p for i in range(3))
    # 2-D edge functions of the origin against the triangle projected on the (u, v) plane.
    e0 = a[:, u] * b[:, v] - a[:, v] * b[:, u]
    e1 = b[:, u] * c[:, v] - b[:, v] * c[:, u]
    e2 = c[:, u] * a[:, v] - c[:, v] * a[:, u]
    within = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
    along = normals[:, axis] * sign
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (normals * a).sum(axis=1) / along
    t = np.where(within & (along != 0) & np.isfinite(t), t, np.inf)
    return t, along


def inside_solids(scene, points, enclosed_by_gl) -> np.ndarray:
    """(n,) bool: the receivers `points` (n, 3) inside a solid by the module's rule;
    `enclosed_by_gl` (n,) bool marks those the GL passes saw no sky and no sun from (only they
    are ray cast)."""
    points = np.asarray(points, float)
    out = np.zeros(len(points), bool)
    candidates = np.nonzero(np.asarray(enclosed_by_gl, bool))[0]
    if len(candidates):
        out[candidates] = behind_every_axis_surface(scene.vertices, scene.triangles, points[candidates])
    return out
