"""Where the time goes: seconds per row of the paper's Table 1, and a progress bar.

Whoever measures a step books it (`Timings` as a context manager per row).
"""
from __future__ import annotations

import sys
import time
from contextlib import contextmanager

TIMING_ROWS = ("sky_distribution", "visible_surfaces", "candidate_limitation", "occlusion_sky",
               "illuminance_sky", "occlusion_direct", "illuminance_direct", "other", "total")


class Timings(dict):
    """Seconds per Table 1 row; use ``with timings('row'):``."""

    def __init__(self):
        super().__init__({k: 0.0 for k in TIMING_ROWS})

    @contextmanager
    def __call__(self, row):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self[row] += time.perf_counter() - t0


class Progress:
    """A progress bar on stderr (tqdm), silent when quiet or when stderr is not a terminal;
    ``bar(n)`` adds n finished items. total None: a counter with its rate, for work whose
    size is not known before (adaptive points)."""

    def __init__(self, total, label, quiet=False):
        from tqdm import tqdm

        self.total = max(int(total), 1) if total is not None else None
        self._bar = tqdm(total=self.total, desc=label, file=sys.stderr, unit="pt", leave=True, dynamic_ncols=True,
                         disable=quiet or not sys.stderr.isatty())

    def __call__(self, n):
        self._bar.update(n)
        if self.total is not None and self._bar.n >= self.total:
            self._bar.close()

    def close(self):
        self._bar.close()
