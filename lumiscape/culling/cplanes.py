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
        normals, volume_planes = [], []
        for index in range(len(box.volumes)):  # every face, layer 2 and layer 3 (its own 4 planes)
            corners = box.volume_corners(index)
            centre = corners.mean(axis=0)
            planes = []
            for k in range(4):
                n = np.cross(corners[k], corners[(k + 1) % 4])
                n /= np.linalg.norm(n)
                if n @ centre < 0:
                    n = -n
                # np.allclose(m, n, atol=1e-9) against every plane so far, at once
                match = (np.nonzero(np.all(np.abs(np.asarray(normals) - n) <= 1e-9 + 1e-5 * np.abs(n), axis=1))[0]
                         if normals else [])
                if len(match):
                    planes.append(int(match[0]))
                else:
                    normals.append(n)
                    planes.append(len(normals) - 1)
            volume_planes.append(planes)
        self.normals = np.array(normals)
        self.volume_planes = np.array(volume_planes, dtype=np.int64)
        # Layer 3's planes are cut 1e4 times finer: its volume is only the sun's width, and the
        # classification it serves wants the test nearly exact (finer cuts stay conservative).
        self.plane_spacing = np.full(len(normals), self.spacing)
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
