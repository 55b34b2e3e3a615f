"""Fewer occlusion candidates: the proposed method of the paper's §4 (Table 1 row
"candidate limitation").

Three reductions, each exact or conservative, each switchable (`RenderOptions`):

1. Behind-the-surface test (§4.1): a node of the scene tree whose bounding-box corners all lie
   behind the plane of the visible surface (a polygon's own vertices at the leaves) is not a
   candidate, with everything below it. Exact: the occlusion shader discards such fragments.
   The same test against the eye's horizontal plane (the site's ground hides what lies wholly
   below it, and the skylight passes discard those fragments) prunes the terrain around and
   below the point; for the sun it is made only while the whole disc is above the horizon.
2. Small-node replacement (eq. 2, Fig. 3): a node for which ``dS_je > l_R^2 / l_OR^2`` (dS_je the
   solid angle of the corner element of view volume j, the volume's smallest; l_R the node's
   bounding-box diagonal; l_OR the distance from the point to the box centre) is drawn as its
   bounding box's 12 triangles instead of its contents. l_R^2 / l_OR^2 never underestimates the
   box's solid angle where the test fires, so an element the node could cover is never missed;
   the box can only cover more (darker, §6: at most a few 8-bit levels).
3. c-planes (§4.2, Figs. 3-4): the 16 oriented planes through the box centre that bound the view
   volumes (6 diagonal planes x 2 sides + 4 of layer 2). For each, the scene is cut by parallel
   planes ``cplane_spacing`` apart; a vertex's index is ``floor(n . x / spacing)``, a polygon's
   (or box's) the largest of its vertices'. A polygon can touch point p's view volume only if its
   index is at least p's for every c-plane of that volume. Indices depend only on the sun: they
   are computed once per sun position. Exact (a conservative superset of what the volume sees).

Beyond the paper, near-first coverage culling (``RenderOptions.near_first``, exact): each
skylight tile's ranges are split by distance; those whose boxes lie `near_distance` or more
from the point are drawn in a second pass, and only where their box reaches the rectangle of the
pixels the first pass left open (`occlusion.DrawRanges`). Its distance test reuses the
traversal's l_OR.

Scene tree (§4.1, Fig. 2): root, then the scene file's group path (district/block/...), or, when
the file gives none, automatic spatial groups (objects binned on a grid of about sqrt(n) cells
per level, two levels), then objects, then polygons. Objects of more than `LEAF_TRIANGLES`
polygons get spatial patch nodes (median splits) between the object and its polygons, so that a
terrain of thousands of triangles is pruned piecewise. Polygons are tested through the boxes of
these leaves (at most `LEAF_TRIANGLES`) or of small subtrees (at most `EMIT_TRIANGLES`), which
are then drawn whole: one draw range instead of many, since an indirect command costs about
as much as a few dozen triangles. Both are conservative (a box's index bounds its polygons').

Sharing: the tiles of points with the same view volume, the same c-plane cell and the same
visible surface (for receivers given without one, the same plane: `shared_planes`) have the
same candidates, so they share one index range (one list, many indirect commands). The small-node test is made once per such group with the distance from the
node's centre to the group's nearest point, so it fires only where it would fire for every
member: as conservative as the per-point test of the paper, or more.

Frames and units: scene frame (world minus origin), metres; planes' normals world unit vectors.
"""
from __future__ import annotations

import threading
import time

import numpy as np

from lumiscape.box.parallelepiped import lift_offset
from lumiscape.culling.cplanes import CPlanes, default_cplane_spacing
from lumiscape.culling.draw_ranges import DrawRanges
from lumiscape.culling.geometry import BOX_FACES, LANE_LIMIT, box_corners, lanes_at_least, pack_lanes, small_node_bound
from lumiscape.culling.tree import EMIT_TRIANGLES, SceneTree

#: Two ranges of one list closer than this many polygons are drawn as one command. Measured on
#: the default scene (llvmpipe): 16 and 48 halve the commands but add more triangles than they
#: save, so only touching ranges merge.
MERGE_GAP_TRIANGLES = 0
#: Groups traversed at once: bounds the (group, node) frontier arrays to some tens of MB.
TRAVERSAL_GROUPS = 512
#: Near-first pass boundaries, in units of `near_distance`: (1,) draws two passes. Measured on
#: the default view (64 x 48): three passes at (0.5, 1.5) draw 8.5% fewer pairs but save only
#: 1-4% of the skylight occlusion time (a readback and an open-pixel test more per batch).
NEAR_BANDS = np.array([1.0])


