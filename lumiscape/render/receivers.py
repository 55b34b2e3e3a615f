"""Receivers: irradiance at many points in chunks (`light_receivers`), adaptive points on
receiver grids, and receivers that lie inside solids (issue: hardening).

A grid (`--grid`: a regular lattice on one plane, one normal) is an image of receivers: with
``render.point_stride`` above 1 its skylight is computed at adaptive points and interpolated
between them by the rule of `interpolation` (the renderer's), over `GridGeometry`. Where a
pixel's surface changes, a receiver's changes what it faces along its normal (a roof, a
canopy, the terrain overhead): cells are split there, never interpolated across. Receivers
that see no sky at all are never interpolated with lit ones, so that the inside test below
finds the same receivers as with every one computed. The sun is computed at every receiver.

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
is not recognised (its receivers count as shade, as before). The ray cast is vectorised over
receivers (`behind_every_axis_surface`). Frame: world, metres.
"""
from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from lumiscape.arrays import triangle_bounds
from lumiscape.render.interpolation import PixelGeometry

#: The axis rays of the test (axis, sign).
RAYS = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0))

def behind_every_axis_surface(vertices, triangles, points, max_pairs=2_000_000) -> np.ndarray:
    """(n,) bool: each of `points` (n, 3) lies inside the solids by the module's rule: along
    each of the five axis rays +-x, +-y, +z, counting the triangles met in order of distance
    (ties in triangle order), +1 for one seen from behind (leaving a solid) and -1 for one seen
    from the front (entering one), the count becomes positive somewhere. From outside, every
    solid is entered before it is left, so the count never does; overlapping closed meshes (the
    town's houses overlap, and each is walls plus a roof) and open surfaces met later (terrain)
    change nothing. Float64, vectorised over points: a ray's candidates are the triangles whose
    bounding box holds the point's two other coordinates, found through bins on the plane across
    the axis; only the points still inside go on to the next axis."""
    points = np.asarray(points, float)
    inside = np.ones(len(points), bool)
    if len(points) == 0 or len(triangles) == 0:
        return ~inside
    corners = np.asarray(vertices, float)[np.asarray(triangles)]
    lo, hi = triangle_bounds(corners)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    for axis in (0, 1, 2):
        todo = np.nonzero(inside)[0]
        if not len(todo):
            break
        u, v = [b for b in range(3) if b != axis]
        verdict = np.ones(len(todo), bool)
        for chunk, pair_point, tri in _axis_candidates(points[todo][:, [u, v]], lo[:, [u, v]], hi[:, [u, v]],
                                                       max_pairs):
            p = points[todo[chunk]][pair_point]
            for ray_axis, sign in RAYS:
                if ray_axis != axis:
                    continue
                ahead = hi[tri, axis] >= p[:, axis] if sign > 0 else lo[tri, axis] <= p[:, axis]
                t, facing = _axis_hits(corners[tri[ahead]], normals[tri[ahead]], p[ahead], axis, u, v, sign)
                hit = np.isfinite(t) & (t > 1e-9)
                owner, tri_hit, t, steps = pair_point[ahead][hit], tri[ahead][hit], t[hit], np.sign(facing[hit])
                order = np.lexsort((tri_hit, t, owner))
                owner, steps = owner[order], steps[order]
                left_more = np.zeros(len(chunk), bool)
                if len(owner):
                    starts = np.nonzero(np.r_[True, owner[1:] != owner[:-1]])[0]
                    total = np.cumsum(steps)
                    before = np.where(starts > 0, total[starts - 1], 0.0)
                    # the count within a point's own hits: the running total less what came before
                    left_more[owner[starts]] = np.maximum.reduceat(total, starts) > before
                verdict[chunk] &= left_more
        inside[todo] = verdict
    return inside


