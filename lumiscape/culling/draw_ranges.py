"""What candidate culling hands to the occlusion passes: per-tile ranges of the index pool."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class DrawRanges:
    """Draw commands of one batch: range k draws ``count[k]`` indices of the index pool from
    ``first[k]`` into tile ``tile[k]`` (an index into the batch's tiles).

    Near-first coverage culling (optional; `culling.CandidateSelector` fills it): ``band`` (n,)
    is the pass that draws each range (0 first), and range k's triangles lie in the scene-frame
    box ``box_lo[box[k]]``, ``box_hi[box[k]]`` (m, 3; ranges share boxes, which `boxes` looks
    up for the few ranges that need them). Pass 0 draws its ranges; before each later pass, the
    coverage so far is read back and each tile's still-open pixels (uncovered, and drawable:
    above the horizon, in front of the receiver) give a window rectangle, widened by
    OPEN_RECT_MARGIN pixels; a range whose box lies wholly outside that rectangle's view volume
    cannot cover an open pixel and is not drawn. Coverage is a union, so the result is exactly
    that of one pass over all ranges.
    """

    tile: np.ndarray
    first: np.ndarray
    count: np.ndarray
    band: np.ndarray | None = None
    box: np.ndarray | None = None
    box_lo: np.ndarray | None = None
    box_hi: np.ndarray | None = None

    def boxes(self, which):
        """(lo, hi) (n, 3) of ranges `which` (indices)."""
        b = self.box[which]
        return self.box_lo[b], self.box_hi[b]
