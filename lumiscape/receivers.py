"""Receivers that lie inside solids (issue: hardening).

A receiver placed inside a building (a grid laid over a town puts many there) gets no light,
and would count as 0 lx and as full shade hours, which makes a shadow-hours map wrong. The rule:
a receiver is *inside* when the GL passes found it fully enclosed (no sky element and no part
of the sun disc visible) and an independent CPU ray cast confirms it: every one of the 26
directions toward the faces, edges and corners of a cube about it meets a triangle within
`INSIDE_DISTANCE_M`. A receiver in a real, open courtyard or under a bridge has some direction
free and stays a receiver; one in a closed room of a model also counts as inside (no daylight
can reach it either way). Frame: world, metres.
"""
from __future__ import annotations

import numpy as np

#: How far (m) every direction must be hidden for a receiver to count as inside a solid:
#: larger than the buildings of a town, much smaller than an open street's view.
INSIDE_DISTANCE_M = 50.0

_CUBE = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)], float)
DIRECTIONS = _CUBE / np.linalg.norm(_CUBE, axis=1, keepdims=True)  # (26, 3) unit vectors


def enclosed_everywhere(vertices, triangles, points, distance=INSIDE_DISTANCE_M) -> np.ndarray:
    """(n,) bool: every one of `DIRECTIONS` from each of `points` (n, 3) meets one of the
    `triangles` within `distance` m (float64 Moller-Trumbore over the triangles whose bounding
    box reaches the cube of that size about the point)."""
    points = np.asarray(points, float)
    out = np.zeros(len(points), bool)
    if len(points) == 0 or len(triangles) == 0:
        return out
    corners = np.asarray(vertices, float)[np.asarray(triangles)]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    for k, p in enumerate(points):
        near = np.nonzero(((lo <= p + distance) & (hi >= p - distance)).all(axis=1))[0]
        if len(near) == 0:
            continue
        a = corners[near, 0] - p
        e1, e2 = corners[near, 1] - corners[near, 0], corners[near, 2] - corners[near, 0]
        d = DIRECTIONS[:, None, :]                     # (26, 1, 3) against (t, 3) triangles
        q = np.cross(d, e2[None])                      # (26, t, 3)
        det = (q * e1[None]).sum(-1)
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = -a                                         # origin - first corner, (t, 3)
        u = (q * s[None]).sum(-1) * inv
        r = np.cross(s, e1)                            # (t, 3): independent of the ray
        v = (d * r[None]).sum(-1) * inv
        t = (e2 * r).sum(-1)[None] * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t <= distance)
        out[k] = bool(hit.any(axis=1).all())
    return out


def inside_solids(scene, points, enclosed_by_gl) -> np.ndarray:
    """(n,) bool: the receivers `points` (n, 3) inside a solid by the module's rule;
    `enclosed_by_gl` (n,) bool marks those the GL passes saw no sky and no sun from (only they
    are ray cast)."""
    points = np.asarray(points, float)
    out = np.zeros(len(points), bool)
    candidates = np.nonzero(np.asarray(enclosed_by_gl, bool))[0]
    if len(candidates):
        out[candidates] = enclosed_everywhere(scene.vertices, scene.triangles, points[candidates])
    return out