def _axis_candidates(pts_uv, lo_uv, hi_uv, max_pairs):
    """Yield (chunk: indices into the points, pair_point: indices into the chunk, tri: triangle
    ids) for every (point, triangle) whose bounding box, on the plane across the axis (coordinates
    (u, v)), holds the point; every point's pairs in one chunk of at most about `max_pairs`."""
    n = len(pts_uv)
    p_lo, p_hi = pts_uv.min(axis=0), pts_uv.max(axis=0)
    bins = int(np.clip(np.sqrt(n), 1, 512))
    size = np.where(p_hi > p_lo, (p_hi - p_lo) / bins, 1.0)
    meets = np.all((hi_uv >= p_lo) & (lo_uv <= p_hi), axis=1)
    tris = np.nonzero(meets)[0]
    b_lo = np.clip(np.floor((lo_uv[tris] - p_lo) / size), 0, bins - 1).astype(np.int64)
    b_hi = np.clip(np.floor((hi_uv[tris] - p_lo) / size), 0, bins - 1).astype(np.int64)
    span = b_hi - b_lo + 1
    per_tri = span[:, 0] * span[:, 1]
    owner = np.repeat(np.arange(len(tris)), per_tri)
    local = _places_in_runs(per_tri)
    cell = (b_lo[owner, 0] + local % span[owner, 0]) * bins + b_lo[owner, 1] + local // span[owner, 0]
    order = np.argsort(cell, kind="stable")
    cell_tris = tris[owner[order]]
    cell_start = np.searchsorted(cell[order], np.arange(bins * bins + 1))
    p_cell = np.clip(np.floor((pts_uv - p_lo) / size), 0, bins - 1).astype(np.int64)
    p_cell = p_cell[:, 0] * bins + p_cell[:, 1]
    count = cell_start[p_cell + 1] - cell_start[p_cell]
    ends = np.cumsum(count)
    start = 0
    while start < n:
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + max_pairs, side="right")), start + 1)
        chunk = np.arange(start, stop)
        k = count[chunk]
        pair_point = np.repeat(np.arange(len(chunk)), k)
        offset = _places_in_runs(k)
        tri = cell_tris[cell_start[p_cell[chunk]][pair_point] + offset]
        q = pts_uv[chunk][pair_point]
        held = np.all((lo_uv[tri] <= q) & (hi_uv[tri] >= q), axis=1)
        yield chunk, pair_point[held], tri[held]
        start = stop


def _places_in_runs(counts):
    """(sum(counts),) int: 0 .. counts[i] - 1 for each run i, one after another (the place of
    each item of a ragged expansion ``np.repeat(np.arange(len(counts)), counts)`` in its run)."""
    counts = np.asarray(counts, np.int64)
    return np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)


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


def front_objects(vertices, triangles, triangle_object, points, shape, normal, max_pairs=4_000_000) -> np.ndarray:
    """(n,) int: for each receiver of a regular grid (`points` (n, 3) world m, row-major in
    `shape` (rows, cols), one shared unit `normal`), the scene object of the nearest triangle
    that the ray from the receiver along its normal meets (strictly in front of the grid's
    plane), or -1 where it meets none. A numpy rasterisation of the triangles, projected along
    the normal onto the grid's lattice (edge-on triangles, such as the walls over a ground grid,
    cover no receiver); a lattice point on a triangle's edge counts as covered."""
    rows, cols = shape
    out = np.full(len(points), -1, np.int64)
    nearest = np.full(len(points), np.inf)
    if len(triangles) == 0:
        return out
    vc, vr, vw = _lattice_coordinates(vertices, points, shape, normal)
    tri = np.asarray(triangles, np.int64)
    c, r, w = vc[tri], vr[tri], vw[tri]  # (t, 3)
    area = (c[:, 1] - c[:, 0]) * (r[:, 2] - r[:, 0]) - (c[:, 2] - c[:, 0]) * (r[:, 1] - r[:, 0])
    c_lo = np.maximum(np.ceil(c.min(1) - 1e-9), 0)
    c_hi = np.minimum(np.floor(c.max(1) + 1e-9), cols - 1)
    r_lo = np.maximum(np.ceil(r.min(1) - 1e-9), 0)
    r_hi = np.minimum(np.floor(r.max(1) + 1e-9), rows - 1)
    keep = (w.max(1) > 0) & (np.abs(area) > 1e-12) & (c_hi >= c_lo) & (r_hi >= r_lo)
    idx = np.nonzero(keep)[0]
    nc = (c_hi - c_lo + 1)[idx].astype(np.int64)
    nr = (r_hi - r_lo + 1)[idx].astype(np.int64)
    pairs = nc * nr
    ends = np.cumsum(pairs)
    start = 0
    while start < len(idx):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + max_pairs, side="right"))
        stop = max(stop, start + 1)
        sel, k = idx[start:stop], pairs[start:stop]
        t = np.repeat(np.arange(len(sel)), k)
        local = _places_in_runs(k)
        cc = c_lo[sel][t] + local % nc[start:stop][t]
        rr = r_lo[sel][t] + local // nc[start:stop][t]
        tc, tr, tw, ta = c[sel][t], r[sel][t], w[sel][t], area[sel][t]
        # barycentric weights of the lattice point in the projected triangle
        b1 = ((cc - tc[:, 0]) * (tr[:, 2] - tr[:, 0]) - (tc[:, 2] - tc[:, 0]) * (rr - tr[:, 0])) / ta
        b2 = ((tc[:, 1] - tc[:, 0]) * (rr - tr[:, 0]) - (cc - tc[:, 0]) * (tr[:, 1] - tr[:, 0])) / ta
        b0 = 1.0 - b1 - b2
        eps = -1e-9
        inside = (b0 >= eps) & (b1 >= eps) & (b2 >= eps)
        height = b0 * tw[:, 0] + b1 * tw[:, 1] + b2 * tw[:, 2]
        hit = inside & (height > 0)
        flat = (rr * cols + cc).astype(np.int64)[hit]
        height, owner = height[hit], sel[t[hit]]
        order = np.lexsort((height, flat))
        flat, height, owner = flat[order], height[order], owner[order]
        first = np.r_[True, flat[1:] != flat[:-1]]
        flat, height, owner = flat[first], height[first], owner[first]
        nearer = height < nearest[flat]
        nearest[flat[nearer]] = height[nearer]
        out[flat[nearer]] = np.asarray(triangle_object)[owner[nearer]]
        start = stop
    return out


