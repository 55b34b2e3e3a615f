"""c-plane space subdivision (paper §4.2, Figs. 3-4): the oriented planes through the box
centre that bound the view volumes, and each polygon's and point's index along them.
Frame: the scene frame (world minus origin), metres."""
from __future__ import annotations

import numpy as np

from lumiscape.culling.tree import SceneTree


class CPlanes:
    """The 16 c-planes of §4.2 and the integer indices of the scene tree's bounding boxes.

    normals (20, 3) world unit vectors: the paper's 16, then the 4 of layer 3's narrow view
    volume, which only classify points (see `CandidateSelector.sun_commands`); volume_planes
    (n_volumes, 4) the c-planes bounding each volume; spacing (m) between cutting planes.
    """

    def __init__(self, box, tree: SceneTree, spacing):
        self.spacing = float(spacing)
        # every face, layer 2 and layer 3 (its own 4 planes): the plane through the box centre
        # and each edge of the volume's window, oriented toward the window's centre
        corners = np.stack([box.volume_corners(index) for index in range(len(box.volumes))])  # (v, 4, 3)
        edge_normals = np.cross(corners, np.roll(corners, -1, axis=1))
        edge_normals /= np.linalg.norm(edge_normals, axis=2, keepdims=True)
        facing = np.einsum("vkc,vc->vk", edge_normals, corners.mean(axis=1))
        edge_normals = np.where((facing < 0)[..., None], -edge_normals, edge_normals).reshape(-1, 3)
        # planes shared by neighbouring volumes are kept once: np.allclose(m, n, atol=1e-9)
        # against the planes kept before, in order
        same = np.all(np.abs(edge_normals[None, :, :] - edge_normals[:, None, :])
                      <= 1e-9 + 1e-5 * np.abs(edge_normals[:, None, :]), axis=2)  # [n, m]: m matches n
        kept, plane_of = [], np.empty(len(edge_normals), np.int64)  # edges kept; each edge's plane
        for k in range(len(edge_normals)):
            plane = next((i for i, j in enumerate(kept) if same[k, j]), None)
            if plane is None:
                plane = len(kept)
                kept.append(k)
            plane_of[k] = plane
        self.normals = edge_normals[kept]
        self.volume_planes = plane_of.reshape(len(box.volumes), 4)
        # Layer 3's planes are cut 1e4 times finer: its volume is only the sun's width, and the
        # classification it serves wants the test nearly exact (finer cuts stay conservative).
        self.plane_spacing = np.full(len(self.normals), self.spacing)
        self.plane_spacing[np.unique(self.volume_planes[-1])] = self.spacing * 1e-4
        # node indices are filled by `CullingIndex` (and refreshed for moving objects)

    def _index(self, projection):
        return np.floor(projection / self.plane_spacing).astype(np.int64)

    def point_index(self, points):
        """(p, 20) indices of points (scene frame)."""
        return self._index(np.asarray(points, float) @ self.normals.T)


def default_cplane_spacing(scene_radius):
    """Scene-scale default spacing: 1/48 of the scene radius (see benchmarks/accuracy.py)."""
    return max(float(scene_radius) / 48.0, 1e-6)
