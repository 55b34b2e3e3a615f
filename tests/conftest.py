"""Shared fixtures. GL tests run on the backend named by LUMISCAPE_GL (default egl).

A test needs GL (marker `gl`) when it says so or takes one of `GL_FIXTURES`. `scripts/setup.sh
test` runs the tests without the marker once, with GL switched off (LUMISCAPE_GL=off: one
that tries to start a context after all fails, `_gl_only_where_marked`), and the `gl` tests
once per backend."""
import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


#: Fixtures that start, name or compare GL backends: a test that takes one is a `gl` test.
GL_FIXTURES = frozenset({"gl", "gl_backend", "on_other_backend"})


def pytest_collection_modifyitems(items):
    for item in items:
        if GL_FIXTURES.intersection(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.gl)


@pytest.fixture(autouse=True)
def _gl_only_where_marked(request, monkeypatch):
    """With GL switched off (LUMISCAPE_GL=off), a test not marked `gl` that tries to start a
    context fails here, whatever it asserts: a test that expects an error must not pass on the
    'off' backend's error instead."""
    marked = request.node.get_closest_marker("gl") or request.node.get_closest_marker("faked_gl")
    if os.environ.get("LUMISCAPE_GL") != "off" or marked:
        yield
        return
    from lumiscape.gpu import context

    tried, resolve = [], context.resolve_backend

    def watched(name=None):
        chosen = name or os.environ.get("LUMISCAPE_GL") or "egl"
        if chosen in ("off",) + tuple(context.BACKENDS):
            tried.append(chosen)
        return resolve(name)

    monkeypatch.setattr(context, "resolve_backend", watched)
    yield
    if tried:
        pytest.fail(f"{request.node.nodeid} starts a GL context ({tried[0]}): mark it gl", pytrace=False)


@pytest.fixture(scope="session")
def gl_backend():
    return os.environ.get("LUMISCAPE_GL", "egl")


@pytest.fixture(scope="session")
def gl(gl_backend):
    from lumiscape.gpu import create_context

    ctx = create_context(gl_backend)
    yield ctx
    ctx.release()


@pytest.fixture
def on_other_backend(gl_backend, tmp_path):
    """`run(function)`: call `function(backend name)`, a module-level function of a test module,
    in a fresh process on the other GL backend and return the array it returns. The one way the
    cross-backend tests compare (each process makes its own context)."""
    import inspect
    import subprocess

    other = "osmesa" if gl_backend == "egl" else "egl"

    def run(function):
        source = Path(inspect.getfile(function)).resolve()
        out = tmp_path / f"{function.__name__}_{other}.npy"
        code = ("import importlib, sys, numpy as np; "
                f"sys.path[:0] = [{str(source.parent)!r}, {str(ROOT / 'tests')!r}]; "
                f"module = importlib.import_module({source.stem!r}); "
                f"np.save({str(out)!r}, np.asarray(module.{function.__name__}({other!r})))")
        subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
        return np.load(out)

    return run


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
