"""distinct_rows against numpy's own row unique (an independent computation)."""
import numpy as np
import pytest

import lumiscape.arrays as arrays
from lumiscape.arrays import distinct_rows


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64, np.int32])
def test_distinct_rows_matches_numpy(dtype):
    rng = np.random.default_rng(3)
    base = (rng.normal(size=(300, 3)) * 100).astype(dtype)
    rows = base[rng.integers(0, len(base), 20_000)]
    distinct, inverse = distinct_rows(rows)
    assert distinct.dtype == rows.dtype
    assert np.array_equal(distinct[inverse], rows)
    assert len(distinct) == len(np.unique(rows, axis=0))


def test_distinct_rows_survives_hash_collisions(monkeypatch):
    # every row hashed alike: the rows themselves must be sorted, not merged
    monkeypatch.setattr(arrays, "_MIX", np.zeros(4, np.uint64))
    rows = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0], [2.0, 2.0, 2.0]])
    distinct, inverse = distinct_rows(rows)
    assert len(distinct) == 3
    assert np.array_equal(distinct[inverse], rows)


def test_distinct_rows_nan_and_empty():
    rows = np.array([[np.nan, 0.0], [np.nan, 0.0], [1.0, 0.0]])
    distinct, inverse = distinct_rows(rows)
    assert np.array_equal(distinct[inverse], rows, equal_nan=True)
    d, i = distinct_rows(np.zeros((0, 3)))
    assert d.shape == (0, 3) and i.shape == (0,)
