"""Receivers: irradiance at many points in chunks (`light_receivers`), and receivers that lie
inside solids (issue: hardening).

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

import dataclasses
from dataclasses import dataclass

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


#: Receivers lit together: bounds the memory of the candidate structures and of the results
#: of one chunk (a million receivers run as 20 chunks; the culling index is shared).
RECEIVER_CHUNK = 50_000
#: The occlusion framebuffer's side for receivers unless render.framebuffer_size says: the
#: renderer's 4096 holds many small batches' tiles that receivers do not fill, and Mesa's
#: binning memory grows with its area. Measured on 10,000 ground receivers of the default
#: scene (llvmpipe, 2 cores): 4096: 21.4 s, 1.71 GB peak; 2048: 18.0 s, 1.13 GB; 1024: 16.1 s,
#: 0.61 GB. (The tiles' places in the framebuffer move some edge pixels' coverage: 79 of the
#: 10,000 E_sky values differ, by a median 0.1%.)
RECEIVER_FRAMEBUFFER_SIZE = 1024


@dataclass
class ReceiverChunk:
    """The results of one chunk of receivers: rows (a slice of the receivers), E_sky, E_sun
    (n,) broadband W/m^2, sun_fraction (n,), lux (n,), inside (n,) bool, counts."""

    rows: slice
    E_sky: np.ndarray
    E_sun: np.ndarray
    sun_fraction: np.ndarray
    lux: np.ndarray
    inside: np.ndarray
    counts: dict


def light_receivers(gl, scene, illum, points, normals, options, timings, quiet=True, chunk=RECEIVER_CHUNK):
    """Irradiance at receivers (n, 3) world m with unit normals, chunk by chunk (a generator
    of `ReceiverChunk`s in order): the culling index is built once, each chunk gets its own
    candidate lists, passes and inside test, and only its results are kept. One progress bar
    on stderr follows the skylight passes over all receivers."""
    from lumiscape.culling.candidates import CandidateSelector, CullingIndex
    from lumiscape.render.points import light_points
    from lumiscape.render.timings import Progress

    points, normals = np.asarray(points, float), np.asarray(normals, float)
    if options.framebuffer_size is None:
        options = dataclasses.replace(options, framebuffer_size=RECEIVER_FRAMEBUFFER_SIZE)
    bar = Progress(len(points), "receivers", quiet)
    index = None
    for start in range(0, len(points), chunk):
        rows = slice(start, min(start + chunk, len(points)))
        candidates = None
        if options.method == "proposed" and scene.n_polygons:
            with timings("candidate_limitation"):
                index = index or CullingIndex(scene, illum.box, options)
                candidates = CandidateSelector(scene, illum.box, options, points[rows], normals[rows], None, index=index)
            candidates.mark_booked()  # (booked by the block above)
        reported = [0]

        def advance(n):
            reported[0] += n
            bar(n)

        lit = light_points(gl, scene, illum, points[rows], normals[rows], options, timings, candidates=candidates,
                           progress=advance)
        bar(rows.stop - rows.start - reported[0])  # chunks without skylight passes
        E_sky, E_sun = lit.E_sky.sum(1), lit.E_sun.sum(1)
        inside = inside_solids(scene, points[rows], (E_sky == 0) & (lit.sun_fraction == 0))
        yield ReceiverChunk(rows, E_sky, E_sun, lit.sun_fraction, lit.lux, inside, lit.counts)


def add_counts(total: dict, counts: dict) -> dict:
    """Chunk counts added up (numbers summed; "points" too; other values kept from the last)."""
    for key, value in counts.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and key != "polygons":
            total[key] = total.get(key, 0) + value
        else:
            total[key] = value
    return total