def default_near_distance(scene_radius):
    """Scene-scale default for near-first coverage culling: a fifth of the scene radius
    (measured on the default scene: 60 m there; 30 to 150 m give the same time within 10%)."""
    return max(float(scene_radius) / 5.0, 1e-6)


def _static_pool(scene, tree) -> dict:
    """The static pool of vertex indices that every list is gathered from: the scene's
    triangles in leaf order, then the 12 triangles of each node's proxy box (`index_pool`,
    uint32; `proxy_base` where the proxies begin), and each node's triangle count."""
    leaf_sorted = np.asarray(scene.triangles, np.int64)[tree.tri_order].ravel()
    proxy = (len(scene.vertices) + 8 * np.arange(tree.n_nodes)[:, None, None] + BOX_FACES[None]).ravel()
    return {"subtree_triangles": tree.subtree_triangles(), "proxy_base": len(leaf_sorted),
            "index_pool": np.concatenate([leaf_sorted, proxy]).astype(np.uint32)}


def _node_geometry(scene, tree, origin) -> dict:
    """What follows from the tree's boxes alone (scene frame, metres): the proxy boxes' corner
    vertices, each node's diagonal and centre, centres and half sizes as columns (3, N) (the
    traversal gathers them one coordinate at a time, and numpy is fastest at one-dimensional
    gathers), float32 boxes rounded outwards (the near-first test, `occlusion.DrawRanges`), and
    the scene's vertices followed by the proxies'."""
    proxy_vertices = box_corners(tree.bb_lo, tree.bb_hi).reshape(-1, 3)
    centre = 0.5 * (tree.bb_lo + tree.bb_hi)
    return {"proxy_vertices": proxy_vertices, "diagonal": np.linalg.norm(tree.bb_hi - tree.bb_lo, axis=1),
            "node_centre": centre, "centre_columns": np.ascontiguousarray(centre.T),
            "half_columns": np.ascontiguousarray(0.5 * (tree.bb_hi - tree.bb_lo).T),
            "box_lo32": np.nextafter(tree.bb_lo.astype(np.float32), np.float32(-np.inf)),
            "box_hi32": np.nextafter(tree.bb_hi.astype(np.float32), np.float32(np.inf)),
            "all_vertices": np.concatenate([np.asarray(scene.vertices, float) - origin, proxy_vertices])}


