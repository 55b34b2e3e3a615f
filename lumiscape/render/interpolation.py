"""Adaptive calculation points: skylight computed where the image needs it, interpolated
elsewhere, the sun at every pixel (issue: cost that follows the image's detail).

With ``render.point_stride = s`` (any side from 1 to 32 pixels; 1 = every visible pixel is a
calculation point, as in the paper) the image is covered by cells of s x s pixels whose corners
are calculation points, and each cell is refined, as a quadtree, until its skylight can be
interpolated. What is compared and interpolated is each point's ratio to the sky irradiance its
own normal would receive with nothing occluded (eq. 1 with every H_i = 1), per channel:

1. Geometry first, from the G-buffer alone (no occlusion work): a cell is split while any of
   its pixels (corners and sides included) is background, lies on another scene object than its
   first corner, has a normal more than the rule's angle from that corner's, or lies off that
   corner's tangent plane by more than (sin(angle) + PLANE_TOLERANCE) of the distance between the
   cell's first and last corners. Cells still mixed at EDGE_CELL_SIDE pixel steps across are edge
   cells. Contact pixels (`PixelGeometry.edges`) are computed.
2. Then the light: the corners of the uniform cells are computed (skylight passes, eq. 1). A
   cell whose corners agree, channel by channel, within the rule's tolerance of the largest (or
   of FLOOR_SHARE of the unoccluded horizontal sky irradiance, so that deep shade is not refined
   for noise-sized differences) is interpolated. Otherwise it is split, and its children's new
   corners (the probes) are computed: where they all lie on the parent's bilinear surface within
   the tolerance, the children are interpolated (a steady gradient passes at any size), else each
   child goes on, down to one pixel step. A cell next to a guarded border must agree at its
   corners, not only at its probes. Each level's new points are computed in one call.
   In an image (``render.interpolation_basis = "total"``, the default) the tolerance is a
   share of what a pixel shows, E_sky + E_sun: the sun, computed at every pixel before any
   skylight point, is added as an allowance (`sun_allowance`: the least of the cell's pixels,
   in the open sky's units), so a cell with a single shaded pixel keeps the skylight's own
   tolerance; specular pixels get none (the sky's specular term follows E_sky's cells).
3. Edge cells, judged from their corners once the first call has computed them: a pixel takes
   the corners on its own surface, at least two that agree; on a guarded border only corners on
   both sides of it along each axis it is strictly inside (interpolation, never extrapolation);
   any other pixel is computed, in the same call as the first level's probes (a call fewer:
   each call's first batch waits for its candidate lists). Where a uniform cell's
   interpolation reaches a pixel on a side it shares with an edge cell, the uniform cell's wins.

An interpolated ratio lies on a bilinear surface through computed points that agree with each
other, or with the probes between them, within the tolerance: where the skylight is as smooth as
those samples show, its error is at most the tolerance of the local value (of E_sky + E_sun
with the sun's allowance: E_sky alone may then be off by more in sunlight).

With ``render.point_lattice = n`` above 1 (the draft preset's 2), points are placed only on
every n-th pixel row and column: the rule above runs on that coarser image of the same
G-buffer, and the pixels between take the lattice pixels of their own surface, or where none
serves them, on a lattice of 2, two computed neighbours of their surface that agree
(`lattice_skylight`), adding the skylight's change within one lattice step to the error.

The sun is never interpolated: every visible pixel gets its own sun term, from a layer-3 pass
or from the candidate culling's proof that nothing can touch its sun disc or that the disc is
wholly hidden (`culling.CandidateSelector.classify_sun`); shadow edges and penumbrae are therefore
exact to the pixel, and the direct-light passes are about a fiftieth of the skylight's cost.

Receiver grids (`render.receivers.GridGeometry`) take the same rule with each receiver a
"pixel": its object is the one it faces along its normal (none, a roof, the terrain above it),
surfaces that cross the grid's plane between receivers cut it, it has no contact pixels, its
guarded borders are where that object changes or a cut lies (diagonals included), and closed
receivers (no sky at all) are kept apart from lit ones (``closed_apart``).

Where it fails: skylight that varies inside a cell without changing at its corners, such as the
shade of a thin occluder (a cable, a pole) that is not itself in the cell, or a dip narrower than
the cell; and a smooth gradient whose curvature the corners do not show. benchmarks/adaptive.py
measures the error against every pixel computed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: rule -> (largest normal angle between a pixel and its cell's first corner, deg; tolerance of
#: the corners' relative spread of sky irradiance)
RULES = {"strict": (10.0, 0.04), "loose": (20.0, 0.12)}
INTERPOLATION_RULES = tuple(RULES)
#: what an image's tolerance is a share of: the pixel's whole irradiance (E_sky + E_sun, the
#: sun computed first at every pixel) or its skylight alone (`adaptive_skylight`'s allowance)
INTERPOLATION_BASES = ("total", "sky")
#: a pixel off the cell's first corner's tangent plane by more than this share of the cell's
#: width in metres (plus 1e-6 of the point's distance from the origin, float32's grain) is a step
PLANE_TOLERANCE = 0.05
#: spreads below this share of the unoccluded horizontal sky irradiance are not refined
FLOOR_SHARE = 0.02
#: the quantities that decide refinement: E_sky's three channels (others, such as the sky's
#: specular term, follow the same cells), so that forcing the specular effect changes no
#: decision (the sun's allowance, where given, brings in the sun's settings)
DECISIVE = 3
#: a corner more than this many footprints per pixel away on the surface is not adjacent to it
CONTINUOUS_STEPS = 2.0
#: a touching surface is concave (it hides sky) where it rises above the pixel's tangent plane
#: by more than this share of the pixel's footprint
RISE_SHARE = 0.05
#: cells that span an edge are split down to this side (pixels); a pixel inside one takes the
#: corners on its own surface
EDGE_CELL_SIDE = 2


@dataclass
class Cells:
    """Rectangles of pixels with calculation points at their corners: rows r0..r1 and columns
    c0..c1 inclusive (arrays of equal length)."""

    r0: np.ndarray
    c0: np.ndarray
    r1: np.ndarray
    c1: np.ndarray

    def __len__(self):
        return len(self.r0)

    def take(self, which) -> "Cells":
        return Cells(self.r0[which], self.c0[which], self.r1[which], self.c1[which])

    def corners(self, cols) -> np.ndarray:
        """(n, 4) flat pixel indices of the corners: (r0, c0), (r0, c1), (r1, c0), (r1, c1)."""
        return np.stack([self.r0 * cols + self.c0, self.r0 * cols + self.c1,
                         self.r1 * cols + self.c0, self.r1 * cols + self.c1], axis=1)

    def splittable(self) -> np.ndarray:
        """(n,) bool: cells with a pixel that is no corner (wider or taller than one step)."""
        return (self.r1 - self.r0 > 1) | (self.c1 - self.c0 > 1)

    def split(self, with_parent=False):
        """Up to four children of each cell, halved along each side longer than one pixel
        (and, with_parent, the index of each child's cell)."""
        rm = np.where(self.r1 - self.r0 > 1, (self.r0 + self.r1) // 2, self.r1)
        cm = np.where(self.c1 - self.c0 > 1, (self.c0 + self.c1) // 2, self.c1)
        parts = []
        for top in (True, False):
            for left in (True, False):
                r0, r1 = (self.r0, rm) if top else (rm, self.r1)
                c0, c1 = (self.c0, cm) if left else (cm, self.c1)
                # a side that was not halved gives one child, not two of which one is empty
                real = (r1 > r0) | (top & (self.r1 == self.r0))
                real &= (c1 > c0) | (left & (self.c1 == self.c0))
                if not top:
                    real &= rm < self.r1
                if not left:
                    real &= cm < self.c1
                parts.append((r0[real], c0[real], r1[real], c1[real], np.nonzero(real)[0]))
        children = Cells(*(np.concatenate([p[k] for p in parts]) for k in range(4)))
        return (children, np.concatenate([p[4] for p in parts])) if with_parent else children


def initial_cells(rows, cols, stride) -> Cells:
    """Cells of `stride` pixels a side over a rows x cols image (the last row and column of
    cells clipped to the image)."""
    rb = np.unique(np.r_[np.arange(0, rows, stride), rows - 1])
    cb = np.unique(np.r_[np.arange(0, cols, stride), cols - 1])
    if len(rb) == 1:
        rb = np.r_[rb, rb]
    if len(cb) == 1:
        cb = np.r_[cb, cb]
    r0, c0 = np.meshgrid(rb[:-1], cb[:-1], indexing="ij")
    r1, c1 = np.meshgrid(rb[1:], cb[1:], indexing="ij")
    return Cells(r0.ravel(), c0.ravel(), r1.ravel(), c1.ravel())


def _cell_pixels(cells: Cells, cols):
    """Yield (cell indices, (m, k) flat pixel indices of every pixel of those cells, (m, k) row
    and column offsets), one group per cell size."""
    h, w = cells.r1 - cells.r0, cells.c1 - cells.c0
    size = h * (1 << 20) + w
    for key in np.unique(size):
        sel = np.nonzero(size == key)[0]
        dh, dw = int(key >> 20), int(key & ((1 << 20) - 1))
        dr, dc = np.meshgrid(np.arange(dh + 1), np.arange(dw + 1), indexing="ij")
        dr, dc = dr.ravel(), dc.ravel()
        flat = (cells.r0[sel, None] + dr[None]) * cols + cells.c0[sel, None] + dc[None]
        yield sel, flat, dr, dc


@dataclass
class PixelGeometry:
    """Per pixel of the image (flat, rows top to bottom): point index into the visible surfaces
    or -1 (background), scene object, world point (m) and unit normal."""

    point: np.ndarray
    obj: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    cols: int
    footprint: np.ndarray  # (n_pix,) metres on the surface per pixel step (0 for background)
    depth: np.ndarray  # (n_pix,) distance from the camera, m (0 for background)

    @classmethod
    def of(cls, vis, camera, scene) -> "PixelGeometry":
        n_pix = camera.height * camera.width
        point = np.full(n_pix, -1, np.int64)
        point[vis.pixels] = np.arange(len(vis.pixels))
        obj = np.full(n_pix, -1, np.int64)
        obj[vis.pixels] = scene.triangle_object[vis.primitive.ravel()[vis.pixels]]
        position = np.zeros((n_pix, 3))
        position[vis.pixels] = vis.points
        normal = np.zeros((n_pix, 3))
        normal[vis.pixels] = vis.normals
        # a pixel's step on the surface: its distance times the pixel's angle, over the cosine
        # between the view ray and the normal (bounded at grazing view)
        footprint = np.zeros(n_pix)
        pixel_angle = 2.0 * np.tan(np.radians(camera.fov_deg) / 2.0) / camera.height
        distance = np.linalg.norm(vis.points - camera.position, axis=1)
        footprint[vis.pixels] = distance * pixel_angle / np.maximum(np.abs(np.einsum("nk,nk->n", vis.normals, vis.rays)), 0.05)
        depth = np.zeros(n_pix)
        depth[vis.pixels] = distance
        return cls(point, obj, position, normal, camera.width, footprint, depth)

    def uniform(self, cells: Cells, angle_deg):
        """((n,) bool, (n,) bool): cells whose every pixel is visible and lies on the first
        corner's object, normal (within `angle_deg`) and tangent plane (module docstring, step
        1); and cells with no visible pixel at all (nothing to compute or interpolate)."""
        ok, empty = np.zeros(len(cells), bool), np.zeros(len(cells), bool)
        cos_limit = np.cos(np.radians(angle_deg))
        for sel, flat, _, _ in _cell_pixels(cells, self.cols):
            first = flat[:, 0]
            seen = self.point[flat] >= 0
            empty[sel] = ~seen.any(axis=1)
            good = seen.all(axis=1) & np.all(self.obj[flat] == self.obj[first][:, None], axis=1)
            n0, p0 = self.normal[first], self.position[first]
            good &= np.all(np.einsum("mkc,mc->mk", self.normal[flat], n0) >= cos_limit, axis=1)
            span = np.linalg.norm(self.position[flat[:, -1]] - p0, axis=1)
            offset = np.abs(np.einsum("mkc,mc->mk", self.position[flat] - p0[:, None], n0)).max(axis=1)
            good &= offset <= self.step_limit(span, p0, angle_deg)
            ok[sel] = good
        return ok, empty

    def visible_in_point_order(self) -> np.ndarray:
        """Flat indices of the visible pixels, ordered by their point index (the order of the
        values that `adaptive_skylight` returns)."""
        visible = np.nonzero(self.point >= 0)[0]
        return visible[np.argsort(self.point[visible])]

    @staticmethod
    def step_limit(span, p0, angle_deg):
        """Largest offset (m) from a tangent plane that is not a step, for points `span` metres
        apart near `p0`: what a crease of `angle_deg` gives, PLANE_TOLERANCE of the span, and
        float32's grain."""
        return (np.sin(np.radians(angle_deg)) + PLANE_TOLERANCE) * span + 1e-6 * np.linalg.norm(p0, axis=-1)

    def compatible(self, pixels, corners, angle_deg) -> np.ndarray:
        """(m, 4) bool: which of the corners (m, 4) (flat indices) lie on the surface of each
        pixel (m,) next to it: visible, same object, normal within `angle_deg`, no step between
        them, and no farther on the surface than CONTINUOUS_STEPS of the pixel's footprint per
        pixel between them (else another part of the surface shows there: the ground behind a
        thin pole, or beyond a building)."""
        ok = (self.point[corners] >= 0) & (self.obj[corners] == self.obj[pixels][:, None])
        n, p = self.normal[pixels], self.position[pixels]
        ok &= np.einsum("mkc,mc->mk", self.normal[corners], n) >= np.cos(np.radians(angle_deg))
        d = self.position[corners] - p[:, None]
        span = np.linalg.norm(d, axis=2)
        offset = np.abs(np.einsum("mkc,mc->mk", d, n))
        ok &= offset <= self.step_limit(span, p[:, None], angle_deg)
        dr, dc = np.divmod(corners, self.cols)
        pr, pc = np.divmod(pixels, self.cols)
        steps = np.hypot(dr - pr[:, None], dc - pc[:, None])
        return ok & (span <= CONTINUOUS_STEPS * steps * self.footprint[pixels][:, None])

    def edges(self, angle_deg):
        """(contact, guarded), (n_pix,) bool each, from each visible pixel's 4-neighbours on
        another surface (other object, normal beyond `angle_deg`, or a step):

        contact: the other surface touches the pixel in the scene (no farther than
        CONTINUOUS_STEPS footprints) and rises in front of the pixel's tangent plane, so that it
        hides part of the pixel's sky: wall feet, inner corners, valleys, where the skylight
        changes fastest. (Convex edges, an eave or a roof's ridge, and flat joins, road and
        grass, have none: the skylight runs on smoothly to them.)
        guarded: contact, or a depth jump where the other surface rises above the pixel's plane
        (a wall behind a roof, which may meet it unseen within a footprint) or lies nearer the
        camera (the surface runs on behind it, maybe toward a wall that no pixel shows): values
        are never extrapolated toward such a border.
        """
        n_pix, cols = len(self.point), self.cols
        contact, guarded = np.zeros(n_pix, bool), np.zeros(n_pix, bool)
        seen = self.point >= 0
        for off, along_row in ((1, True), (cols, False)):
            a = np.arange(max(n_pix - off, 0))
            if along_row:
                a = a[(a + 1) % cols != 0]
            b = a + off
            a, b = a[seen[a] & seen[b]], b[seen[a] & seen[b]]
            other = ~self.compatible(a, b[:, None], angle_deg)[:, 0]
            d = self.position[b] - self.position[a]
            touch = other & (np.linalg.norm(d, axis=1) <= CONTINUOUS_STEPS * np.maximum(self.footprint[a], self.footprint[b]))
            for me, you, sign in ((a, b, 1.0), (b, a, -1.0)):
                rises = sign * np.einsum("nk,nk->n", self.normal[me], d) > RISE_SHARE * self.footprint[me]
                contact[me[touch & rises]] = True
                # not touching: a surface that rises behind it (a wall beyond a roof, met within
                # the pixel's footprint), or one in front of it that hides where it runs on
                far = other & ~touch & (rises | (self.depth[me] > self.depth[you]))
                guarded[me[far]] = True
        return contact, guarded | contact


def _concat(parts) -> Cells:
    empty = np.zeros(0, np.int64)
    return Cells(*(np.concatenate([getattr(c, a) for c in parts] or [empty]) for a in ("r0", "c0", "r1", "c1")))


def geometric_leaves(geometry: PixelGeometry, cells: Cells, angle_deg, edge_side=EDGE_CELL_SIDE):
    """(uniform cells, edge cells): every cell that spans an edge, crease, step or the
    background is split until it is uniform or at most `edge_side` pixels across (module
    docstring, step 1); cells of background alone are dropped (nothing in them is computed or
    interpolated)."""
    leaves, edges = [], []
    while len(cells):
        ok, empty = geometry.uniform(cells, angle_deg)
        leaves.append(cells.take(ok))
        rest = cells.take(~ok & ~empty)
        small = np.maximum(rest.r1 - rest.r0, rest.c1 - rest.c0) <= edge_side
        edges.append(rest.take(small))
        cells = rest.take(~small).split()
    return _concat(leaves), _concat(edges)


def bilinear_weights(cells: Cells, dr, dc) -> np.ndarray:
    """(m, k, 4) weights of the corners (`Cells.corners` order) of cells (m) at row and column
    offsets dr, dc from their first corner ((k,) or (m, k)); a side of no width weighs its
    corners' first."""
    h = (cells.r1 - cells.r0).astype(float)[:, None]
    w = (cells.c1 - cells.c0).astype(float)[:, None]
    ty = np.where(h > 0, dr / np.maximum(h, 1), 0.0)
    tx = np.where(w > 0, dc / np.maximum(w, 1), 0.0)
    return np.stack([(1 - ty) * (1 - tx), (1 - ty) * tx, ty * (1 - tx), ty * tx], axis=-1)


def adaptive_skylight(geometry: PixelGeometry, rows, stride, rule, sky, open_values, floor, closed_apart=False,
                      allowance=None):
    """Skylight at every visible pixel from adaptive calculation points (module docstring).

    geometry: the image's `PixelGeometry`; stride: the coarsest cell side (pixels); rule: a
    key of RULES. sky(point indices) -> (m, c) float: the skylight passes at those visible
    points, c >= DECISIVE quantities (E_sky per channel first, then any others such as the sky's
    specular term); open_values (n, c):
    the same quantities at every visible point with nothing occluded (what is interpolated is
    their ratio, so that a pixel keeps its own normal's cosines); floor: (c,) the scale below
    which spreads are not refined (FLOOR_SHARE of the open horizontal sky irradiance).
    closed_apart: points that receive no sky at all (every decisive quantity 0: enclosed, maybe
    inside a solid) and points that receive some never agree, however dark (receiver grids, whose
    enclosed receivers must stay exactly 0 for the inside test).
    allowance: None, or (n_pix, DECISIVE) per pixel (flat), `sun_allowance`: the sun's
    irradiance over the pixel's open-sky value (the units of what is interpolated), added to the
    value that the tolerance is a share of, so that the tolerance bounds the error of what the
    pixel shows (E_sky + E_sun) instead of E_sky's alone. A cell is judged by its pixels' least
    allowance (a shadow inside a sunlit cell keeps the cell to the skylight's own tolerance),
    in the units of the open sky at its first corner, as its corners are; a pixel of an edge
    cell by its own.
    Returns (values (n, c) of the n visible points, counts).
    """
    cols = geometry.cols
    n_pix = len(geometry.point)
    angle, tolerance = RULES[rule]
    known = np.zeros(n_pix, bool)
    ratio = np.zeros((n_pix, open_values.shape[1]))  # computed / open, per quantity
    counts = {"sky_points": 0, "sky_point_calls": 0, "interpolated_points": 0, "edge_cells": 0,
              "sky_points_first": 0, "sky_points_refined": 0, "sky_points_at_edges": 0}

    def compute(*phases):
        """Compute, in one call, the pixels of each (flat pixel indices, phase name) not known yet."""
        parts = []
        for flat, phase in phases:
            flat = np.unique(flat)
            flat = flat[(geometry.point[flat] >= 0) & ~known[flat]]
            known[flat] = True
            counts["sky_points"] += int(len(flat))
            counts[f"sky_points_{phase}"] += int(len(flat))
            parts.append(flat)
        flat = np.concatenate(parts)
        if not len(flat):
            return
        pts = geometry.point[flat]
        ratio[flat] = _ratio(sky(pts), open_values[pts])
        counts["sky_point_calls"] += 1

    def spread_ok(corner_ratio, weight_mask, free_scale, extra):
        """`_spread_within` the rule's tolerance, closed points kept apart where asked."""
        ok = _spread_within(corner_ratio, weight_mask, free_scale, extra, tolerance, floor)
        if closed_apart:
            ok &= ~_mixes_closed(corner_ratio, weight_mask)
        return ok

    allow = np.zeros((n_pix, DECISIVE)) if allowance is None else np.asarray(allowance, float)
    cells, edges = geometric_leaves(geometry, initial_cells(rows, cols, stride), angle)
    contact, guarded = geometry.edges(angle)
    counts["edge_cells"], counts["contact_points"] = int(len(edges)), int(contact.sum())
    compute((np.r_[cells.corners(cols).ravel(), edges.corners(cols).ravel(), np.nonzero(contact)[0]], "first"))
    filled = np.zeros(n_pix, bool)
    # edge cells (step 3), judged from their corners, which the first call computed: a pixel takes
    # the corners on its own surface (at least two, agreeing), or is computed along with the
    # uniform cells' first probes (one call fewer); the uniform cells' interpolation below, where
    # it reaches a pixel on a side shared with an edge cell, overwrites this one
    pending = []
    for sel, flat, dr, dc in _cell_pixels(edges, cols):
        corner = np.broadcast_to(edges.take(sel).corners(cols)[:, None, :], flat.shape + (4,))
        wt = bilinear_weights(edges.take(sel), dr, dc)
        todo = (geometry.point[flat] >= 0) & ~known[flat] & ~filled[flat]
        pix, cidx, wt = flat[todo], corner[todo], wt[todo]
        if not len(pix):
            continue
        same = geometry.compatible(pix, cidx, angle)
        # a guarded pixel lies between its corners, never beyond them: strictly inside the cell
        # along an axis it needs a corner of its surface on each side (a surface's edge may
        # darken toward a wall that no pixel shows, and one side cannot tell)
        inner_r = ((dr[None] > 0) & (dr[None] < (edges.r1 - edges.r0)[sel][:, None]))[todo]
        inner_c = ((dc[None] > 0) & (dc[None] < (edges.c1 - edges.c0)[sel][:, None]))[todo]
        spans = _on_both_sides(same, inner_r, inner_c) | ~guarded[pix]
        own_open = open_values[geometry.point[pix]]
        usable = spans & (same.sum(axis=1) >= 2) & spread_ok(ratio[cidx], same, own_open,
                                                             _in_units_of(allow[pix], own_open))
        w = np.where(same, wt, 0.0)
        usable &= w.sum(axis=1) > 0
        w = w[usable] / w[usable].sum(axis=1, keepdims=True)
        ratio[pix[usable]] = np.einsum("nc,ncq->nq", w, ratio[cidx[usable]])
        filled[pix[usable]] = True
        pending.append(pix[~usable])
    # (a pixel on the side of two edge cells is computed if either cannot interpolate it: the
    # cautious answer wins, whatever the order of the cells; measured, letting the other cell's
    # interpolation stand saves 4% of the points and costs a quarter more error)
    at_edges = (np.concatenate(pending) if pending else np.zeros(0, np.int64), "at_edges")

    def fill(done):
        """Interpolate the pixels of `done` that are not computed, from their own corners."""
        for sel, flat, dr, dc in _cell_pixels(done, cols):
            todo = ~known[flat]
            wt = bilinear_weights(done.take(sel), dr, dc)[todo]
            cidx = np.broadcast_to(done.take(sel).corners(cols)[:, None, :], flat.shape + (4,))[todo]
            target = flat[todo]
            ratio[target] = np.einsum("nc,ncq->nq", wt, ratio[cidx])
            filled[target] = True

    # uniform cells (step 2): a cell whose corners agree is interpolated; one whose corners differ
    # is split, and the children's new corners test the parent's bilinear surface: where they
    # all lie on it within the tolerance the children are interpolated, else they go on
    while len(cells):
        corner = cells.corners(cols)
        compute((corner.ravel(), "refined"))  # (the first level's were computed first)
        scale = open_values[geometry.point[corner[:, 0]]]
        cell_allow = _least_in_cells(cells, cols, allow) if allowance is not None else np.zeros((len(cells), DECISIVE))
        flat_cells = spread_ok(ratio[corner], np.ones(corner.shape, bool), scale, _in_units_of(cell_allow, scale))
        fill(cells.take(flat_cells))
        rest, rest_allow = cells.take(~flat_cells), cell_allow[~flat_cells]
        splittable = rest.splittable()
        rest, rest_allow = rest.take(splittable), rest_allow[splittable]
        children, parent = rest.split(with_parent=True)
        child_corner = children.corners(cols)
        compute((child_corner.ravel(), "refined"), *([at_edges] if at_edges else []))
        at_edges = None
        # each child's corners on its parent's bilinear surface (m children, 4 corners each)
        weights = bilinear_weights(rest.take(parent), child_corner // cols - rest.r0[parent][:, None],
                                   child_corner % cols - rest.c0[parent][:, None])
        parent_corner = rest.corners(cols)[parent]
        predicted = np.einsum("mkc,mcq->mkq", weights, ratio[parent_corner])
        actual = ratio[child_corner]
        child_scale = open_values[geometry.point[parent_corner[:, 0]]][:, None, :]
        deviation = (np.abs(predicted - actual) * child_scale)[..., :DECISIVE]
        reach = (np.abs(actual) * child_scale)[..., :DECISIVE] + _in_units_of(rest_allow[parent], child_scale[:, 0])[:, None, :]
        on_surface = np.all(deviation <= tolerance * np.maximum(reach, floor[:DECISIVE]), axis=(1, 2))
        if closed_apart:
            on_surface &= ~_mixes_closed(np.concatenate([ratio[parent_corner], actual], axis=1),
                                         np.ones((len(actual), 8), bool))
        linear = np.bincount(parent, weights=~on_surface, minlength=len(rest)) == 0
        # (a cell on a guarded border must be flat: the skylight may bend there, toward a wall
        # or an edge that no pixel shows, between the probes)
        linear &= ~_touches(rest, cols, guarded)
        fill(children.take(linear[parent]))
        cells = children.take(~linear[parent])
    if at_edges:  # (no uniform cells at all: the loop above never ran)
        compute(at_edges)
    # (every visible pixel lies in a cell: a corner, interpolated, or computed above)
    visible = geometry.visible_in_point_order()
    counts["interpolated_points"] = int((filled & ~known)[visible].sum())
    return ratio[visible] * open_values[geometry.point[visible]], counts


def lattice_skylight(geometry: PixelGeometry, rows, lattice, stride, rule, sky, open_values, floor, allowance=None):
    """Skylight at every visible pixel from adaptive points on every `lattice`-th pixel row and
    column only (``render.point_lattice``; the draft preset's 2): `adaptive_skylight` runs on
    that coarser image of the same G-buffer (rows and columns 0, lattice, 2 lattice, ...; cells
    of stride / lattice steps; footprints scaled by lattice), and each pixel between takes the
    lattice pixels around it that lie on its own surface (`PixelGeometry.compatible`),
    bilinearly weighted; past the last lattice row or column, the last two, extrapolated
    linearly, and only where all of them lie on its surface (past the only one, never). A
    pixel is computed instead where none does (a surface narrower than the lattice), or where
    it is guarded (`PixelGeometry.edges`: a contact, a depth jump) and lacks a lattice pixel of
    its surface on each side along an axis it lies between, or lies past the last one: values
    are never carried toward such a border from one side. Of those, on a lattice of 2 (the
    draft's; on a wider one no pixel off the lattice lines has a computed pixel on each side), a
    pixel off every lattice row and column that lies between two of them on its own surface,
    along a row or a column, takes their mean instead (`_from_neighbours`) where they agree
    within the rule's tolerance (with the pixel's own allowance), and is computed where they do
    not, in the coarse image's next call (or in a call of its own if the coarse image makes no
    other): a surface one pixel wide between lattice columns is computed on the lattice rows,
    and between them only where it changes. Which of the other pixels between are computed
    follows from the G-buffer alone, so they are computed in the coarse image's first call. The
    counts are the coarse image's (edge cells, contact points, each phase's points) plus
    ``sky_points_between_lattice`` (computed), ``between_lattice_from_neighbours`` and
    ``between_lattice_recomputed`` (judged, then computed: part of the first).

    What this adds to the rule's own error is the skylight's change within one lattice step:
    a pixel between that takes lattice pixels is not judged by the rule's tolerance (that would
    compute most pixels of every steep but steady gradient), and skylight that dips between lattice rows
    without a contact or edge there to show it is missed. benchmarks/accuracy.py measures what
    it costs the draft preset. The sun is still computed at every pixel. Arguments and result as
    `adaptive_skylight`; a lattice pixel's allowance is the least of the pixels within a
    lattice step of it, so that a coarse cell is judged by every pixel it stands for.
    """
    if lattice <= 1:
        return adaptive_skylight(geometry, rows, stride, rule, sky, open_values, floor, allowance=allowance)
    cols = geometry.cols
    angle = RULES[rule][0]
    lattice_rows, lattice_cols = np.arange(0, rows, lattice), np.arange(0, cols, lattice)
    on_lattice = (lattice_rows[:, None] * cols + lattice_cols[None, :]).ravel()
    coarse = PixelGeometry(geometry.point[on_lattice], geometry.obj[on_lattice], geometry.position[on_lattice],
                           geometry.normal[on_lattice], len(lattice_cols), geometry.footprint[on_lattice] * lattice,
                           geometry.depth[on_lattice])
    ratio = np.zeros((len(geometry.point), open_values.shape[1]))
    known = np.zeros(len(geometry.point), bool)
    seen = coarse.visible_in_point_order()
    known[on_lattice[seen]] = True
    # the pixels between: the four lattice pixels around each; past the last lattice row (or
    # column) the last two, extrapolated linearly (t in [1, 2): the weights go negative)
    _, guarded = geometry.edges(angle)
    pix = np.nonzero((geometry.point >= 0) & ~known)[0]
    r, c = np.divmod(pix, cols)

    def axis(k, last):
        k0 = (k // lattice) * lattice
        past = k0 + lattice > last
        lo = np.where(past, np.maximum(k0 - lattice, 0), k0)
        hi = np.where(past, k0, k0 + lattice)
        t = np.where(hi > lo, (k - lo) / lattice, 0.0)
        # (alone: past the only lattice row or column, with nothing to extrapolate from)
        return lo, hi, t[:, None], past & (k > k0), (hi == lo) & (k > k0)

    r_lo, r_hi, ty, past_r, alone_r = axis(r, lattice_rows[-1])
    c_lo, c_hi, tx, past_c, alone_c = axis(c, lattice_cols[-1])
    corners = np.stack([r_lo * cols + c_lo, r_lo * cols + c_hi, r_hi * cols + c_lo, r_hi * cols + c_hi], axis=1)
    wt = np.hstack([(1 - ty) * (1 - tx), (1 - ty) * tx, ty * (1 - tx), ty * tx])
    weighs = wt != 0
    same = geometry.compatible(pix, corners, angle) & known[corners] & weighs
    inner_r, inner_c = (r % lattice != 0) & ~past_r, (c % lattice != 0) & ~past_c
    extrapolated = past_r | past_c
    usable = np.where(extrapolated, ~guarded[pix] & np.all(same == weighs, axis=1),
                      (_on_both_sides(same, inner_r, inner_c) | ~guarded[pix]) & same.any(axis=1))
    usable &= ~alone_r & ~alone_c
    # of the rest, a pixel off every lattice row and column takes its computed neighbours one
    # step away instead where it can (`_from_neighbours`): a surface one pixel wide between
    # lattice columns is computed on the lattice rows only, not at every pixel
    off_lines = ~usable & (r % lattice != 0) & (c % lattice != 0)
    on_lines = pix[~usable & ~off_lines]
    near, near_weights, near_ok = _from_neighbours(geometry, rows, pix[off_lines], on_lines, angle)
    nearby = pix[off_lines][near_ok]
    between = np.sort(np.concatenate([on_lines, pix[off_lines][~near_ok]]))
    # which pixels between are computed follows from the G-buffer alone, so they ride along
    # with the coarse image's first call (one call fewer: each call's first batch waits for
    # its candidate lists)
    between_points = geometry.point[between]
    between_values = []
    # the pixels that take their neighbours' mean are judged once the neighbours are computed
    # (the first call): where those disagree by more than the rule's tolerance, the pixel is
    # computed in the next call that the coarse image makes anyway (else in one of its own)
    tolerance = RULES[rule][1]
    own_allowance = None if allowance is None else np.asarray(allowance, float)[nearby]
    disagree = []

    def judge():
        # (the neighbours that weigh are computed pixels between; the others are masked below)
        neighbour = np.minimum(np.searchsorted(between, near[near_ok]), len(between) - 1)
        neighbour_ratio = _ratio(between_values[0][neighbour], open_values[between_points[neighbour]])
        scale = open_values[geometry.point[nearby]]
        extra = 0.0 if own_allowance is None else _in_units_of(own_allowance, scale)
        ok = _spread_within(neighbour_ratio, near_weights[near_ok] > 0, scale, extra, tolerance, floor)
        disagree.append(nearby[~ok])
        return geometry.point[nearby[~ok]]

    def sky_and_between(points):
        extra = None
        if not between_values and len(between_points):
            extra = between_points
        elif between_values and len(nearby) and not disagree:
            extra = judge()
        if extra is None or not len(extra):
            return sky(points)
        values = sky(np.concatenate([points, extra]))
        (between_values if extra is between_points else disagree).append(values[len(points):])
        return values[:len(points)]

    coarse_allowance = None
    if allowance is not None:
        coarse_allowance = _least_within(np.asarray(allowance, float).reshape(rows, cols, -1), lattice - 1)
        coarse_allowance = coarse_allowance.reshape(rows * cols, -1)[on_lattice]
    coarse_values, counts = adaptive_skylight(coarse, len(lattice_rows), max(stride // lattice, 1), rule,
                                              sky_and_between, open_values, floor, allowance=coarse_allowance)
    ratio[on_lattice[seen]] = _ratio(coarse_values, open_values[coarse.point[seen]])
    w = np.where(same, wt, 0.0)[usable]
    w /= w.sum(axis=1, keepdims=True)  # (extrapolated: every weighing corner is used, they sum to 1)
    ratio[pix[usable]] = np.einsum("nc,ncq->nq", w, ratio[corners[usable]])
    if len(between):
        if not between_values:  # (no lattice pixel was computed: nothing to ride along with)
            between_values.append(sky(between_points))
            counts["sky_point_calls"] += 1
        ratio[between] = _ratio(between_values[0], open_values[between_points])
    ratio[nearby] = np.einsum("nc,ncq->nq", near_weights[near_ok], ratio[near[near_ok]])
    if len(nearby):
        if not disagree:  # (the coarse image made no call after its first)
            judge()
            if len(disagree[0]):
                disagree.append(sky(geometry.point[disagree[0]]))
                counts["sky_point_calls"] += 1
        if len(disagree[0]):
            ratio[disagree[0]] = _ratio(disagree[1], open_values[geometry.point[disagree[0]]])
    recomputed = int(len(disagree[0])) if disagree else 0
    counts["sky_points"] += int(len(between)) + recomputed
    counts["sky_points_between_lattice"] = int(len(between)) + recomputed
    counts["between_lattice_from_neighbours"] = int(len(nearby)) - recomputed
    counts["between_lattice_recomputed"] = recomputed
    visible = geometry.visible_in_point_order()
    counts["interpolated_points"] = int(len(visible) - counts["sky_points"])
    return ratio[visible] * open_values, counts


def _from_neighbours(geometry: PixelGeometry, rows, pixels, computed, angle):
    """How pixels (m,) between lattice pixels that no lattice pixel serves take the `computed`
    pixels among their four neighbours (up, down, left, right) instead: along each axis where
    both neighbours are computed and lie on the pixel's own surface (`PixelGeometry.compatible`),
    their mean (the mean of both axes where both qualify). Interpolation only, never a value
    carried from one side: exact on a linear field, and at a border it runs along the border,
    not toward it. Returns ((m, 4) neighbour indices, (m, 4) weights, (m,) bool: which pixels
    can, before `lattice_skylight` judges the neighbours' values). The neighbours lie one pixel
    step from the pixel, not a lattice step: this adds less than the lattice's own
    interpolation does."""
    cols = geometry.cols
    is_computed = np.zeros(len(geometry.point), bool)
    is_computed[computed] = True
    r, c = np.divmod(pixels, cols)
    steps = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    inside = np.stack([(r + dr >= 0) & (r + dr < rows) & (c + dc >= 0) & (c + dc < cols) for dr, dc in steps], axis=1)
    near = np.stack([np.clip(r + dr, 0, rows - 1) * cols + np.clip(c + dc, 0, cols - 1) for dr, dc in steps], axis=1)
    same = inside & is_computed[near]
    if len(pixels):
        same &= geometry.compatible(pixels, near, angle)
    use = np.column_stack([same[:, 0] & same[:, 1]] * 2 + [same[:, 2] & same[:, 3]] * 2)
    ok = use.any(axis=1)
    weights = np.where(use, 1.0, 0.0)
    weights[ok] /= weights[ok].sum(axis=1, keepdims=True)
    return near, weights, ok


def _spread_within(corner_ratio, weight_mask, free_scale, extra, tolerance, floor) -> np.ndarray:
    """(m,) bool: the spread of the weighing corners' (ratio x open value) within `tolerance`
    of the largest plus `extra` ((m, DECISIVE) W/m^2, the allowance), or of `floor`, per cell
    (or pixel): corner_ratio (m, k, c), weight_mask (m, k), free_scale (m, c) the open-sky
    values that the ratios are taken in; judged on the first DECISIVE quantities only."""
    values = (corner_ratio * free_scale[:, None, :])[..., :DECISIVE]
    big = np.where(weight_mask[..., None], values, -np.inf).max(axis=1)
    small = np.where(weight_mask[..., None], values, np.inf).min(axis=1)
    return np.all(big - small <= tolerance * np.maximum(big + extra, floor[None, :DECISIVE]), axis=1)


def _on_both_sides(same, inner_r, inner_c) -> np.ndarray:
    """(m,) bool: for pixels (m,) with corners (m, 4) in `Cells.corners` order, of which `same`
    lie on the pixel's surface: along each axis the pixel lies strictly between its corners on
    (inner_r, inner_c), a corner of its surface on each side."""
    ok = ~inner_r | ((same[:, 0] | same[:, 1]) & (same[:, 2] | same[:, 3]))
    return ok & (~inner_c | ((same[:, 0] | same[:, 2]) & (same[:, 1] | same[:, 3])))


def _mixes_closed(corner_ratio, weight_mask) -> np.ndarray:
    """(m,) bool: sets of corners (m, k, c) (those of `weight_mask` (m, k)) that mix closed
    points (no decisive quantity above 0) with points that receive some sky."""
    closed = ~np.any(corner_ratio[..., :DECISIVE] > 0, axis=-1)
    return np.any(closed & weight_mask, axis=1) & np.any(~closed & weight_mask, axis=1)


def sun_allowance(geometry: PixelGeometry, sun, open_values, exempt=None) -> np.ndarray:
    """(n_pix, DECISIVE): the allowance of `adaptive_skylight` from the sun's irradiance `sun`
    (n, DECISIVE) W/m^2 at the visible points (point order) and their open-sky values
    (n, >= DECISIVE): E_sun over the open sky per channel; inf where no sky can reach (no
    skylight error is possible there) and on the background; 0 at the points of `exempt`
    ((n,) bool), which keep the skylight's own tolerance."""
    allow = np.full((len(geometry.point), DECISIVE), np.inf)
    seen = np.nonzero(geometry.point >= 0)[0]
    pts = geometry.point[seen]
    free = open_values[pts, :DECISIVE]
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(free > 0, sun[pts, :DECISIVE] / np.where(free > 0, free, 1.0), np.inf)
    if exempt is not None:
        share[exempt[pts]] = 0.0
    allow[seen] = share
    return allow


def _in_units_of(allow, scale) -> np.ndarray:
    """An allowance (m, DECISIVE), a share of the open sky, in W/m^2 of the open-sky values
    `scale` (m, >= DECISIVE) (inf stays inf: no sky, no error)."""
    finite = np.isfinite(allow)
    return np.where(finite, np.where(finite, allow, 0.0) * scale[..., :DECISIVE], np.inf)


def _least_within(image, radius) -> np.ndarray:
    """The least of `image` (rows, cols, q) within `radius` pixels along each axis (a square
    window, clipped at the image's sides)."""
    out = image
    for axis in (0, 1):
        pad = [(0, 0)] * image.ndim
        pad[axis] = (radius, radius)
        padded = np.pad(out, pad, constant_values=np.inf)
        windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * radius + 1, axis=axis)
        out = windows.min(axis=-1)
    return out


def _least_in_cells(cells: Cells, cols, per_pixel) -> np.ndarray:
    """(n, q): the least of `per_pixel` (n_pix, q) over each cell's pixels."""
    out = np.zeros((len(cells), per_pixel.shape[1]))
    for sel, flat, _, _ in _cell_pixels(cells, cols):
        out[sel] = per_pixel[flat].min(axis=1)
    return out


def _touches(cells: Cells, cols, mask) -> np.ndarray:
    """(n,) bool: cells with a pixel where `mask` (n_pix,) is set."""
    out = np.zeros(len(cells), bool)
    for sel, flat, _, _ in _cell_pixels(cells, cols):
        out[sel] = mask[flat].any(axis=1)
    return out


def _ratio(value, free):
    """value / free, 0 where nothing is open (no sky reaches that quantity)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(free > 0, value / np.where(free > 0, free, 1.0), 0.0)
