"""Where the tiles of each calculation point lie in the occlusion target (no GL).

Each point's active view volumes lie side by side in one block of pixels; blocks fill the
target row by row. Frames: window points are world vectors from the eye; pixels count from
the target's lower-left corner.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np


def memory_budget_bytes() -> int:
    """Memory one batch may use: a quarter of the available memory, at most 1 GiB."""
    try:
        available = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        available = 4 << 30
    return int(min(available // 4, 1 << 30))


@dataclass
class TileLayout:
    """Where each active view volume of one point's block lies, in pixels.

    volumes: indices into box.volumes that are drawn; offsets (n, 2) pixel origin of each
    volume's tile inside the block; sizes (n, 2) tile size (width, height); block (w, h).
    """

    volumes: list
    offsets: np.ndarray
    sizes: np.ndarray
    block: tuple
    supersample: int


def pixel_centre_points(vol, supersample: int) -> np.ndarray:
    """(n_j ss, n_i ss, 3) window points (world vectors from the eye, not unit) through the
    centre of every coverage pixel of view volume `vol` (ss = supersample), row j (window y)
    and column i (window x)."""
    ss = supersample
    xs, ys = vol.cell_edges()
    i, j = np.arange(vol.n_i * ss), np.arange(vol.n_j * ss)
    x = xs[i // ss] + (i % ss + 0.5) * ((xs[1] - xs[0]) / ss)
    y = ys[j // ss] + (j % ss + 0.5) * ((ys[1] - ys[0]) / ss)
    return vol.point(x[None, :], y[:, None])


def unit_vectors(d):
    """`d` (..., 3) scaled to unit length along its last axis."""
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def make_layout(box, active_volumes, supersample: int) -> TileLayout:
    """Lay the active volumes of one point side by side in a row (one block per point)."""
    ss = supersample
    sizes = np.array([[box.volumes[v].n_i * ss, box.volumes[v].n_j * ss] for v in active_volumes], dtype=np.int64)
    offsets = np.zeros_like(sizes)
    if len(sizes):
        offsets[1:, 0] = np.cumsum(sizes[:-1, 0])
    block = (int(sizes[:, 0].sum()) if len(sizes) else 1, int(sizes[:, 1].max()) if len(sizes) else 1)
    return TileLayout(list(active_volumes), offsets, sizes, block, ss)