class CullingIndex:
    """What the candidate tests need that depends only on the scene and the sun (§4.2: "computed
    once per sun position"): the scene tree, the c-plane indices of its boxes, the proxy boxes
    and the static index pool. Shared by every frame of a camera path; `refresh` re-indexes
    only the objects marked as moving (and their ancestors) after they move.
    """

    def __init__(self, scene, box, options, tree=None):
        """tree: the scene's `SceneTree` when the caller already has one (it depends on the
        geometry alone, so that many sun positions can share it, and it keeps the arrays that
        follow from it for them; not with moving objects, whose `refresh` drops those)."""
        t0 = time.perf_counter()
        self.box = box
        self.origin = scene.origin
        self.tree = tree if tree is not None else SceneTree(scene, self.origin)
        spacing = options.cplane_spacing or default_cplane_spacing(scene.radius)
        self.cplanes = CPlanes(box, self.tree, spacing) if options.cplanes else None
        self.triangles = np.asarray(scene.triangles, np.int64)
        # what depends on the tree (and the static geometry it was built from) alone is made
        # once for a tree that many sun positions share, and kept on it whole
        memo = self.tree.__dict__.get("_culling_arrays") if tree is not None else None
        if memo is None:
            memo = {**_static_pool(scene, self.tree), **_node_geometry(scene, self.tree, self.origin)}
            if tree is not None:
                self.tree.__dict__["_culling_arrays"] = memo
        self.__dict__.update(memo)
        self._derive(scene, np.arange(self.tree.n_nodes), geometry=False)
        # dS_je: the solid angle of each volume's corner element (its smallest), eq. 2
        from lumiscape.box.spherical import rectangle_solid_angle

        self.corner_element_solid_angle = np.array([
            float(rectangle_solid_angle(xs[0], xs[1], ys[0], ys[1], vol.distance))
            for vol in box.volumes for xs, ys in [vol.cell_edges()]])
        self.sun_clear_of_horizon = bool(np.arcsin(np.clip(box.frame[2][2], -1, 1)) > box.sun_radius_rad)
        self.seconds = time.perf_counter() - t0

    def _derive(self, scene, nodes, geometry=True):
        """Quantities of `nodes` that follow from their boxes: c-plane indices, and (with
        `geometry`) the nodes' proxies and sizes (`_node_geometry`)."""
        tree = self.tree
        if self.cplanes is not None:
            # each plane's index of the farthest point of each node's box along its normal
            lo, hi = tree.bb_lo[nodes], tree.bb_hi[nodes]
            normals = self.cplanes.normals
            farthest = 0.5 * (lo + hi) @ normals.T + 0.5 * (hi - lo) @ np.abs(normals).T
            if not hasattr(self, "node_index_by_volume"):
                self.cplanes.node_index = np.zeros((tree.n_nodes, len(self.cplanes.normals)), np.int64)
                self.node_index_by_volume = np.zeros((len(self.cplanes.volume_planes), tree.n_nodes, 4), np.int64)
            self.cplanes.node_index[nodes] = self.cplanes._index(farthest)
            for v, planes in enumerate(self.cplanes.volume_planes):  # each volume's own four planes
                self.node_index_by_volume[v, nodes] = self.cplanes.node_index[nodes][:, planes]
            self._pack_node_index()
        if geometry:
            self.__dict__.update(_node_geometry(scene, tree, self.origin))

    def _pack_node_index(self):
        """Each (volume, node)'s four c-plane indices as one uint64 of four 16-bit lanes, biased
        per volume and plane (`lane_floor`), so that the traversal tests all four planes with one
        subtraction (see `lanes_at_least`). Volumes whose indices span 2**15 or more (layer 3's
        fine cuts, or a very fine user spacing) are not packable and take the plain test."""
        idx = self.node_index_by_volume  # (V, N, 4)
        self.lane_floor = idx.min(axis=1) - 1  # (V, 4): below every node's index
        self.lane_ceil = idx.max(axis=1) + 1  # above every node's index
        self.packable = ((self.lane_ceil - self.lane_floor) < LANE_LIMIT).all(axis=1)
        biased = np.where(self.packable[:, None, None], idx - self.lane_floor[:, None, :], 0)
        self.packed_node_index = pack_lanes(biased).ravel()  # (V * N,)

    def pack_cells(self, volumes, cells):
        """Points' (or groups') cells `cells` (n, 4) in volumes `volumes` (n,), packed like the
        nodes'. A cell beyond every node's index is clamped just past it: the comparisons with
        every node stay the same. None if a volume is not packable."""
        if not self.packable[volumes].all():
            return None
        lo, hi = self.lane_floor[volumes], self.lane_ceil[volumes]
        return pack_lanes(np.clip(cells, lo, hi) - lo)

    def refresh(self, scene, objects) -> float:
        """Re-index after the objects `objects` (indices) moved in `scene.vertices`; seconds."""
        t0 = time.perf_counter()
        tree = self.tree
        tris = np.concatenate([np.arange(o.first_triangle, o.first_triangle + o.n_triangles)
                               for o in (scene.objects[i] for i in objects)] or [np.zeros(0, np.int64)])
        tree.tri_vertices[tris] = scene.vertices[self.triangles[tris]] - self.origin
        nodes = tree.refit(tris)
        tree.__dict__.pop("_culling_arrays", None)  # (a tree that moves is nobody else's)
        self._derive(scene, nodes)
        return time.perf_counter() - t0


