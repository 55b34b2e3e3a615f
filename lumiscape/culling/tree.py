"""The scene tree (paper §4.1, Fig. 2): root, then the scene file's group path
(district/block/...), or, when the file gives none, automatic spatial groups, then objects,
then polygons; objects of more than `LEAF_TRIANGLES` polygons get spatial patch nodes. See
`candidates` for how it is traversed. Frame: the scene frame (world minus origin), metres."""
from __future__ import annotations

import numpy as np

from lumiscape.arrays import triangle_bounds

#: Objects of more polygons than this get spatial patch nodes (median splits) above them.
LEAF_TRIANGLES = 32
#: Subtrees of at most this many polygons are drawn whole once they pass the node tests: one
#: draw range instead of many (a command costs about as much as a few dozen triangles).
EMIT_TRIANGLES = 128


class SceneTree:
    """The scene tree of §4.1 as flat arrays (node 0 is the root).

    parent (N,), level (N,), bb_lo/bb_hi (N, 3) scene-frame metres, children in CSR form
    (child_start, child_count over child_ids), and for leaf nodes the range of their polygons in
    `tri_order` (leaf_start, leaf_count; -1 for inner nodes).
    """

    def __init__(self, scene, origin, auto_levels=2):
        tri_v = scene.vertices[scene.triangles] - origin  # (T, 3, 3)
        self.tri_vertices = tri_v
        T = len(tri_v)
        centroid = (tri_v[:, 0] + tri_v[:, 1] + tri_v[:, 2]) / 3.0  # (numpy reduces a short middle axis slowly)
        nodes_parent, nodes_level = [-1], [0]
        leaf_ranges = {}
        order = []
        children = {0: []}

        def new_node(parent):
            nodes_parent.append(parent)
            nodes_level.append(nodes_level[parent] + 1)
            idx = len(nodes_parent) - 1
            children.setdefault(parent, []).append(idx)
            children[idx] = []
            return idx

        def add_polygons(parent, tris):
            if len(tris) <= LEAF_TRIANGLES:
                leaf_ranges[parent] = tris
                return
            c = centroid[tris]
            axis = int(np.argmax(c.max(0) - c.min(0)))
            split = np.argsort(c[:, axis], kind="stable")
            half = len(tris) // 2
            for part in (tris[split[:half]], tris[split[half:]]):
                add_polygons(new_node(parent), part)

        # groups from the scene file, else automatic spatial groups
        objects = scene.objects
        paths = [o.group for o in objects]
        if objects and all(len(p) == 0 for p in paths) and len(objects) > 16:
            paths = self._auto_groups(objects, centroid, auto_levels)
        group_nodes = {(): 0}
        for obj, path in zip(objects, paths):
            parent = 0
            for depth in range(1, len(path) + 1):
                key = tuple(path[:depth])
                if key not in group_nodes:
                    group_nodes[key] = new_node(parent)
                parent = group_nodes[key]
            node = new_node(parent)
            add_polygons(node, np.arange(obj.first_triangle, obj.first_triangle + obj.n_triangles))
        N = len(nodes_parent)
        self.parent = np.array(nodes_parent, dtype=np.int64)
        self.level = np.array(nodes_level, dtype=np.int64)
        # Polygons in depth-first order, so that every subtree's polygons are one contiguous
        # range (range_start, range_count) of `tri_order`.
        self.leaf_start = np.full(N, -1, np.int64)
        self.leaf_count = np.zeros(N, np.int64)
        self.range_start = np.zeros(N, np.int64)
        self.range_count = np.zeros(N, np.int64)
        stack = [(0, False)]
        while stack:
            node, done = stack.pop()
            if done:
                self.range_count[node] = len(order) - self.range_start[node]
                continue
            self.range_start[node] = len(order)
            stack.append((node, True))
            if node in leaf_ranges:
                self.leaf_start[node], self.leaf_count[node] = len(order), len(leaf_ranges[node])
                order.extend(leaf_ranges[node].tolist())
            for child in reversed(children.get(node, [])):
                stack.append((child, False))
        self.tri_order = np.array(order, dtype=np.int64)
        counts = np.array([len(children.get(n, [])) for n in range(N)], dtype=np.int64)
        self.child_count = counts
        self.child_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.child_ids = np.array([c for n in range(N) for c in children.get(n, [])], dtype=np.int64)
        # bounding boxes bottom-up: leaves from their polygons, inner nodes from their children
        lo = np.full((N, 3), np.inf)
        hi = np.full((N, 3), -np.inf)
        leaves = np.nonzero(self.leaf_count > 0)[0]
        if T:
            # a leaf's polygons are one run of `tri_order`: reduce each run at its start
            leaves = leaves[np.argsort(self.leaf_start[leaves])]
            tri_lo, tri_hi = triangle_bounds(tri_v[self.tri_order])
            starts = self.leaf_start[leaves]
            lo[leaves] = np.minimum.reduceat(tri_lo, starts, axis=0)
            hi[leaves] = np.maximum.reduceat(tri_hi, starts, axis=0)
        for lev in range(int(self.level.max()), 0, -1):
            sel = np.nonzero(self.level == lev)[0]
            np.minimum.at(lo, self.parent[sel], lo[sel])
            np.maximum.at(hi, self.parent[sel], hi[sel])
        empty = ~np.isfinite(lo).all(1)
        lo[empty], hi[empty] = 0.0, 0.0
        self.bb_lo, self.bb_hi = lo, hi
        self.n_nodes = N
        self.depth = int(self.level.max())

    def leaf_spheres(self):
        """(centres (T, 3), radii (T,)) scene-frame metres: a sphere about each polygon in
        `tri_order` (the centre of its box, half its diagonal), for quick conservative tests
        before exact ones. Made on first use; `refit` drops it."""
        if getattr(self, "_leaf_spheres", None) is None:
            lo, hi = triangle_bounds(self.tri_vertices[self.tri_order])
            self._leaf_spheres = (0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo, axis=1))
        return self._leaf_spheres

    def refit(self, triangles) -> np.ndarray:
        """Recompute the boxes above `triangles` (moved polygons); returns the changed nodes."""
        self._leaf_spheres = None
        owner = np.full(len(self.tri_vertices), -1, np.int64)
        leaves = np.nonzero(self.leaf_start >= 0)[0]
        counts = self.leaf_count[leaves]
        offsets = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        owner[self.tri_order[np.repeat(self.leaf_start[leaves], counts) + offsets]] = np.repeat(leaves, counts)
        changed = set(np.unique(owner[np.asarray(triangles, np.int64)]).tolist()) - {-1}
        frontier = set(changed)
        while frontier:
            frontier = {int(self.parent[n]) for n in frontier if self.parent[n] >= 0} - changed
            changed |= frontier
        nodes = np.array(sorted(changed, key=lambda n: -self.level[n]), dtype=np.int64)
        for n in nodes:  # deepest first, so children are refitted before their parents
            if self.leaf_start[n] >= 0:
                tris = self.tri_order[self.leaf_start[n]:self.leaf_start[n] + self.leaf_count[n]]
                pts = self.tri_vertices[tris].reshape(-1, 3)
                lo, hi = (pts.min(0), pts.max(0)) if len(pts) else (np.zeros(3), np.zeros(3))
            else:
                kids = self.child_ids[self.child_start[n]:self.child_start[n] + self.child_count[n]]
                lo, hi = self.bb_lo[kids].min(0), self.bb_hi[kids].max(0)
            self.bb_lo[n], self.bb_hi[n] = lo, hi
        return nodes

    def subtree_triangles(self) -> np.ndarray:
        """(N,) number of polygons below each node."""
        count = self.leaf_count.astype(np.int64).copy()
        for lev in range(self.depth, 0, -1):
            sel = np.nonzero(self.level == lev)[0]
            np.add.at(count, self.parent[sel], count[sel])
        return count

    @staticmethod
    def _auto_groups(objects, centroid, levels):
        """Spatial groups for files that give none: a grid of about sqrt(n) cells, `levels` deep."""
        centre = np.array([centroid[o.first_triangle:o.first_triangle + o.n_triangles].mean(0)
                           if o.n_triangles else np.zeros(3) for o in objects])
        paths = [[] for _ in objects]
        lo, hi = centre.min(0), centre.max(0)
        span = np.maximum(hi - lo, 1e-9)
        for lev in range(1, levels + 1):
            cells = max(2, int(round(len(objects) ** (lev / (2.0 * levels)) ** 0.5 * 2)))
            ij = np.clip(((centre[:, :2] - lo[:2]) / span[:2] * cells).astype(int), 0, cells - 1)
            for k, (i, j) in enumerate(ij):
                paths[k].append(f"auto{lev}_{i}_{j}")
        return [tuple(p) for p in paths]
