"""Exact spherical measures of planar polygons seen from the origin.

Vectorised over polygons. Used by the receiving parallelepiped (paper §3) for exact element
solid angles (so that the box sums to 4 pi sr) and for the cosine moments of elements
clipped at the horizon.

- Solid angle of a planar rectangle: closed form (e.g. Van Oosterom & Strackee 1983,
  applied to the rectangle's corners).
- Solid angle of a triangle: Van Oosterom & Strackee (1983), IEEE Trans. Biomed. Eng. 30(2).
- Cosine moment ``M = integral of d d(omega)`` over a polygon (sr, a vector): Lambert's
  contour formula, ``M = 1/2 sum_edges theta_e n_e`` with ``theta_e`` the angle an edge
  subtends and ``n_e`` the unit normal of the plane through the origin and that edge
  (Arvo 1995, "Applications of irradiance tensors"). For a receiver normal ``n``,
  ``n . M`` is the cosine-weighted solid angle when the polygon lies in front of it.
"""
from __future__ import annotations

import numpy as np


def rectangle_solid_angle(x0, x1, y0, y1, distance):
    """Solid angle (sr) of the rectangle [x0,x1] x [y0,y1] in a plane at `distance` from the eye.

    The plane is perpendicular to the line of sight through its origin. Broadcasts.
    """
    d = np.asarray(distance, dtype=float)

    def corner(x, y):
        return np.arctan2(x * y, d * np.sqrt(x * x + y * y + d * d))

    return corner(x1, y1) - corner(x0, y1) - corner(x1, y0) + corner(x0, y0)


def triangle_solid_angle(a, b, c):
    """Unsigned solid angle (sr) of triangles with vertices a, b, c (..., 3), seen from 0."""
    la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
    triple = np.einsum("...i,...i->...", a, np.cross(b, c))
    denom = (la * lb * lc + np.einsum("...i,...i->...", a, b) * lc
             + np.einsum("...i,...i->...", a, c) * lb + np.einsum("...i,...i->...", b, c) * la)
    return np.abs(2.0 * np.arctan2(triple, denom))


def polygon_solid_angle(vertices):
    """Solid angle (sr) of convex planar polygons (..., n, 3) seen from the origin.

    Padding by repeating the last vertex is allowed (it adds degenerate triangles).
    """
    v = np.asarray(vertices, dtype=float)
    total = np.zeros(v.shape[:-2])
    for t in range(1, v.shape[-2] - 1):
        total = total + triangle_solid_angle(v[..., 0, :], v[..., t, :], v[..., t + 1, :])
    return total


def polygon_moment(vertices):
    """Cosine moment vector (sr) ``integral d d(omega)`` of convex planar polygons (..., n, 3).

    Orientation-independent: the result points toward the polygon. Repeated (padding)
    vertices contribute nothing.
    """
    v = np.asarray(vertices, dtype=float)
    unit = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)
    nxt = np.roll(unit, -1, axis=-2)
    cross = np.cross(unit, nxt)
    sin_t = np.linalg.norm(cross, axis=-1)
    cos_t = np.einsum("...i,...i->...", unit, nxt)
    theta = np.arctan2(sin_t, cos_t)
    normal = cross / np.maximum(sin_t, 1e-300)[..., None]
    moment = 0.5 * np.einsum("...e,...ei->...i", theta, normal)
    centroid = unit.sum(axis=-2)
    flip = np.einsum("...i,...i->...", moment, centroid) < 0
    return np.where(flip[..., None], -moment, moment)


def clip_quads_above(quads, up):
    """Clip quadrilaterals (..., 4, 3) to the half-space ``x . up >= 0``.

    Returns (polygons (..., 8, 3) padded by repeating the last kept vertex, kept (...,) bool:
    False where nothing of the quad is above); `clip_polygons_above` for k = 4.
    """
    return clip_polygons_above(quads, up)


def clip_polygons_above(polygons, up):
    """Clip convex planar polygons (..., k, 3) (padding by repeated vertices allowed) to the
    half-space ``x . up >= 0``; `up` (3,) or one normal per polygon (..., 3).

    Returns (polygons (..., 2k, 3) padded by repeating the last kept vertex, kept (...,) bool:
    False where fewer than three vertices are above). Each edge gives two slots, its start if
    it is above and the crossing point if it crosses; the valid slots, in order, are the
    clipped polygon.
    """
    q = np.asarray(polygons, dtype=float)
    k = q.shape[-2]
    up = np.asarray(up, dtype=float)
    h = np.einsum("...ki,...i->...k", q, up) if up.ndim > 1 else q @ up
    nxt_q = np.roll(q, -1, axis=-2)
    nxt_h = np.roll(h, -1, axis=-1)
    inside = h >= 0
    crosses = (h >= 0) != (nxt_h >= 0)
    t = np.where(crosses, h / np.where(crosses, h - nxt_h, 1.0), 0.0)
    hit = q + t[..., None] * (nxt_q - q)
    slots = np.stack([q, hit], axis=-2).reshape(q.shape[:-2] + (2 * k, 3))
    valid = np.stack([inside, crosses], axis=-1).reshape(q.shape[:-2] + (2 * k,))
    order = np.argsort(~valid, axis=-1, kind="stable")
    compact = np.take_along_axis(slots, order[..., None], axis=-2)
    count = valid.sum(axis=-1)
    last = np.take_along_axis(compact, np.maximum(count - 1, 0)[..., None, None].repeat(3, -1), axis=-2)
    pad = np.arange(2 * k) >= count[..., None]
    return np.where(pad[..., None], last, compact), count >= 3
