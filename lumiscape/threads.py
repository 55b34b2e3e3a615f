"""Threads: lumiscape's own, and the BLAS library's that would compete with them.

lumiscape keeps the GL device busy while the CPU works, on worker threads of its own (the next
batch's candidate lists, eq. 1's reductions, a second GL context: `gpu.occlusion.scheduler`,
`render.points`), and on Mesa's llvmpipe the device itself is CPU threads. NumPy's BLAS
(OpenBLAS in the PyPI wheels) keeps a thread pool of its own, whose threads spin for a while
after every call before they sleep. lumiscape's matrix products are small ((n, 3) by (3, 3) and
the like), so that pool buys nothing and its spinning takes a core from the threads that do the
work. `single_blas_thread` runs a call with BLAS at one thread and gives the pool its old size
back afterwards (threadpoolctl; nested calls are fine).

Measured on the default view at 160 x 120, 2 cores, llvmpipe (4 interleaved pairs of
processes): 30.1-33.0 s of user CPU time against 34.2-36.7 s, wall time 19.7-21.8 s against
21.6-22.4 s, the same image to the byte. In a profile of the 320 x 240 render, 6.5% of all
CPU samples were OpenBLAS's idle threads (``blas_thread_server``).
"""
from __future__ import annotations

import functools
import threading

_lock = threading.Lock()
_controller = None


def _blas_controller():
    """threadpoolctl's view of the BLAS libraries loaded now (made once: inspecting the loaded
    libraries takes some milliseconds, and NumPy's BLAS is loaded with NumPy)."""
    global _controller
    with _lock:
        if _controller is None:
            from threadpoolctl import ThreadpoolController

            _controller = ThreadpoolController()
        return _controller


def single_blas_thread(function):
    """Decorator: run `function` with the BLAS libraries at one thread (the limit is process-wide
    while it runs, as BLAS's own thread count is)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with _blas_controller().limit(limits=1, user_api="blas"):
            return function(*args, **kwargs)

    return wrapper
