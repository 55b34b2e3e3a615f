"""Array helpers shared by the pipeline's steps."""
from __future__ import annotations

import numpy as np

#: odd 64-bit multipliers that spread each column's bits over the hash (any odd constants do;
#: a collision is caught and handled, so they bear on speed alone)
_MIX = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9, 0xD6E8FEB86659FD93], dtype=np.uint64)


def distinct_rows(rows):
    """(distinct rows (d, k), inverse (n,)) of an (n, k) array of floats or integers, k <= 4:
    ``distinct[inverse] == rows``. What ``np.unique(rows, axis=0, return_inverse=True)`` gives,
    up to the order of the distinct rows, in a twentieth of its time for a million rows: each
    row's bits are hashed to one uint64, which numpy sorts as a scalar; should two different
    rows share a hash, the rows themselves are sorted instead. Floats are compared as numbers:
    0.0 and -0.0 may share a row (a product with either is the same zero)."""
    rows = np.ascontiguousarray(rows)
    n, k = rows.shape
    if rows.dtype.itemsize < 8 and rows.dtype.kind in "fiu" and n:
        # (widened exactly, and narrowed back)
        wide = np.float64 if rows.dtype.kind == "f" else np.int64
        distinct, inverse = distinct_rows(rows.astype(wide))
        return distinct.astype(rows.dtype), inverse
    if n == 0 or k > len(_MIX) or rows.dtype.itemsize != 8:
        distinct, inverse = np.unique(rows, axis=0, return_inverse=True)
        return distinct, inverse.ravel()
    bits = rows.view(np.uint64).reshape(n, k)
    key = np.zeros(n, np.uint64)
    with np.errstate(over="ignore"):
        for column in range(k):
            key ^= bits[:, column] * _MIX[column]
            key = (key << np.uint64(29)) | (key >> np.uint64(35))
    order = np.argsort(key)
    sorted_key = key[order]
    new = np.empty(n, bool)
    new[0] = True
    np.not_equal(sorted_key[1:], sorted_key[:-1], out=new[1:])
    inverse = np.empty(n, np.int64)
    inverse[order] = np.cumsum(new) - 1
    distinct = rows[order[new]]
    if not np.array_equal(rows, distinct[inverse]):  # a collision (or a NaN): sort the rows
        distinct, inverse = np.unique(rows, axis=0, return_inverse=True)
        return distinct, inverse.ravel()
    return distinct, inverse


def triangle_bounds(corners):
    """(lo, hi) (n, 3): each triangle's axis-aligned bounds from its corners (n, 3, 3), taken
    corner by corner (numpy reduces a short middle axis several times more slowly; exact)."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    return np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
