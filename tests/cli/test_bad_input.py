"""Bad input: a one-line message naming the problem, exit status 2, nothing written (issue:
hard cases and bad input). Property-based tests over scene files and parameters."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lumiscape.cli import main
from lumiscape.errors import GLUnavailableError, InputError
from lumiscape.render.options import options_from_config
from lumiscape.scene.loader import build_scene

HEAD = """
[site]
latitude = 35.0
longitude = 135.0
time = "2026-06-21T12:00:00+09:00"
[camera]
position = [10, 10, 10]
look_at = [0, 0, 0]
width = 8
height = 6
"""

CASES = {
    "malformed": ("[site\nlatitude = 1", "malformed TOML"),
    "unknown_table": (HEAD + "[sky]\nx = 1\n", "unknown table 'sky'"),
    "unknown_key": (HEAD + "[render]\nN7 = 3\n", "render.N7"),
    "wrong_type": (HEAD + "[render]\nN1 = 'eleven'\n", "render.N1"),
    "latitude": (HEAD.replace("35.0", "135.0", 1), "latitude"),
    "N1_even": (HEAD + "[render]\nN1 = 10\n", "render.N1"),
    "interpolation": (HEAD + "[render]\ninterpolation = 'smooth'\n", "render.interpolation"),
    "interpolation_basis": (HEAD + "[render]\ninterpolation_basis = 'sun'\n", "render.interpolation_basis"),
    "point_lattice": (HEAD + "[render]\npoint_lattice = 5\n", "render.point_lattice"),
    "small_node_factor": (HEAD + "[render]\nsmall_node_factor = 0.5\n", "render.small_node_factor"),
    "near_first": (HEAD + "[render]\nnear_first = 'yes'\n", "render.near_first"),
    "triangle_cull": (HEAD + "[render]\ntriangle_cull = 1\n", "render.triangle_cull"),
    "overlap": (HEAD + "[render]\noverlap = \"yes\"\n", "render.overlap"),
    "near_distance": (HEAD + "[render]\nnear_distance = -5.0\n", "render.near_distance"),
    "Nc_ge_N1": (HEAD + "[render]\nN1 = 5\nNc = 5\n", "render.Nc"),
    "negative_reflectance": (HEAD + "[[material]]\nname='m'\ndiffuse=[-0.1, 0.5, 0.5]\n", "diffuse"),
    "reflectance_above_1": (HEAD + "[[material]]\nname='m'\ndiffuse=[0.5, 1.5, 0.5]\n", "diffuse"),
    "no_offset": (HEAD.replace("+09:00", ""), "no UTC offset"),
    "missing_mesh": (HEAD + "[[object]]\nmesh = 'nope.obj'\n", "file not found"),
    "unreadable_mesh": (HEAD + "[[object]]\nmesh = 'junk.obj'\n", "object[0]"),
    "nan_vertices": (HEAD + "[[object]]\nvertices = [[0,0,0],[1,0,0],[0,nan,0]]\ntriangles=[[0,1,2]]\n", "NaN or Inf"),
    "inf_vertices": (HEAD + "[[object]]\nvertices = [[0,0,0],[1,0,inf],[0,1,0]]\ntriangles=[[0,1,2]]\n", "NaN or Inf"),
    "empty_mesh": (HEAD + "[[object]]\nmesh = 'empty.obj'\n", "object[0]"),
    "bad_index": (HEAD + "[[object]]\nvertices = [[0,0,0],[1,0,0],[0,1,0]]\ntriangles=[[0,1,3]]\n", "out of range"),
    "bad_P": (HEAD + "[atmosphere]\nP = 1.5\n", "atmosphere.P"),
    "bad_model": (HEAD + "[atmosphere]\nmodel = 'foggy'\n", "atmosphere.model"),
    "bad_material_ref": (HEAD + "[[object]]\nprimitive='box'\nmaterial='gold'\n", "no such material"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scene_files(tmp_path, capsys, case):
    text, needle = CASES[case]
    (tmp_path / "junk.obj").write_bytes(b"\x00\xff garbage \x00 v 1 2\nf 9 9 9\n")
    (tmp_path / "empty.obj").write_text("# nothing here\n")
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    out = tmp_path / "out.png"
    assert main(["render", str(scene), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lumiscape: error:"), err
    assert needle in err, err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_unwritable_output_paths(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(HEAD)
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    assert main(["render", str(scene), "-o", str(blocker / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    folder = tmp_path / "dir.png"
    folder.mkdir()
    assert main(["render", str(scene), "-o", str(folder)]) == 2
    assert "cannot be replaced" in capsys.readouterr().err


@pytest.mark.gl
def test_empty_scene_renders_the_sky(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(HEAD)
    assert main(["render", str(scene), "-o", str(tmp_path / "sky.png"), "--quiet"]) == 0
    assert (tmp_path / "sky.png").stat().st_size > 0


@pytest.mark.faked_gl
def test_missing_gl_library_names_the_package(monkeypatch):
    from lumiscape.gpu import context

    def no_library(name, *a, **k):
        raise OSError(f"{name}: cannot open shared object file")

    monkeypatch.setattr(context.ctypes.util, "find_library", lambda name: None)
    monkeypatch.setattr(context.ctypes, "CDLL", no_library)
    for backend, package in (("osmesa", "libosmesa6"), ("egl", "libegl1")):
        with pytest.raises(GLUnavailableError, match=package):
            context.create_context(backend)


def test_unknown_backend():
    from lumiscape.gpu import create_context

    with pytest.raises(InputError, match="expected one of egl, osmesa"):
        create_context("directx")


# --- property-based: random parameter combinations give a clean error or finite output ------

def num(lo, hi):
    """Floats in [lo, hi], plus the non-finite values."""
    return st.one_of(st.floats(lo, hi), st.sampled_from([float("nan"), float("inf"), -float("inf")]))


render_values = st.fixed_dictionaries({}, optional={
    "N1": st.integers(-3, 40), "Nc": st.integers(-1, 15), "N2": st.integers(-1, 25), "N3": st.integers(-1, 25),
    "box_half_width": num(-1, 6), "supersample": st.integers(-1, 10),
    "side_rule": st.sampled_from(["energy", "uniform", "other"]), "method": st.sampled_from(["proposed", "conventional", "x"]),
    "exposure": num(-1, 10)})


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(render_values)
def test_render_options_clean_error_or_valid(cfg):
    try:
        box, opts = options_from_config(cfg)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert box.N1 % 2 == 1 and box.Nc < box.N1 and opts.supersample >= 1


site_values = st.fixed_dictionaries({
    "latitude": st.one_of(num(-120, 120), st.text(max_size=3)),
    "longitude": st.floats(-400, 400, allow_nan=False),
    "time": st.sampled_from(["2026-06-21T12:00:00+09:00", "2026-06-21T12:00:00", "2026-02-30T00:00:00Z", "noon",
                             "2026-12-21T03:00:00-05:00"]),
})
atmos_values = st.fixed_dictionaries({}, optional={
    "model": st.sampled_from(["single-scattering", "uniform", "cie-overcast", "cie-general", "x"]),
    "P": num(-0.5, 1.5), "type": st.integers(-2, 18),
    "zenith_radiance": st.floats(-1, 100), "aerosol_scattering": st.floats(-1e-4, 2e-3)})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(site_values, atmos_values, st.lists(st.lists(num(-50, 50),
                                                    min_size=3, max_size=3), min_size=0, max_size=6))
def test_scene_and_sky_clean_error_or_finite(site, atmosphere, vertices):
    from lumiscape.render.pipeline import moment_illumination

    cfg = {"site": site, "atmosphere": atmosphere}
    if vertices:
        tris = [[i, (i + 1) % len(vertices), (i + 2) % len(vertices)] for i in range(max(len(vertices) - 2, 1))]
        cfg["object"] = [{"vertices": vertices, "triangles": tris}]
    try:
        scene = build_scene(cfg, Path("/tmp/h.toml"))
        box, _ = options_from_config({})
        illum = moment_illumination(scene, box)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert np.all(np.isfinite(illum.box.C)) and np.all(np.isfinite(illum.direct_normal))
    assert np.all(np.isfinite(scene.vertices))


@pytest.mark.gl
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(st.floats(-20, 20), min_size=3, max_size=3), min_size=3, max_size=12),
       st.lists(st.lists(st.floats(-10, 10), min_size=3, max_size=3), min_size=1, max_size=4),
       st.floats(-10, 90), st.sampled_from(["proposed", "conventional"]),
       st.sampled_from([dict(), dict(N1=3, Nc=1, N2=1, N3=1), dict(N1=15, Nc=5, N2=11, N3=5)]))
def test_random_geometry_gives_finite_light(gl, vertices, normals, altitude, method, grid):
    from lumiscape.culling.candidates import CandidateSelector
    from lumiscape.box.lighting import build_illumination
    from lumiscape.box.parallelepiped import BoxSettings
    from lumiscape.render.options import RenderOptions
    from lumiscape.render.points import light_points
    from lumiscape.render.timings import Timings
    from lumiscape.sky.sun import SunPosition

    tris = [[i, i + 1, i + 2] for i in range(len(vertices) - 2)]
    cfg = {"site": {"latitude": 10.0, "longitude": 0.0, "time": "2026-03-21T12:00:00+00:00"},
           "object": [{"vertices": vertices, "triangles": tris}]}
    scene = build_scene(cfg, Path("/tmp/p.toml"))
    n = np.asarray(normals, float)
    keep = np.linalg.norm(n, axis=1) > 1e-3
    if not keep.any():
        return
    n = n[keep] / np.linalg.norm(n[keep], axis=1, keepdims=True)
    pts = np.zeros_like(n)
    illum = build_illumination(SunPosition(altitude, 123.0), {"P": 0.7}, BoxSettings(**grid), 10.0, 0.0, 3)
    options = RenderOptions(method=method)
    cand = CandidateSelector(scene, illum.box, options, pts, n) if method == "proposed" and scene.n_polygons else None
    lit = light_points(gl, scene, illum, pts, n, options, Timings(), candidates=cand)
    assert np.all(np.isfinite(lit.E_sky)) and np.all(lit.E_sky >= 0)
    assert np.all(np.isfinite(lit.E_sun)) and np.all((0 <= lit.sun_fraction) & (lit.sun_fraction <= 1))


# ---------------------------------------------------------------- hardening (issue: hardening)

def _run(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "lumiscape", *map(str, args)], capture_output=True, text=True)


def _one_line(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_far_vertex_is_an_error_naming_the_object(tmp_path):
    text = HEAD + "[[object]]\nname = 'far'\nvertices = [[0,0,0],[10,0,0],[0,10,0],[1e30,0,0]]\ntriangles = [[0,1,2]]\n"
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(InputError, match=r"object\[0\].*1e\+30 m.*at most 1e\+08 m"):
        build_scene(__import__("tomllib").loads(text), tmp_path / "s.toml")


def test_degeneracy_is_relative_to_each_triangle(capsys):
    # A normal 10 m triangle beside a huge one and a needle: only the needle and the repeated
    # vertex are dropped, and said once.
    cfg = {"site": {"latitude": 10.0, "longitude": 0.0, "time": "2026-03-21T12:00:00+00:00"},
           "object": [{"name": "house", "vertices": [[0, 0, 0], [10, 0, 0], [0, 10, 0]], "triangles": [[0, 1, 2]]},
                      {"name": "big", "vertices": [[0, 0, 0], [1e7, 0, 0], [0, 1e7, 0]], "triangles": [[0, 1, 2]]},
                      {"name": "bad", "vertices": [[0, 0, 0], [10, 0, 0], [5, 1e-12, 0], [1, 1, 1]],
                       "triangles": [[0, 1, 2], [3, 3, 0]]}]}
    scene = build_scene(cfg, Path("/tmp/d.toml"))
    assert scene.n_polygons == 2 and scene.removed_degenerate == 2
    err = capsys.readouterr().err
    dropped = [line for line in err.splitlines() if "degenerate" in line]
    assert len(dropped) == 1 and "2 degenerate triangles dropped" in err and "bad (2)" in err
    cfg["object"] = cfg["object"][2:]
    scene = build_scene(cfg, Path("/tmp/d.toml"))
    assert scene.n_polygons == 0 and "no geometry left" in capsys.readouterr().err


def test_huge_receiver_normal_is_normalised(tmp_path):
    from lumiscape.cli import read_points_csv

    (tmp_path / "p.csv").write_text("x,y,z,nx,ny,nz\n0,0,1,0,0,1e308\n0,0,1,1e-320,0,0\n")
    _, normals = read_points_csv(tmp_path / "p.csv")
    assert np.allclose(normals, [[0, 0, 1], [1, 0, 0]])


def test_offset_conflicting_with_timezone(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(HEAD.replace('time = "2026-06-21T12:00:00+09:00"',
                              'time = "2026-06-21T12:00:00+01:00"\ntimezone = "Asia/Tokyo"'))
    assert main(["render", str(p), "-o", str(tmp_path / "x.png")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(p) in line and "site.time" in line and "+01:00" in line and "+09:00" in line
    p.write_text(HEAD.replace('time = "2026-06-21T12:00:00+09:00"',
                              'time = "2026-01-21T12:00:00+01:00"\ntimezone = "Europe/Paris"'))
    from lumiscape.scene.loader import load_scene
    from lumiscape.scene.site import clock_name

    scene = load_scene(p)
    assert clock_name(scene.time.tzinfo) == "Europe/Paris"
    # A study date in summer follows the zone's daylight saving time, not January's +01:00.
    from lumiscape.studies.study import StudyWindow
    import datetime as dt

    w = StudyWindow.build(dt.date(2026, 7, 1), 12.0, 13.0, 3600.0, scene.time.tzinfo)
    assert w.times[0].utcoffset() == dt.timedelta(hours=2)
    assert "fixed offset" in clock_name(dt.timezone(dt.timedelta(hours=1)))


def test_step_count_is_limited(tmp_path, capsys):
    args = ["study", str(tmp_path / "nope.toml"), "--grid", "ground:0,0,1,1,1,1", "-o", str(tmp_path / "o.csv"),
            "--step", "1s", "--from", "06:00", "--to", "16:00"]
    (tmp_path / "nope.toml").write_text(HEAD)
    assert main(args + ["--workers", "0"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "36001 steps" in line and "--max-steps" in line
    assert not (tmp_path / "o.csv").exists()


def test_messages_name_file_key_value_and_source(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(HEAD.replace("latitude = 35.0", "latitude = 91"))
    assert main(["render", str(p), "-o", str(tmp_path / "x.png")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(p) in line and "site.latitude = 91" in line
    p.write_text(HEAD)
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--set", "render.foo=1"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "--set" in line and "render.foo" in line and str(p) not in line
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--set", "render.N1=10"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.count("--set render.N1=10") == 1 and "odd" in line
    for value in ("0", "1.5"):
        assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--set", f"atmosphere.P={value}"]) == 2
        assert "out of range (0, 1]" in _one_line(capsys.readouterr().err)


@pytest.mark.gl
def test_framebuffer_beyond_the_device_says_the_limit(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(HEAD + "[[material]]\nname = 'm'\n[[object]]\nprimitive = 'box'\nsize = [1, 1, 1]\nmaterial = 'm'\n")
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--width", "16384", "--height", "16384"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "16384 x 16384" in line and ("limit" in line or "cannot make" in line)
    assert not (tmp_path / "x.png").exists()


def test_command_line_a_user_expects():
    from lumiscape import __version__

    r = _run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"lumiscape {__version__}"
    r = _run("sun", "--lat", 35.68, "--lon", 139.77, "--time", "2026-01-21T12:00", "--timezone", "Asia/Tokyo", "--json")
    assert r.returncode == 0, r.stderr
    r = _run("sky", "--lat", 35.68, "--lon", 139.77, "--time", "2026-01-21T12:00", "--timezone", "Asia/Tokyo")
    assert r.returncode == 0, r.stderr
    r = _run("sun", "--lat", 35.68, "--lon", 139.77, "--time", "2026-01-21T12:00+09:00", "--elevation", "-1e6")
    assert r.returncode == 2 and "--elevation = -1000000.0: out of range" in _one_line(r.stderr)
    r = _run("render", "x.toml", "-o", "x.png", "--method", "fast")
    assert r.returncode == 2 and "choose from 'proposed', 'conventional'" in _one_line(r.stderr)
    for command in ("render", "irradiance", "sun", "sky", "season", "study", "info"):
        text = _run(command, "--help").stdout
        options = [w for w in text.split() if w.startswith("--") and w not in ("--help",)]
        assert options, command
    import argparse

    from lumiscape.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"{name} {action.option_strings or action.dest}: no help text"


def test_empty_grid_is_a_clear_error(capsys):
    assert main(["irradiance", "scene.toml", "--grid", ""]) == 2
    assert "--grid" in _one_line(capsys.readouterr().err)
