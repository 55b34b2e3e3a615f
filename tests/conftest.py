"""Shared fixtures. GL tests run on the backend named by LUMISCAPE_GL (default egl); CI runs
the whole suite once per backend."""
import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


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
def rng():
    return np.random.default_rng(12345)
