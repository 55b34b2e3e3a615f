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
    """A one-line progress bar on stderr, silent when stderr is not a terminal or when quiet."""

    def __init__(self, total, label, quiet=False):
        self.total, self.label, self.done = max(int(total), 1), label, 0
        self.enabled = not quiet and sys.stderr.isatty()
        self._last = 0.0

    def __call__(self, n):
        self.done += n
        now = time.monotonic()
        if self.enabled and (now - self._last > 0.2 or self.done >= self.total):
            frac = min(self.done / self.total, 1.0)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{self.label:<18} [{bar:<30}] {100 * frac:5.1f}%")
            if self.done >= self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()
            self._last = now
