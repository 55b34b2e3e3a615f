"""Shaders live as files in the repository's ``shaders/`` folder and are loaded by name.

The folder is the package ``lumiscape.shaders`` (pyproject's ``package-dir``), so the same files
are found in a checkout, an editable install and a wheel, through importlib.resources.
``LUMISCAPE_SHADERS`` names another folder (for trying edited shaders without reinstalling).
"""
from __future__ import annotations

import os
import re
import weakref
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lumiscape.gpu.constants import SHADER_DEFINE_TEXT


def shader_folder():
    """The folder the shaders are read from (a Path or an importlib.resources Traversable)."""
    if os.environ.get("LUMISCAPE_SHADERS"):
        return Path(os.environ["LUMISCAPE_SHADERS"])
    try:
        return resources.files("lumiscape.shaders")
    except ModuleNotFoundError:  # a checkout on sys.path, not installed: the folder beside the package
        return Path(__file__).resolve().parents[2] / "shaders"


@lru_cache(maxsize=None)
def shader_source(name: str) -> str:
    """Source text of ``shaders/NAME`` (e.g. ``occlusion.vert``), each ``#include "FILE"`` line
    replaced by that file of the same folder (GLSL has no includes of its own)."""
    folder = shader_folder()
    path = folder / name
    if not path.is_file():
        raise FileNotFoundError(f"shader {name!r} not found in {folder}")
    lines = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        match = re.match(r'\s*#include\s+"([^"]+)"', line)
        if match:
            lines += [shader_source(match.group(1)), f"#line {number + 1}"]
        else:
            lines.append(line)
    return "\n".join(lines) + "\n"


_PROGRAMS = weakref.WeakKeyDictionary()  # context -> {(kind, name): program}


def _cached(ctx, key, make):
    # One program per context and name, reused by every pass: a new program object would be
    # compiled (JIT on llvmpipe) again at its first draw. Users set their uniforms before use.
    programs = _PROGRAMS.setdefault(ctx, {})
    if key not in programs:
        programs[key] = make()
    return programs[key]


def with_defines(source: str, defines: dict | None) -> str:
    """`source` with ``#define NAME VALUE`` lines after its ``#version`` line, for
    `constants.SHADER_DEFINES` and `defines`: constants that Python and GLSL share have their
    one source in Python."""
    defines = {**SHADER_DEFINE_TEXT, **(defines or {})}
    head, _, rest = source.partition("\n")
    lines = "".join(f"#define {k} {v}\n" for k, v in sorted(defines.items()))
    return f"{head}\n{lines}#line 2\n{rest}"


def program(ctx, name: str, defines: dict | None = None):
    """``NAME.vert`` + ``NAME.frag`` as a moderngl program, compiled once per context (and
    set of `defines`, see `with_defines`)."""
    key = ("program", name, tuple(sorted((defines or {}).items())))
    return _cached(ctx, key, lambda: ctx.program(
        vertex_shader=with_defines(shader_source(f"{name}.vert"), defines),
        fragment_shader=with_defines(shader_source(f"{name}.frag"), defines)))


def compute(ctx, name: str):
    """``NAME.comp`` as a moderngl compute shader (with `constants.SHADER_DEFINES`), compiled
    once per context."""
    return _cached(ctx, ("compute", name), lambda: ctx.compute_shader(with_defines(shader_source(f"{name}.comp"), None)))
