"""BLAS at one thread while lumiscape's own threads work (lumiscape/threads.py)."""
import threadpoolctl

from lumiscape.threads import single_blas_thread


def _blas_threads():
    return [lib["num_threads"] for lib in threadpoolctl.threadpool_info() if lib["user_api"] == "blas"]


def test_a_decorated_call_runs_with_one_blas_thread_and_gives_the_old_count_back():
    before = _blas_threads()
    seen = []

    @single_blas_thread
    def work(x, scale=1):
        seen.append(_blas_threads())
        return x * scale

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        outer = _blas_threads()
        assert work(3, scale=2) == 6
        assert _blas_threads() == outer
    assert seen and all(n == 1 for n in seen[0])
    assert _blas_threads() == before


def test_the_limit_is_lifted_when_the_call_raises():
    before = _blas_threads()

    @single_blas_thread
    def fails():
        raise ValueError("bad")

    try:
        fails()
    except ValueError:
        pass
    assert _blas_threads() == before


class _Seen(Exception):
    pass


def test_the_render_entry_points_run_with_one_blas_thread(monkeypatch):
    """Each public entry into the passes, stopped at its first step, sees BLAS at one thread."""
    from lumiscape.render import pipeline, points

    seen = []

    def record(*args, **kwargs):
        seen.append(_blas_threads())
        raise _Seen

    class Sun:
        above_horizon = True

    class Illum:
        sun = Sun()

    monkeypatch.setattr(points, "_PointPasses", record)
    monkeypatch.setattr(pipeline, "extract_visible_surfaces", record)
    calls = [lambda: pipeline.render(None, None, None, None, None, illumination=Illum()),
             lambda: points.light_points(None, None, Illum(), [0], [0], None, None, plan=object()),
             lambda: points.sky_element_visibility(None, None, Illum(), [0], [0], None, None),
             lambda: points.sun_visible_fractions(None, None, Illum(), [0], [0], None, None)]
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        for call in calls:
            try:
                call()
            except _Seen:
                pass
        assert all(n == 2 for n in _blas_threads())
    assert len(seen) == len(calls)
    assert all(n == 1 for threads in seen for n in threads)


def test_overlapping_calls_on_two_threads_keep_one_thread_until_the_last_leaves():
    """A enters, B enters, A leaves (B still runs: still one thread), B leaves: the old count."""
    import threading

    a_in, b_in, a_out, b_go = (threading.Event() for _ in range(4))
    seen = {}

    @single_blas_thread
    def first():
        a_in.set()
        b_in.wait(10)

    @single_blas_thread
    def second():
        b_in.set()
        a_out.wait(10)
        seen["after first left"] = _blas_threads()
        b_go.wait(10)

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        ta = threading.Thread(target=first)
        ta.start()
        a_in.wait(10)
        tb = threading.Thread(target=second)
        tb.start()
        ta.join(10)
        a_out.set()
        seen["main, inside"] = _blas_threads()
        b_go.set()
        tb.join(10)
        after = _blas_threads()
    assert all(n == 1 for n in seen["after first left"] + seen["main, inside"])
    assert after == before
