"""Converged numerical references that share no code with the occlusion passes (issue:
accuracy). Independent CPU ray casting over the same sky radiance and sun disc.

- Skylight: E = integral over the directions above both the receiver's plane and the horizon
  of L(d) V(d) cos(theta) d(omega), estimated by stratified cosine-weighted sampling about the
  normal (Malley's method: E = pi / N sum L(d_k) V(d_k)), in K independent jittered batches;
  the standard error of their mean is the error estimate. The sample count doubles until it is
  below the asked relative tolerance.
- Sun: the visible share of the disc, by stratified samples uniform in area over the disc.
- Visible surfaces: the first hit of every pixel-centre ray of a pinhole camera (`first_hits`),
  in float64, with rays built from the camera's definition alone.
Visibility: Embree through embreex when it is installed (a benchmark dependency), else numpy
Moller-Trumbore. Frames: world, metres; radiance W m^-2 sr^-1 per channel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class RayCaster:
    """Occlusion queries (any hit with t > eps) against a triangle soup (n, 3, 3)."""

    def __init__(self, triangles, prefer_embree=True):
        self.triangles = np.asarray(triangles, float)
        self._embree = None
        if prefer_embree and len(self.triangles):
            try:
                from embreex import rtcore_scene as rtcs
                from embreex.mesh_construction import TriangleMesh

                self._embree = rtcs.EmbreeScene()
                TriangleMesh(self._embree, self.triangles.astype(np.float32))
            except ImportError:
                self._embree = None

    @property
    def backend(self):
        return "embree" if self._embree is not None else "numpy"

    def occluded(self, origin, directions, eps=1e-7):
        """(n,) bool for rays origin + t d, t > eps (origin (3,) or (n, 3))."""
        d = np.asarray(directions, float)
        o = np.broadcast_to(np.asarray(origin, float), d.shape)
        if len(self.triangles) == 0:
            return np.zeros(len(d), bool)
        if self._embree is not None:
            return self._embree.run(o.astype(np.float32), d.astype(np.float32), query="OCCLUDED") != -1
        a = self.triangles[:, 0]
        e1, e2 = self.triangles[:, 1] - a, self.triangles[:, 2] - a
        out = np.zeros(len(d), bool)
        for s in range(0, len(d), 512):
            dd, oo = d[s:s + 512, None, :], o[s:s + 512, None, :]
            p = np.cross(dd, e2[None])
            det = np.einsum("nti,ti->nt", p, e1)
            ok = np.abs(det) > 1e-15
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tv = oo - a[None]
            u = np.einsum("nti,nti->nt", tv, p) * inv
            q = np.cross(tv, e1[None])
            v = np.einsum("nti,nti->nt", dd, q) * inv
            t = np.einsum("ti,nti->nt", e2, q) * inv
            out[s:s + 512] = (ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > eps)).any(axis=1)
        return out


def _stratified(side, rng):
    """Jittered samples (u1, u2) in the unit square, one per cell of a side x side grid."""
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    return (i.ravel() + rng.random(side * side)) / side, (j.ravel() + rng.random(side * side)) / side


def _basis(n):
    n = np.asarray(n, float) / np.linalg.norm(n)
    helper = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(n, helper)
    t /= np.linalg.norm(t)
    return t, np.cross(n, t), n


@dataclass
class Estimate:
    value: np.ndarray      # per channel (skylight, W/m^2) or scalar (sun share)
    rel_error: float       # standard error / value (broadband)
    samples: int


def sky_reference(caster, radiance, point, normal, rel_tol=1e-3, batches=8, start=256, max_samples=1 << 20,
                  seed=0) -> Estimate:
    """Converged skylight irradiance (3,) at `point` with unit `normal` (see module docstring)."""
    rng = np.random.default_rng(seed)
    t, b, n = _basis(normal)
    side = int(np.sqrt(start))
    while True:
        parts = []
        for _ in range(batches):
            u1, u2 = _stratified(side, rng)
            r, phi = np.sqrt(u1), 2 * np.pi * u2
            d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + np.sqrt(1 - u1)[:, None] * n
            L = radiance(d)
            L[d[:, 2] <= 0] = 0.0  # the ground hides what lies below the horizon
            vis = ~caster.occluded(point, d)
            parts.append(np.pi * (L * vis[:, None]).mean(axis=0))
        parts = np.array(parts)
        mean = parts.mean(axis=0)
        err = parts.sum(axis=1).std(ddof=1) / np.sqrt(batches)
        total = mean.sum()
        rel = float(err / total) if total > 0 else 0.0
        count = batches * side * side
        if rel <= rel_tol or count >= max_samples:
            return Estimate(mean, rel, count)
        side = int(side * np.sqrt(2) + 1)


def sun_reference(caster, sun_direction, radius_rad, point, rel_tol=1e-3, batches=8, start=256,
                  max_samples=1 << 20, seed=0) -> Estimate:
    """Converged visible share of the sun disc (uniform radiance) seen from `point`."""
    rng = np.random.default_rng(seed)
    t, b, s = _basis(sun_direction)
    side = int(np.sqrt(start))
    tan_r = np.tan(radius_rad)
    while True:
        parts = []
        for _ in range(batches):
            u1, u2 = _stratified(side, rng)
            rho, phi = tan_r * np.sqrt(u1), 2 * np.pi * u2
            d = s + (rho * np.cos(phi))[:, None] * t + (rho * np.sin(phi))[:, None] * b
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            parts.append((~caster.occluded(point, d)).mean())
        parts = np.array(parts)
        mean = float(parts.mean())
        err = float(parts.std(ddof=1) / np.sqrt(batches))
        count = batches * side * side
        if err <= rel_tol or count >= max_samples:  # an absolute tolerance on a share in [0, 1]
            return Estimate(np.array(mean), err, count)
        side = int(side * np.sqrt(2) + 1)


def pinhole_rays(position, look_at, up, fov_deg, width, height):
    """(height, width, 3) unit directions through the pixel centres of a pinhole camera, rows
    top to bottom, written from the camera's definition alone (not `lumiscape.scene.camera`)."""
    position, look_at, up = (np.asarray(v, float) for v in (position, look_at, up))
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    half = np.tan(np.radians(fov_deg) / 2)
    x = (2 * (np.arange(width) + 0.5) / width - 1) * half * width / height
    y = (1 - 2 * (np.arange(height) + 0.5) / height) * half
    d = forward + x[None, :, None] * right + y[:, None, None] * true_up
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def first_hits(position, look_at, up, fov_deg, width, height, vertices, triangles, chunk=1 << 21):
    """Independent float64 ray cast of every pixel-centre ray (shares no code with the GL pass).

    Candidate (pixel, triangle) pairs come from each triangle's projected bounding box grown by
    one pixel (the whole image for a triangle that reaches behind the camera); each pair is a
    Moller-Trumbore test in camera-relative float64. Returns (t (rows, cols) distance to the first
    hit, inf where none; tri (rows, cols) its triangle or -1; rays (rows, cols, 3))."""
    position = np.asarray(position, float)
    rays = pinhole_rays(position, look_at, up, fov_deg, width, height)
    rows, cols = height, width
    best_t = np.full(rows * cols, np.inf)
    best_tri = np.full(rows * cols, -1, np.int64)
    corners = (np.asarray(vertices, float) - position)[np.asarray(triangles)]
    if len(corners) == 0:
        return best_t.reshape(rows, cols), best_tri.reshape(rows, cols), rays
    forward = (np.asarray(look_at, float) - position)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, float))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    half = np.tan(np.radians(fov_deg) / 2)
    z = corners @ forward
    in_front = (z > 1e-9 * np.abs(corners).max(axis=(1, 2))[:, None]).all(axis=1)
    behind = (z <= 0).all(axis=1)
    zs = np.where(in_front[:, None], z, 1.0)
    col = ((corners @ right) / zs / (half * cols / rows) + 1) / 2 * cols - 0.5
    row = (1 - (corners @ true_up) / zs / half) / 2 * rows - 0.5
    c0 = np.where(in_front, np.floor(col.min(axis=1)) - 1, 0).clip(0, cols - 1).astype(np.int64)
    c1 = np.where(in_front, np.ceil(col.max(axis=1)) + 1, cols - 1).clip(0, cols - 1).astype(np.int64)
    r0 = np.where(in_front, np.floor(row.min(axis=1)) - 1, 0).clip(0, rows - 1).astype(np.int64)
    r1 = np.where(in_front, np.ceil(row.max(axis=1)) + 1, rows - 1).clip(0, rows - 1).astype(np.int64)
    outside = in_front & ((col.max(axis=1) < -1) | (col.min(axis=1) > cols) | (row.max(axis=1) < -1) | (row.min(axis=1) > rows))
    keep = np.nonzero(~behind & ~outside)[0]
    widths = (c1 - c0 + 1)[keep]
    counts = widths * (r1 - r0 + 1)[keep]
    flat_rays = rays.reshape(-1, 3)
    ends = np.cumsum(counts)
    start = 0
    while start < len(keep):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + chunk, side="right"))
        stop = max(stop, start + 1)
        sel = keep[start:stop]
        n = counts[start:stop]
        tri = np.repeat(sel, n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        w = np.repeat(widths[start:stop], n)
        pix = (r0[tri] + k // w) * cols + c0[tri] + k % w
        d = flat_rays[pix]
        a, b, c = corners[tri, 0], corners[tri, 1], corners[tri, 2]
        e1, e2 = b - a, c - a
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = det != 0
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = -a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = np.einsum("ij,ij->i", d, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        pix, t, tri = pix[hit], t[hit], tri[hit]
        order = np.lexsort((tri, t, pix))
        pix, t, tri = pix[order], t[order], tri[order]
        first = np.ones(len(pix), bool)
        first[1:] = pix[1:] != pix[:-1]
        pix, t, tri = pix[first], t[first], tri[first]
        better = t < best_t[pix]
        best_t[pix[better]] = t[better]
        best_tri[pix[better]] = tri[better]
        start = stop
    return best_t.reshape(rows, cols), best_tri.reshape(rows, cols), rays


def facing_normals(vertices, triangles, tri, rays):
    """(n, 3) unit geometric normals of triangles `tri` (n,), each turned against its ray
    (n, 3): the side that a `first_hits` ray sees."""
    a, b, c = (np.asarray(vertices, float)[np.asarray(triangles)[tri, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return np.where((np.einsum("ij,ij->i", n, rays) > 0)[:, None], -n, n)


def edge_distance_px(rays, tri, vertices, triangles, position, fov_deg, height):
    """(n,) angular distance, in pixels at the image centre, from each ray to the nearest
    edge line of its triangle `tri` (camera-relative planes through the eye and each edge)."""
    corners = (np.asarray(vertices, float) - np.asarray(position, float))[np.asarray(triangles)[tri]]
    out = np.full(len(tri), np.inf)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        n = np.cross(corners[:, i], corners[:, j])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        out = np.minimum(out, np.abs(np.einsum("ij,ij->i", rays, n)))
    return out / (2 * np.tan(np.radians(fov_deg) / 2) / height)


class SkyVisibility:
    """What each receiver sees of one fixed, stratified set of directions above the horizon,
    cast once: the skylight of any sky at the same receivers follows without casting again (a
    sky changes the radiance, not what is hidden). For references over many moments.

    Directions are uniform in solid angle over the upper hemisphere: cos(zenith) and azimuth
    stratified on a side x side grid, jittered. There are `sets` independent jitters, and
    receiver r takes set r % sets, so that the quadrature's own error is not one error common
    to all receivers. With L(d) the radiance (W m^-2 sr^-1) and V_r(d) the visibility,

        E_r = 2 pi / N  sum_k  L(d_k) V_r(d_k) max(0, n_r . d_k)        (W/m^2 per channel)

    The error estimate of each E_r is the spread of the four interleaved sub-grids (cells with
    even and odd row and column) over 2. Each sub-grid always takes the same corner of every
    2 x 2 block of cells, so besides the full grid's own error their spread holds the offsets
    between those corners: the estimate is conservative on average (against the converged
    `sky_reference` on the default scene, 0.75% RMS estimated for 0.17% found), but with three
    degrees of freedom it is no bound for any one receiver.

    points (n, 3) world metres, the rays' origins (already lifted off their surfaces); normals
    (n, 3) unit. visible: the packed bits of an earlier cast of the same points, normals, side,
    sets and seed (`visible`), to skip the cast.
    """

    def __init__(self, caster, points, normals, side=256, sets=4, seed=0, visible=None):
        self.points = np.asarray(points, float)
        self.normals = np.asarray(normals, float)
        self.side, self.sets = int(side), int(sets)
        rng = np.random.default_rng(seed)
        i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")  # (`_stratified`'s cells)
        parity = (i.ravel() % 2) * 2 + j.ravel() % 2
        self.quarters = [np.nonzero(parity == q)[0] for q in range(4)]  # the four interleaved sub-grids
        self.directions = np.empty((self.sets, side * side, 3))
        for s in range(self.sets):
            z, u = _stratified(side, rng)
            phi = 2 * np.pi * u
            r = np.sqrt(np.maximum(0.0, 1 - z * z))
            self.directions[s] = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        self.which = np.arange(len(self.points)) % self.sets
        if visible is not None:
            self.visible = np.asarray(visible, np.uint8).reshape(len(self.points), (side * side + 7) // 8)
            return
        self.visible = np.zeros((len(self.points), (side * side + 7) // 8), np.uint8)  # bits
        for r, (p, n) in enumerate(zip(self.points, self.normals)):
            d = self.directions[self.which[r]]
            front = d @ n > 0.0  # (directions behind the receiver's plane give nothing)
            vis = np.zeros(len(d), bool)
            vis[front] = ~caster.occluded(p, d[front])
            self.visible[r] = np.packbits(vis)

    def irradiance(self, radiance):
        """(E (n, 3) W/m^2, standard error (n,) W/m^2 broadband) under `radiance`, a function
        of world unit directions (m, 3) giving (m, 3) W m^-2 sr^-1."""
        n_dir = self.side * self.side
        E = np.zeros((len(self.points), 3))
        err = np.zeros(len(self.points))
        for s in range(self.sets):
            rows = np.nonzero(self.which == s)[0]
            if not len(rows):
                continue
            d = self.directions[s]
            L = np.asarray(radiance(d), float)
            for start in range(0, len(rows), 256):
                sel = rows[start:start + 256]
                vis = np.unpackbits(self.visible[sel], axis=1, count=n_dir).astype(float)
                w = vis * np.maximum(0.0, self.normals[sel] @ d.T)  # (m, N)
                E[sel] = 2 * np.pi / n_dir * (w @ L)
                quarter = np.stack([(w[:, q] @ L[q]).sum(axis=1) for q in self.quarters], axis=1) * (2 * np.pi / (n_dir / 4))
                err[sel] = quarter.std(axis=1, ddof=1) / 2
        return E, err
