"""Box and plane tests of candidate culling (no GL): box corners and faces, c-plane indices
packed four to a uint64, whether boxes meet half-spaces, and eq. 2's small-node bound.
Frame: the scene frame (world minus origin), metres."""
from __future__ import annotations

import numpy as np

BOX_FACES = np.array([[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                      [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]])


def box_corners(lo, hi):
    """(n, 8, 3) corners of boxes; corner k has x from bit 0, y from bit 1, z from bit 2."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    bits = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], dtype=bool)
    return np.where(bits[None], hi[:, None, :], lo[:, None, :])


#: c-plane indices are compared four at a time in 16-bit lanes of a uint64; a lane holds 0..2**15-1.
LANE_LIMIT = 1 << 15
LANE_HIGH = np.uint64(sum(1 << (16 * k + 15) for k in range(4)))


def pack_lanes(values):
    """(..., 4) integers in [0, 2**15) -> (...) uint64, value k in bits 16k .. 16k + 14."""
    v = np.asarray(values).astype(np.uint64)
    return v[..., 0] | (v[..., 1] << np.uint64(16)) | (v[..., 2] << np.uint64(32)) | (v[..., 3] << np.uint64(48))


def lanes_at_least(a, b):
    """Lane-wise a >= b in every one of the four lanes (packed by `pack_lanes`), as bool.

    Setting each lane's top bit before subtracting keeps every lane's difference in
    [1, 2**16): no borrow crosses into the next lane, and the top bit survives exactly where
    a_k >= b_k (a SWAR comparison)."""
    return ((a | LANE_HIGH) - b) & LANE_HIGH == LANE_HIGH


def boxes_meet_planes(lo, hi, eyes, planes, owner=None):
    """(n,) bool: may box n (lo, hi (n, 3), scene frame) reach the front side (normal . x >= 0,
    x from the eye) of every one of its planes: unit normals planes (m, k, 3) through eyes
    (m, 3), box n using row owner[n] of both (default: row n)? False only where some plane has
    the whole box behind it by more than a rounding margin (float32 arithmetic, 1e-5 of the
    box's reach: conservative)."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    owner = np.arange(len(lo)) if owner is None else np.asarray(owner)
    # columns (3, n): one-dimensional gathers and arithmetic are what numpy does fastest
    centre = (0.5 * (lo + hi) - np.asarray(eyes, np.float64)[owner]).T.astype(np.float32)
    half = (0.5 * (hi - lo)).T.astype(np.float32)
    margin = -1e-5 * (np.abs(centre).sum(axis=0) + half.sum(axis=0))
    columns = np.ascontiguousarray(np.asarray(planes, np.float32).transpose(1, 2, 0))  # (k, 3, m)
    ok = np.ones(len(lo), bool)
    for plane in columns:
        reach = margin.copy()
        for d in range(3):
            n_d = plane[d][owner]
            reach -= n_d * centre[d] + np.abs(n_d) * half[d]
        ok &= reach <= 0.0
    return ok


def small_node_bound(diagonal, distance):
    """Eq. 2's right-hand side: l_R^2 / l_OR^2, the stand-in for the node's solid angle (sr)."""
    with np.errstate(divide="ignore", over="ignore"):
        return (np.asarray(diagonal, float) / np.asarray(distance, float)) ** 2  # inf at distance 0
