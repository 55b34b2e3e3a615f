"""Shaders live as files in the repository's ``shaders/`` folder and are loaded by name."""
from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

SHADER_DIR = Path(os.environ.get("LUMISCAPE_SHADERS", Path(__file__).resolve().parents[2] / "shaders"))


@lru_cache(maxsize=None)
def shader_source(name: str) -> str:
    """Source text of ``shaders/NAME`` (e.g. ``occlusion.vert``)."""
    path = SHADER_DIR / name
    if not path.is_file():
        raise FileNotFoundError(f"shader {name!r} not found in {SHADER_DIR}")
    return path.read_text()


def program(ctx, name: str):
    """Compile ``NAME.vert`` + ``NAME.frag`` into a moderngl program."""
    return ctx.program(vertex_shader=shader_source(f"{name}.vert"), fragment_shader=shader_source(f"{name}.frag"))


def compute(ctx, name: str):
    """Compile ``NAME.comp`` into a moderngl compute shader."""
    return ctx.compute_shader(shader_source(f"{name}.comp"))
