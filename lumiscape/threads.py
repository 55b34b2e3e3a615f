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
#: Calls inside `single_blas_thread` now, across threads, and the limiter the first one made:
#: BLAS's thread count is one setting for the whole process, so the first call in sets it and
#: the last one out gives the old count back (each restoring what it found would leave the
#: count wrong when calls on two threads overlap).
_active = 0
_limiter = None


def _blas_controller():
    """threadpoolctl's view of the BLAS libraries loaded now (made once: inspecting the loaded
    libraries takes some milliseconds, and NumPy's BLAS is loaded with NumPy; one loaded later,
    such as SciPy's own, is left alone)."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller


def _release_control():
    """threadpoolctl 3.8 and later let only the thread that set an OpenBLAS limit change it
    until that thread lets go (its own context managers do on exit), and ignore the others
    silently. The count is one for the process here, set and restored under `_lock`: let go
    before and after each change, so that the thread that enters first can set it and the
    one that leaves last can restore it."""
    import threadpoolctl

    clear = getattr(getattr(threadpoolctl, "OpenBLASController", None), "clear_controlling_thread", None)
    if clear is not None:
        clear(force=True)


def _enter():
    global _active, _limiter
    with _lock:
        if _active == 0:
            _release_control()
            _limiter = _blas_controller().limit(limits=1, user_api="blas")
            _release_control()
        _active += 1


def _leave():
    global _active, _limiter
    with _lock:
        _active -= 1
        if _active == 0:
            _release_control()
            _limiter.restore_original_limits()
            _release_control()
            _limiter = None


def single_blas_thread(function):
    """Decorator: run `function` with the BLAS libraries at one thread (process-wide while any
    such call runs, as BLAS's own thread count is)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        _enter()
        try:
            return function(*args, **kwargs)
        finally:
            _leave()

    return wrapper