def grid_plane_cuts(vertices, triangles, points, shape, normal):
    """Where surfaces cross a regular grid's plane between neighbouring receivers: (across
    (rows, cols - 1) bool: the segment from receiver (r, c) to (r, c + 1) meets a triangle;
    down (rows - 1, cols) bool: the one from (r, c) to (r + 1, c) does). `points` (n, 3) world m,
    row-major in `shape` (rows, cols), on one plane of unit `normal`. A triangle that straddles
    the plane meets it in a segment; the lattice edges that segment crosses are cut (numpy, in the
    grid's lattice coordinates; a segment that runs along a lattice line cuts the edges across
    it). Triangles touching the plane without crossing it cut nothing."""
    rows, cols = shape
    across = np.zeros((rows, max(cols - 1, 0)), bool)
    down = np.zeros((max(rows - 1, 0), cols), bool)
    if len(triangles) == 0:
        return across, down
    vc, vr, vw = _lattice_coordinates(vertices, points, shape, normal)
    lat = np.stack([vc, vr], axis=1)  # (column, row) of each vertex
    tri = np.asarray(triangles, np.int64)
    tw = vw[tri]
    tri, tw = tri[(tw.min(1) < 0) & (tw.max(1) > 0)], tw[(tw.min(1) < 0) & (tw.max(1) > 0)]
    # the two points where the triangle's edges cross the plane (an edge from a vertex on the
    # plane counts at that vertex; of three such points two coincide)
    crossing = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        wi, wj = tw[:, i], tw[:, j]
        meets = (wi < 0) != (wj < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(meets, wi / (wi - wj), np.nan)
        crossing.append(lat[tri[:, i]] + s[:, None] * (lat[tri[:, j]] - lat[tri[:, i]]))
    crossing = np.stack(crossing, axis=1)  # (t, 3, 2), NaN where an edge does not cross
    valid = np.isfinite(crossing[..., 0])
    k = np.arange(len(tri))
    A = crossing[k, np.argmax(valid, axis=1)]
    B = crossing[k, 2 - np.argmax(valid[:, ::-1], axis=1)]
    _mark_crossed(A, B, across, fixed=1)
    _mark_crossed(A, B, down, fixed=0)
    return across, down


def _mark_crossed(A, B, out, fixed):
    """Mark in `out` the lattice edges that the segments A-B ((m, 2) lattice (column, row))
    cross. fixed 1: the edges along rows (`out` (rows, cols - 1)): each integer row the segment
    spans, at the column where it meets it; fixed 0: the edges along columns."""
    along = 1 - fixed
    lines, edges = (out.shape[0], out.shape[1]) if fixed == 1 else (out.shape[1], out.shape[0])
    a_f, b_f = A[:, fixed], B[:, fixed]
    lo = np.maximum(np.ceil(np.minimum(a_f, b_f)), 0)
    hi = np.minimum(np.floor(np.maximum(a_f, b_f)), lines - 1)
    count = np.where((hi >= lo) & (a_f != b_f), hi - lo + 1, 0).astype(np.int64)
    owner = np.repeat(np.arange(len(A)), count)
    line = lo[owner] + _places_in_runs(count)
    s = (line - a_f[owner]) / (b_f[owner] - a_f[owner])
    at = A[owner, along] + s * (B[owner, along] - A[owner, along])
    edge = np.floor(at)
    ok = (edge >= 0) & (edge < edges)
    line, edge = line[ok].astype(np.int64), edge[ok].astype(np.int64)
    if fixed == 1:
        out[line, edge] = True
    else:
        out[edge, line] = True


def _lattice_coordinates(vertices, points, shape, normal):
    """(column, row, height) of each vertex (n,) in a regular grid's lattice: the column and row
    steps are the grid's own (a grid of one row or column gets the step across it at right
    angles to the other and the normal), the height is metres along the unit `normal` above
    the grid's plane."""
    rows, cols = shape
    points = np.asarray(points, float)
    n = np.asarray(normal, float)
    p0 = points[0]
    du = points[1] - p0 if cols > 1 else None
    dv = points[cols] - p0 if rows > 1 else None
    if du is None and dv is None:
        du, dv = np.eye(3)[np.argsort(np.abs(n))[:2]]
    elif du is None:
        du = np.cross(n, dv)
    elif dv is None:
        dv = np.cross(n, du)
    rel = np.asarray(vertices, float) - p0
    return rel @ du / (du @ du), rel @ dv / (dv @ dv), rel @ n


@dataclass
class GridGeometry(PixelGeometry):
    """A receiver grid seen as an image for the adaptive points (`interpolation`): every
    receiver is a "pixel" with its own point, world position and normal; its "object" is the
    one the receiver faces along its normal (`front_objects`; one more id where it faces
    none), so that cells are split where a roof, a canopy or the terrain begins overhead (a
    ground grid) or where another building begins across the street (a facade grid). Surfaces
    that cross the grid's plane between two receivers (a fence, a free-standing wall, a trunk:
    `grid_plane_cuts`) split cells too, and no receiver takes a value from across one.
    Guarded (never extrapolated toward, `PixelGeometry.edges`): receivers next to another
    object, diagonals included, or to a cut. Footprint: the grid's largest spacing, m; no
    depth."""

    cuts: tuple = ()  # (across (rows, cols - 1), down (rows - 1, cols)) bool, `grid_plane_cuts`

    def __post_init__(self):
        # summed-area tables of the cuts, for `cut_between`
        self._tables = tuple(np.pad(np.cumsum(np.cumsum(a.astype(np.int64), 0), 1), ((1, 0), (1, 0)))
                             for a in self.cuts)

    @classmethod
    def of_grid(cls, scene, points, normals, shape) -> "GridGeometry":
        points, normals = np.asarray(points, float), np.asarray(normals, float)
        n = len(points)
        obj = front_objects(scene.vertices, scene.triangles, scene.triangle_object, points, shape, normals[0])
        obj = np.where(obj >= 0, obj, len(scene.objects))
        rows, cols = shape
        spacing = max(np.linalg.norm(points[1] - points[0]) if cols > 1 else 0.0,
                      np.linalg.norm(points[cols] - points[0]) if rows > 1 else 0.0)
        cuts = grid_plane_cuts(scene.vertices, scene.triangles, points, shape, normals[0])
        return cls(np.arange(n), obj, points, normals, cols, np.full(n, spacing), np.zeros(n), cuts)

    def cut_between(self, r0, c0, r1, c1) -> np.ndarray:
        """(m,) bool: a cut lattice edge joins two receivers of the rectangle rows r0..r1,
        columns c0..c1 (inclusive; arrays, r0 <= r1 and c0 <= c1)."""
        sa, sd = self._tables
        across = sa[r1 + 1, c1] - sa[r0, c1] - sa[r1 + 1, c0] + sa[r0, c0]  # edges (r, c)-(r, c + 1), c < c1
        down = sd[r1, c1 + 1] - sd[r0, c1 + 1] - sd[r1, c0] + sd[r0, c0]  # edges (r, c)-(r + 1, c), r < r1
        return (across > 0) | (down > 0)

    def uniform(self, cells, angle_deg):
        ok, empty = super().uniform(cells, angle_deg)
        return ok & ~self.cut_between(cells.r0, cells.c0, cells.r1, cells.c1), empty

    def compatible(self, pixels, corners, angle_deg) -> np.ndarray:
        ok = super().compatible(pixels, corners, angle_deg)
        pr, pc = np.divmod(np.asarray(pixels)[:, None], self.cols)
        cr, cc = np.divmod(np.asarray(corners), self.cols)
        pr, pc = np.broadcast_to(pr, cr.shape), np.broadcast_to(pc, cc.shape)
        return ok & ~self.cut_between(np.minimum(pr, cr), np.minimum(pc, cc), np.maximum(pr, cr), np.maximum(pc, cc))

    def edges(self, angle_deg):
        """(contact, guarded): no contact receivers (a grid has no surface of its own to meet
        another); guarded: receivers with a neighbour (diagonals included) that faces another
        object, and receivers at either end of a cut."""
        rows, cols = len(self.point) // self.cols, self.cols
        obj = self.obj.reshape(rows, cols)
        border = np.zeros((rows, cols), bool)
        for a, b in (((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                     ((slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
            differ = obj[a] != obj[b]
            border[a] |= differ
            border[b] |= differ
        across, down = self.cuts
        border[:, :-1] |= across
        border[:, 1:] |= across
        border[:-1] |= down
        border[1:] |= down
        guarded = border.copy()  # and their 8-neighbours: a receiver diagonal to another
        for dr in (-1, 0, 1):  # surface takes no corner from beyond it either
            for dc in (-1, 0, 1):
                guarded[max(dr, 0):rows + min(dr, 0), max(dc, 0):cols + min(dc, 0)] |= \
                    border[max(-dr, 0):rows + min(-dr, 0), max(-dc, 0):cols + min(-dc, 0)]
        return np.zeros(rows * cols, bool), guarded.ravel()


def grid_is_adaptive(options, shape, normals) -> bool:
    """Whether a grid's skylight is taken at adaptive points: `render.point_stride` above 1, a
    grid of at least 3 x 3 receivers sharing one normal."""
    rows, cols = shape
    return options.point_stride > 1 and rows >= 3 and cols >= 3 and bool(np.all(normals == normals[0]))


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


def light_receivers(gl, scene, illum, points, normals, options, timings, quiet=True, chunk=RECEIVER_CHUNK,
                    grid_shape=None):
    """Irradiance at receivers (n, 3) world m with unit normals, chunk by chunk (a generator
    of `ReceiverChunk`s in order): the culling index is built once, each chunk gets its own
    candidate lists, passes and inside test (on a worker thread, beside the next chunk's passes),
    and only its results are kept. A progress bar on
    stderr follows the passes over all receivers.

    grid_shape: (rows, cols) when the receivers are a regular grid in row-major order (`--grid`).
    With ``render.point_stride`` above 1 (the `default` and `draft` presets) the grid's skylight
    is then taken at adaptive points and interpolated between them, as an image's is
    (`interpolation`, over `GridGeometry`), before the first chunk; the sun is still computed
    at every receiver."""
    from lumiscape.render.effects import plan_effects
    from lumiscape.render.points import PointLighting
    from lumiscape.render.timings import Progress

    points, normals = np.asarray(points, float), np.asarray(normals, float)
    if options.framebuffer_size is None:
        options = dataclasses.replace(options, framebuffer_size=RECEIVER_FRAMEBUFFER_SIZE)
    lighting = _ReceiverLighting(gl, scene, illum, points, normals, options, timings)
    sky, adaptive_counts = None, {}
    plan = plan_effects(scene, illum, options.forced_effects, None)
    if (grid_shape is not None and grid_is_adaptive(options, grid_shape, normals) and plan.runs("skylight")
            and plan.runs("sky_occlusion") and len(points)):
        sky, adaptive_counts = _adaptive_grid_skylight(lighting, scene, illum, points, normals, options,
                                                       grid_shape, chunk, quiet)
    bar = Progress(len(points), "receivers" if sky is None else "sun at receivers", quiet)
    # Each chunk's inside test (CPU only) runs on a worker thread while the next chunk's passes
    # run on this one; a chunk is handed on once its test is done, in order.
    waiting = None  # the chunk before: (rows, its lighting, E_sky, E_sun, its inside test's future)
    with ThreadPoolExecutor(1, thread_name_prefix="lumiscape-inside") as pool:
        try:
            for start in range(0, len(points), chunk):
                rows = slice(start, min(start + chunk, len(points)))
                reported = [0]

                def advance(n):
                    reported[0] += n
                    bar(n)

                if sky is None:
                    lit = lighting(rows, progress=advance)
                    # (the same keys as an adaptive grid's: every receiver's skylight computed)
                    lit.counts.update(sky_points=(rows.stop - rows.start) * plan.runs("skylight"), interpolated_points=0)
                else:
                    sun = lighting(rows, passes=("direct_light",))
                    counts = add_counts(dict(sun.counts), adaptive_counts) if start == 0 else sun.counts
                    lit = PointLighting(sky[rows], sun.E_sun, sun.sun_fraction, None, counts)
                bar(rows.stop - rows.start - reported[0])  # chunks without skylight passes
                E_sky, E_sun = lit.E_sky.sum(1), lit.E_sun.sum(1)
                test = pool.submit(inside_solids, scene, points[rows], (E_sky == 0) & (lit.sun_fraction == 0))
                if waiting is not None:
                    yield _finished(*waiting)
                waiting = (rows, lit, E_sky, E_sun, test)
            if waiting is not None:
                yield _finished(*waiting)
                waiting = None
        finally:
            if waiting is not None:  # the caller stopped early: no need to finish the last test
                waiting[-1].cancel()


def _finished(rows, lit, E_sky, E_sun, inside_test) -> ReceiverChunk:
    """A chunk's `ReceiverChunk` once its inside test is done."""
    return ReceiverChunk(rows, E_sky, E_sun, lit.sun_fraction, lit.lux, inside_test.result(), lit.counts)


class _ReceiverLighting:
    """`light_points` at a selection of the receivers, with their own candidate lists from one
    culling index (built on the first call)."""

    def __init__(self, gl, scene, illum, points, normals, options, timings):
        self.gl, self.scene, self.illum, self.options, self.timings = gl, scene, illum, options, timings
        self.points, self.normals = points, normals
        self.index = None

    def __call__(self, sel, passes=("skylight", "direct_light"), progress=None):
        from lumiscape.culling.candidates import CandidateSelector, CullingIndex
        from lumiscape.render.points import light_points

        scene, options, timings = self.scene, self.options, self.timings
        candidates = None
        if options.method == "proposed" and scene.n_polygons:
            with timings("candidate_limitation"):
                self.index = self.index or CullingIndex(scene, self.illum.box, options)
                candidates = CandidateSelector(scene, self.illum.box, options, self.points[sel], self.normals[sel],
                                               None, index=self.index)
            candidates.mark_booked()  # (booked by the block above)
        return light_points(self.gl, scene, self.illum, self.points[sel], self.normals[sel], options, timings,
                            candidates=candidates, progress=progress, passes=passes)


def _adaptive_grid_skylight(lighting, scene, illum, points, normals, options, shape, chunk, quiet):
    """E_sky (n, 3) W/m^2 at every receiver of a grid from adaptive points
    (`interpolation.adaptive_skylight` over `GridGeometry`), and the refinement's counts. The
    computed points are lit in chunks of at most `chunk`, and a progress bar counts them (their
    number is not known before). Enclosed receivers (no sky at all) are never interpolated
    with lit ones (``closed_apart``), so that the inside test sees the same zeros as with every
    receiver computed."""
    from lumiscape.box.illuminance import open_sky_irradiance
    from lumiscape.render.interpolation import FLOOR_SHARE, adaptive_skylight
    from lumiscape.render.timings import Progress

    with lighting.timings("other"):
        geometry = GridGeometry.of_grid(scene, points, normals, shape)
    with lighting.timings("illuminance_sky"):
        open_values = open_sky_irradiance(illum.box, normals[:1]).repeat(len(points), axis=0)
    bar = Progress(None, "skylight points", quiet)
    calls = {}

    def sky(which):
        out = np.empty((len(which), 3))
        for s in range(0, len(which), chunk):
            part = which[s:s + chunk]
            lit = lighting(part, passes=("skylight",), progress=bar)
            out[s:s + len(part)] = lit.E_sky
            add_counts(calls, {k: v for k, v in lit.counts.items() if k not in ("points", "effects")})
        return out

    floor = FLOOR_SHARE * illum.box.horizontal_sky_irradiance()
    values, counts = adaptive_skylight(geometry, shape[0], options.point_stride, options.interpolation, sky,
                                       open_values, floor, closed_apart=True)
    bar.close()
    return values, {**calls, **counts}


def add_counts(total: dict, counts: dict) -> dict:
    """Chunk counts added up (numbers summed; "points" too; other values kept from the last)."""
    for key, value in counts.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and key != "polygons":
            total[key] = total.get(key, 0) + value
        else:
            total[key] = value
    return total