class CandidateSelector:
    """Per-tile candidate lists for the occlusion passes (the proposed method).

    Uses a `CullingIndex` (built here unless one is given, e.g. shared by a camera path's
    frames) and the calculation points. `sky_lists` and `sun_lists` produce the index ranges
    that `OcclusionRenderer` draws. points, normals: world frame; surface_ids: the visible
    triangle of each point (points on the same triangle share its plane), or None: points with
    the same normal on one plane (`shared_planes`) share lists, as a grid of receivers does.
    """

    def __init__(self, scene, box, options, points, normals, surface_ids=None, index=None):
        t0 = time.perf_counter()
        self.box, self.options = box, options
        self.index = index or CullingIndex(scene, box, options)
        for name in ("origin", "tree", "cplanes", "subtree_triangles", "proxy_base", "index_pool",
                     "corner_element_solid_angle", "sun_clear_of_horizon"):
            setattr(self, name, getattr(self.index, name))
        lift = lift_offset(scene.radius)
        self.plane_margin = 0.25 * lift  # see `_node_passes`
        self.eyes = np.asarray(points, float) + lift * np.asarray(normals, float) - self.origin
        self.normals = np.asarray(normals, float)
        self.plane_offset = np.einsum("ij,ij->i", self.normals, self.eyes)
        self.surface = (shared_planes(self.normals, self.plane_offset, self.plane_margin) if surface_ids is None
                        else np.asarray(surface_ids, np.int64))
        self.near_distance = options.near_distance or default_near_distance(scene.radius)
        self.point_cells = self.cplanes.point_index(self.eyes) if self.cplanes else None
        self.counts = {"tree_nodes": int(self.tree.n_nodes), "tree_depth": self.tree.depth,
                       "cplanes": 0 if self.cplanes is None else int(len(self.cplanes.normals)),
                       "cplane_spacing_m": 0.0 if self.cplanes is None else self.cplanes.spacing,
                       "candidate_groups": 0, "candidate_triangles": 0, "proxy_boxes": 0}
        self.seconds = time.perf_counter() - t0 + (0.0 if index is not None else self.index.seconds)
        self._booked = 0.0  # of `seconds`, already booked to a Table 1 row by the caller
        self._lock = threading.Lock()

    def unbooked_seconds(self) -> float:
        """Seconds of candidate work since the last call (or `mark_booked`), for the caller to
        book to a Table 1 row; they count as booked from now on."""
        spent = self.seconds - self._booked
        self._booked = self.seconds
        return spent

    def mark_booked(self):
        """The caller has booked every second so far (it timed the work itself)."""
        self._booked = self.seconds

    # boxes follow the index (they change when moving objects are re-indexed)
    node_index_by_volume = property(lambda self: self.index.node_index_by_volume)
    proxy_vertices = property(lambda self: self.index.proxy_vertices)
    diagonal = property(lambda self: self.index.diagonal)
    node_centre = property(lambda self: self.index.node_centre)
    centre_columns = property(lambda self: self.index.centre_columns)
    half_columns = property(lambda self: self.index.half_columns)
    all_vertices = property(lambda self: self.index.all_vertices)

    @property
    def layer2(self):
        return len(self.box.volumes) - 2

    def sky_lists(self, point_ids, volumes):
        """Candidate ranges (`occlusion.DrawRanges`) for tiles (point_ids[i], volumes[i]) of the
        skylight pass; with near-first coverage culling on, ranges whose boxes lie at least
        `near_distance` from their points are marked for the second pass."""
        return self._lists(np.asarray(point_ids), np.asarray(volumes), horizon=True,
                           band_edges=self.near_distance * NEAR_BANDS if self.options.near_first else None)

    def sun_lists(self, subset):
        """A draw-list callable for the direct-light pass over points `subset`: layer 3 draws
        layer 2's candidates (§3 (2))."""
        subset = np.asarray(subset)

        def lists(local_ids, volumes):
            return self._lists(subset[np.asarray(local_ids)], np.full(len(local_ids), self.layer2),
                               horizon=self.sun_clear_of_horizon)

        return lists

    def classify_sun(self, subset):
        """(clear, hidden): bool arrays over `subset` of the points whose layer-3 pass can be
        skipped because the sun disc is certainly fully visible (fraction 1) or certainly fully
        hidden (fraction 0), exactly as the pass would find (an effect the scene does not call for is skipped).

        Clear: no polygon reaches layer 3's own narrow view volume. First the tree's boxes are
        tested against its four c-planes (cut finely; conservative), then every polygon of the
        surviving leaves exactly: in front of the receiver's plane, above the horizon (while the
        disc is) and inside all four planes. Hidden: one such polygon contains all four corner
        rays of the layer-3 window, which lies wholly in front of the receiver; being convex,
        it then covers every coverage sample of the disc. Small-node boxes are not used.
        """
        n = len(subset)
        if self.cplanes is None:
            return np.zeros(n, bool), np.zeros(n, bool)
        subset = np.asarray(subset)
        # down to the leaves: every polygon listed is tested one by one below, so the tree's
        # own tests should leave as few as they can
        lists = self._lists(subset, np.full(n, len(self.box.volumes) - 1),
                            horizon=self.sun_clear_of_horizon, small_node=False, emit_triangles=0)
        tile, first, count = lists.tile, lists.first, lists.count
        busy = np.zeros(n, bool)
        hidden = np.zeros(n, bool)
        n_tri = count // 3
        keep = n_tri > 0
        tile, first, n_tri = tile[keep], first[keep], n_tri[keep]
        planes = self.cplanes.normals[self.cplanes.volume_planes[-1]]  # (4, 3)
        corners = self.box.volume_corners(len(self.box.volumes) - 1)  # (4, 3) window corner rays
        window_in_front = (self.normals[subset] @ corners.T > 0.0).all(axis=1)
        eyes, normals = self.eyes[subset], self.normals[subset]
        centres, radii = self.tree.leaf_spheres()
        for a in range(0, len(tile), 4096):
            t, f, c = tile[a:a + 4096], first[a:a + 4096], n_tri[a:a + 4096]
            owner = np.repeat(t, c)
            offs = np.arange(c.sum()) - np.repeat(np.cumsum(c) - c, c)
            leaf_tri = np.repeat(f // 3, c) + offs  # the polygon's place in `tree.tri_order`
            # first each polygon's sphere against the receiver's plane and the four planes (a
            # sphere wholly behind one, with a margin for rounding, holds a polygon behind it):
            # most polygons of a wide list fail here, before their corners are gathered
            rel = centres[leaf_tri] - eyes[owner]
            reach = radii[leaf_tri] * (1.0 + 1e-9) + 1e-9 * np.abs(rel).sum(axis=1)
            near = np.einsum("mk,mk->m", rel, normals[owner]) + reach > 0.0
            if self.sun_clear_of_horizon:
                near &= rel[:, 2] + reach > 0.0
            near &= (rel @ planes.T + reach[:, None] >= 0.0).all(axis=1)
            sphere = np.nonzero(near)[0]
            owner, idx = owner[sphere], self.index_pool[3 * leaf_tri[sphere, None] + np.arange(3)]
            # then the exact tests in turn, each on the survivors of the one before; a polygon
            # passes a test if any corner does
            verts = self.all_vertices[idx] - eyes[owner][:, None, :]  # (m, 3, 3)
            d = np.einsum("mvk,mk->mv", verts, normals[owner])
            keep = np.nonzero((d[:, 0] > 0.0) | (d[:, 1] > 0.0) | (d[:, 2] > 0.0))[0]
            if self.sun_clear_of_horizon:
                z = verts[keep, :, 2]
                keep = keep[(z[:, 0] > 0.0) | (z[:, 1] > 0.0) | (z[:, 2] > 0.0)]
            for plane in planes:
                q = verts[keep] @ plane
                keep = keep[(q[:, 0] >= 0.0) | (q[:, 1] >= 0.0) | (q[:, 2] >= 0.0)]
            busy[owner[keep]] = True
            sel = keep[window_in_front[owner[keep]]]
            if len(sel):
                covers = _rays_hit(verts[sel], corners).all(axis=1)
                hidden[owner[sel][covers]] = True
        return ~busy, hidden

    def _lists(self, pids, vols, horizon, small_node=None, band_edges=None, emit_triangles=EMIT_TRIANGLES):
        t0 = time.perf_counter()
        key_cols = [vols[:, None], self.surface[pids][:, None]]
        if self.cplanes is not None:
            planes = self.cplanes.volume_planes[vols]  # (n, 4)
            key_cols.append(np.take_along_axis(self.point_cells[pids], planes, axis=1))
        keys = np.concatenate(key_cols, axis=1)
        uniq, first, inverse = _unique_rows(keys)
        G = len(uniq)
        g_vol = uniq[:, 0]
        g_point = pids[first]
        g_normal = self.normals[g_point]
        # the group's lowest plane offset: its members' planes are parallel and differ by
        # rounding (or a bin of `shared_planes`), and a lower plane keeps every node that a
        # higher one keeps (conservative)
        g_offset = np.full(G, np.inf)
        np.minimum.at(g_offset, inverse, self.plane_offset[pids])
        g_cells = uniq[:, 2:] if self.cplanes is not None else None
        g_packed = self.index.pack_cells(g_vol, g_cells) if g_cells is not None else None
        # the group's points' bounding box, for the conservative small-node distance
        g_lo = np.full((G, 3), np.inf)
        g_hi = np.full((G, 3), -np.inf)
        np.minimum.at(g_lo, inverse, self.eyes[pids])
        np.maximum.at(g_hi, inverse, self.eyes[pids])
        g_horizon = g_lo[:, 2] if horizon else np.full(G, -np.inf)
        # a group without a receiver plane (zero normal) keeps every node: offset -inf
        g_offset = np.where(g_normal.any(axis=1), g_offset, -np.inf)
        # columns (3, G) for the traversal's one-dimensional gathers
        g_normal, g_lo, g_hi = (np.ascontiguousarray(a.T) for a in (g_normal, g_lo, g_hi))
        # Traverse in chunks of groups: the (group, node) frontier is what costs memory.
        parts = []
        for a in range(0, G, TRAVERSAL_GROUPS):
            sl = slice(a, min(G, a + TRAVERSAL_GROUPS))
            lg, ln, lf, pg, pn, pf = self._traverse(
                sl.stop - sl.start, g_vol[sl], g_normal[:, sl], g_offset[sl], None if g_cells is None else g_cells[sl],
                None if g_packed is None else g_packed[sl], g_lo[:, sl], g_hi[:, sl], g_horizon[sl],
                self.options.small_node if small_node is None else small_node, band_edges, emit_triangles)
            parts.append((lg + a, ln, lf, pg + a, pn, pf))
        leaf_g, leaf_n, leaf_band, proxy_g, proxy_n, proxy_band = (np.concatenate([p[i] for p in parts]) for i in range(6))
        # Each group's list is a set of ranges of the static index pool: its passing leaves
        # (consecutive leaves merge into one range) and the 36 indices of each proxy box.
        tree = self.tree
        seg_g = np.concatenate([leaf_g, proxy_g])
        seg_start = np.concatenate([3 * tree.range_start[leaf_n], self.proxy_base + 36 * proxy_n])
        seg_len = np.concatenate([3 * tree.range_count[leaf_n], np.full(len(proxy_n), 36, np.int64)])
        order = np.argsort((seg_g << 40) | seg_start)  # by group, then start (starts < 2**40)
        seg_g, seg_start, seg_len = seg_g[order], seg_start[order], seg_len[order]
        seg_nodes = np.concatenate([leaf_n, proxy_n])[order]
        seg_band = np.concatenate([leaf_band, proxy_band])[order]  # pass of each range (near-first)
        if len(seg_g):
            # ranges of a group that touch (or nearly: MERGE_GAP_TRIANGLES) merge into one command
            # (a group's ranges are disjoint and sorted, so each ends after the one before)
            seg_end = seg_start + seg_len
            joins = np.r_[False, (seg_g[1:] == seg_g[:-1]) & (seg_start[1:] <= seg_end[:-1] + 3 * MERGE_GAP_TRIANGLES)]
            heads = np.nonzero(~joins)[0]
            run_g = seg_g[heads]
            run_start = seg_start[heads]
            run_len = np.maximum.reduceat(seg_end, heads) - run_start
        else:
            run_g = run_start = run_len = heads = np.zeros(0, np.int64)
        if band_edges is not None:
            # a run is drawn in the earliest pass of its segments; its box holds them all
            lo32, hi32 = self.index.box_lo32, self.index.box_hi32
            if len(heads):  # one coordinate at a time: numpy reduces 1-d arrays fastest
                run_lo = np.column_stack([np.minimum.reduceat(lo32[:, d][seg_nodes], heads) for d in range(3)])
                run_hi = np.column_stack([np.maximum.reduceat(hi32[:, d][seg_nodes], heads) for d in range(3)])
                run_band = np.minimum.reduceat(seg_band, heads)
            else:
                run_lo = run_hi = np.zeros((0, 3), np.float32)
                run_band = np.zeros(0, np.int8)
        # expand group runs to tiles: tile t gets the runs of group inverse[t]
        runs_per_group = np.bincount(run_g, minlength=G)
        group_first_run = np.concatenate([[0], np.cumsum(runs_per_group)[:-1]])
        n_runs = runs_per_group[inverse]
        tile = np.repeat(np.arange(len(pids)), n_runs)
        offs = np.arange(int(n_runs.sum())) - np.repeat(np.cumsum(n_runs) - n_runs, n_runs)
        r = np.repeat(group_first_run[inverse], n_runs) + offs
        with self._lock:  # (two GL contexts' batches ask for lists at once: `render.points.two_contexts`)
            self.counts["candidate_groups"] += int(G)
            self.counts["candidate_triangles"] += int(run_len.sum() // 3)
            self.counts["proxy_boxes"] += int(len(proxy_n))
            self.seconds += time.perf_counter() - t0
        if band_edges is None:
            return DrawRanges(tile, run_start[r], run_len[r])
        return DrawRanges(tile, run_start[r], run_len[r], run_band[r], r, run_lo, run_hi)

    def _node_passes(self, g, nodes, g_vol, g_normal, g_offset, g_cells, g_packed, g_horizon):
        if g_packed is not None:  # c-planes first: the cheapest test (one uint64 per pair)
            ok = lanes_at_least(self.index.packed_node_index[g_vol[g] * self.tree.n_nodes + nodes], g_packed[g])
        elif g_cells is not None:
            ok = (self.node_index_by_volume[g_vol[g], nodes] >= g_cells[g]).all(axis=1)
        else:
            ok = np.ones(len(nodes), bool)
        if self.options.behind_surface:
            # only the pairs still in: the gathers below are what cost
            sel = np.nonzero(ok)[0]
            gs, ns = g[sel], nodes[sel]
            # A margin of a quarter of the lift: the shader sees positions rounded to float32, so
            # a polygon that touches a plane to within rounding may still leave a fragment.
            m = self.plane_margin
            centre, half = self.centre_columns, self.half_columns
            keep = centre[2][ns] + half[2][ns] > g_horizon[gs] - m
            # the box's corner furthest in front of the plane: n . centre + |n| . half (g_normal
            # as columns (3, G); a zero normal, no plane: its offset is -inf)
            reach = -g_offset[gs]
            for d in range(3):
                n_d = g_normal[d][gs]
                reach += n_d * centre[d][ns] + np.abs(n_d) * half[d][ns]
            keep &= reach > -m
            ok[sel] = keep
        return ok

    def _traverse(self, G, g_vol, g_normal, g_offset, g_cells, g_packed, g_lo, g_hi, g_horizon, small_node,
                  band_edges=None, emit_triangles=EMIT_TRIANGLES):
        """Top-down walk for G groups: (leaf groups, leaf nodes, leaf passes, proxy groups,
        proxy nodes, proxy passes); a subtree of at most `emit_triangles` polygons that passes
        is taken whole (0: walk down to the leaves). A node's pass (near-first culling) is the number of
        `band_edges` (metres, increasing) that its box lies beyond for every point of its group:
        the distance from its centre to the group's box, less half its diagonal, bounds that."""
        tree = self.tree
        root_children = tree.child_ids[tree.child_start[0]:tree.child_start[0] + tree.child_count[0]]
        g = np.repeat(np.arange(G), len(root_children))
        nodes = np.tile(root_children, G)
        out = [[] for _ in range(6)]
        while len(nodes):
            ok = self._node_passes(g, nodes, g_vol, g_normal, g_offset, g_cells, g_packed, g_horizon)
            g, nodes = g[ok], nodes[ok]
            if not len(nodes):
                break
            if small_node or band_edges is not None:
                # l_OR: from the node's centre to the nearest point of its group's box (columns)
                l_or = np.zeros(len(nodes))
                for d in range(3):
                    c = self.centre_columns[d][nodes]
                    gap = np.maximum(g_lo[d][g] - c, 0.0) + np.maximum(c - g_hi[d][g], 0.0)
                    l_or += gap * gap
                np.sqrt(l_or, out=l_or)
            band = np.zeros(len(nodes), np.int8)
            if band_edges is not None:  # (the edges that the node's nearest reach passes; few)
                reach = l_or - 0.5 * self.diagonal[nodes]
                for edge in band_edges:
                    band += reach >= edge
            if small_node:
                threshold = self.options.small_node_factor * self.corner_element_solid_angle[g_vol[g]]
                replace = ((threshold > small_node_bound(self.diagonal[nodes], l_or))
                           & (self.subtree_triangles[nodes] > 12))  # a box only where it draws less
                out[3].append(g[replace])
                out[4].append(nodes[replace])
                out[5].append(band[replace])
                g, nodes, band = g[~replace], nodes[~replace], band[~replace]
            # a leaf, or a subtree small enough to draw whole (one range, one command)
            leaf = (tree.leaf_start[nodes] >= 0) | (tree.range_count[nodes] <= emit_triangles)
            out[0].append(g[leaf])
            out[1].append(nodes[leaf])
            out[2].append(band[leaf])
            ig, inodes = g[~leaf], nodes[~leaf]
            cnt = tree.child_count[inodes]
            g = np.repeat(ig, cnt)
            # each node's children: child_ids[child_start + 0 .. count - 1], in one repeat
            base = tree.child_start[inodes] - (np.cumsum(cnt) - cnt)
            nodes = tree.child_ids[np.repeat(base, cnt) + np.arange(len(g))]
        return tuple(np.concatenate(parts) if parts else np.zeros(0, np.int8 if k in (2, 5) else np.int64)
                     for k, parts in enumerate(out))


def shared_planes(normals, offsets, tolerance) -> np.ndarray:
    """(n,) int64: one id per plane that points share: the same normal (n, 3), exactly, and
    plane offsets n . p (n,) (m) in the same bin of `tolerance` metres. What points with one id
    share is conservative whatever the bins: a group's behind-surface test takes its lowest
    offset (`CandidateSelector._lists`)."""
    bins = np.floor(np.asarray(offsets, float) / tolerance)
    order = np.lexsort((bins, normals[:, 2], normals[:, 1], normals[:, 0]))
    n_sorted, b_sorted = normals[order], bins[order]
    new = np.ones(len(order), bool)
    new[1:] = np.any(n_sorted[1:] != n_sorted[:-1], axis=1) | (b_sorted[1:] != b_sorted[:-1])
    ids = np.empty(len(order), np.int64)
    ids[order] = np.cumsum(new) - 1
    return ids


def _unique_rows(keys):
    """np.unique(keys, axis=0, return_index=True, return_inverse=True) for (n, k) integers, in
    the same (lexicographic) order: the rows are packed into one int64 each (mixed radix) where
    their ranges allow, which numpy sorts many times faster than rows."""
    lo = keys.min(axis=0) if len(keys) else np.zeros(keys.shape[1], np.int64)
    span = (keys.max(axis=0) - lo + 1) if len(keys) else np.ones(keys.shape[1], np.int64)
    if float(np.prod(span.astype(float))) >= 2.0 ** 62:
        uniq, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        return uniq, first, inverse.ravel()
    packed = np.zeros(len(keys), np.int64)
    for column, size, low in zip(keys.T, span, lo):
        packed = packed * int(size) + (column - low)
    _, first, inverse = np.unique(packed, return_index=True, return_inverse=True)
    return keys[first], first, inverse.ravel()


def _rays_hit(triangles, directions):
    """(m, k) bool: does the ray t d (t > 0) from the origin hit triangle m strictly inside?
    triangles (m, 3, 3) relative to the ray origin; directions (k, 3). Moller-Trumbore with a
    small margin, so that a hit means the direction is well inside (no rasterisation ties)."""
    a = triangles[:, 0, :][:, None, :]
    e1 = (triangles[:, 1, :] - triangles[:, 0, :])[:, None, :]
    e2 = (triangles[:, 2, :] - triangles[:, 0, :])[:, None, :]
    d = np.asarray(directions, float)[None, :, :]
    p = np.cross(d, e2)
    det = np.einsum("mki,mki->mk", e1 * np.ones_like(p), p)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = -a
    u = np.einsum("mki,mki->mk", tvec * np.ones_like(p), p) * inv
    q = np.cross(tvec * np.ones_like(p), e1 * np.ones_like(p))
    v = np.einsum("mki,mki->mk", d * np.ones_like(q), q) * inv
    t = np.einsum("mki,mki->mk", e2 * np.ones_like(q), q) * inv
    margin = 1e-6
    return ok & (u > margin) & (v > margin) & (u + v < 1 - margin) & (t > 0)


def point_candidates(scene, box, options, points, normals, tree=None):
    """A `CandidateSelector` for world points with unit normals and their own `CullingIndex`
    (sharing `tree`, the scene's `SceneTree`, when given), or None where there is nothing to
    select: the conventional method, no polygons or no points."""
    if options.method != "proposed" or not scene.n_polygons or not len(points):
        return None
    return CandidateSelector(scene, box, options, points, normals, None, index=CullingIndex(scene, box, options, tree))
