"""Command line: outputs, stats, and one-line errors with exit status 2 (SPEC §9)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import write_scene
from lumiscape.cli import main

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenes" / "default.toml"


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "lumiscape", *map(str, args)], capture_output=True, text=True, cwd=cwd)


def test_sun_json():
    r = run("sun", "--lat", 35.68, "--lon", 139.77, "--time", "2026-01-21T12:00:00+09:00", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert set(data) == {"altitude_deg", "azimuth_deg", "distance_au", "angular_radius_deg", "direction"}
    assert data["altitude_deg"] == pytest.approx(34.37, abs=0.01)


def test_sky_json_day_and_night():
    r = run("sky", "--lat", 35.68, "--lon", 139.77, "--time", "2026-01-21T12:00:00+09:00", "--P", 0.8, "--json")
    data = json.loads(r.stdout)
    assert data["P_source"] == "given" and data["P"] == 0.8
    c = data["corrected"]
    assert c["direct_horizontal_Wm2"] / c["sky_horizontal_Wm2"] == pytest.approx(7.3, abs=0.05)
    assert c["direct_normal_Wm2"] == pytest.approx(data["s_sun"] * data["model"]["direct_normal_Wm2"], rel=1e-9)
    night = json.loads(run("sky", "--lat", 35.68, "--lon", 139.77, "--time", "2026-01-21T23:00:00+09:00", "--json").stdout)
    assert night["s_sun"] is None and night["s_sky"] is None and night["corrected"]["direct_normal_Wm2"] == 0
    assert night["P_source"] == "climatology"


@pytest.mark.gl
def test_render_default_scene_exr_and_stats(tmp_path, gl_backend):
    import OpenImageIO as oiio

    out, stats = tmp_path / "a.exr", tmp_path / "s.json"
    r = run("render", DEFAULT, "-o", out, "--width", 40, "--height", 30, "--stats", stats, "--gl", gl_backend, "--quiet")
    assert r.returncode == 0, r.stderr
    img = oiio.ImageBuf(str(out))
    names = list(img.spec().channelnames)
    assert names[:3] == ["R", "G", "B"]  # EXR keeps other channels in alphabetical order
    assert sorted(names[3:]) == sorted(["E_sky", "E_sun", "sun_fraction", "illuminance_lux", "Z", "A", "object_id",
                                        "P.X", "P.Y", "P.Z", "N.X", "N.Y", "N.Z",
                                        "albedo.R", "albedo.G", "albedo.B"])
    px = img.get_pixels(oiio.FLOAT)
    assert np.all(np.isfinite(px)) and px[..., :3].min() >= 0
    f = px[..., names.index("sun_fraction")]
    assert 0 <= f.min() and f.max() <= 1
    data = json.loads(stats.read_text())
    assert set(data["timings"]) == {"sky_distribution", "visible_surfaces", "candidate_limitation", "occlusion_sky",
                                    "illuminance_sky", "occlusion_direct", "illuminance_direct", "other", "total"}
    assert data["counts"]["polygons"] == 27403 and data["method"] == "proposed"
    assert not list(tmp_path.glob(".*"))  # no temporary files left


@pytest.mark.gl
def test_irradiance_csv(tmp_path, gl_backend):
    scene = write_scene(tmp_path, objects='[[object]]\nprimitive = "box"\nsize = [4, 4, 10]\ntranslate = [0, 0, 5]\n')
    pts = tmp_path / "p.csv"
    pts.write_text("x,y,z,nx,ny,nz\n100,100,0,0,0,1\n0,0,10,0,0,1\n")
    r = run("irradiance", scene, "--points", pts, "--gl", gl_backend)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "x,y,z,nx,ny,nz,E_sky,E_sun,sun_fraction,E_total,lux,inside"
    open_e = float(lines[1].split(",")[6])
    assert open_e == pytest.approx(np.pi, rel=2e-9)  # the CSV keeps 10 digits
    # a summary line last on stderr (the CSV went to stdout; the line before warns of the material)
    assert r.stderr.splitlines()[-1].startswith("irradiance: 2 receivers (2 with their own skylight passes, "
                                                "0 inside solids), ")



@pytest.mark.gl
def test_a_grid_takes_adaptive_points_unless_accurate(tmp_path, gl_backend):
    """`irradiance --grid` at the default quality computes the skylight at some receivers and
    says how many (`sky_points`); `--quality accurate` and receivers from `--points` compute
    every one (and says so in the same keys); the rows and their order are the same."""
    scene = write_scene(tmp_path, objects='[[object]]\nprimitive = "box"\nsize = [6, 6, 10]\ntranslate = [0, 0, 5]\n')
    grid = "ground:-30,-12,30,12,40,16,0.05"
    counts = {}
    for name, extra in (("default", []), ("accurate", ["--quality", "accurate"])):
        out, stats = tmp_path / f"{name}.csv", tmp_path / f"{name}.json"
        r = run("irradiance", scene, "--grid", grid, "-o", out, "--stats", stats, "--gl", gl_backend, "--quiet", *extra)
        assert r.returncode == 0, r.stderr
        counts[name] = json.loads(stats.read_text())["counts"]
        rows = np.genfromtxt(out, delimiter=",", names=True)
        assert len(rows) == 640 and rows["x"][0] == pytest.approx(-29.25) and rows["y"][0] == pytest.approx(11.25)
    assert counts["default"]["sky_points"] + counts["default"]["interpolated_points"] == 640
    assert counts["default"]["sky_points"] < 640
    assert counts["accurate"]["sky_points"] == 640 and counts["accurate"]["interpolated_points"] == 0
    assert counts["default"]["inside_receivers"] == counts["accurate"]["inside_receivers"] > 0


@pytest.mark.gl
def test_irradiance_on_a_mesh_comes_back_as_the_same_mesh(tmp_path, gl_backend):
    import trimesh

    # a roof (normals up) over a 4 x 4 x 10 m box and a strip on its east wall (normals +x),
    # 5 cm off the surfaces; under the uniform sky of radiance 1 an open horizontal receiver
    # sees pi, an open vertical one pi / 2 (the ground below the horizon gives nothing)
    roof = trimesh.Trimesh([[-1, -1, 10.05], [1, -1, 10.05], [1, 1, 10.05], [-1, 1, 10.05]],
                           [[0, 1, 2], [0, 2, 3]], process=False)
    wall = trimesh.Trimesh([[2.05, -1, 4], [2.05, 1, 4], [2.05, 1, 6], [2.05, -1, 6]],
                           [[0, 1, 2], [0, 2, 3]], process=False)
    mesh = tmp_path / "parts.ply"
    trimesh.util.concatenate([roof, wall]).export(str(mesh))
    scene = write_scene(tmp_path, objects='[[object]]\nprimitive = "box"\nsize = [4, 4, 10]\ntranslate = [0, 0, 5]\n')
    out, mesh_out = tmp_path / "e.csv", tmp_path / "e.ply"
    r = run("irradiance", scene, "--mesh", mesh, "--mesh-out", mesh_out, "--colour-by", "E_sky", "-o", out,
            "--gl", gl_backend, "--quiet")
    assert r.returncode == 0, r.stderr
    header = out.read_text().splitlines()[0].split(",")
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.allclose(rows[:4, header.index("nz")], 1.0) and np.allclose(rows[4:, header.index("nx")], 1.0)
    e_sky = rows[:, header.index("E_sky")]
    assert e_sky[:4] == pytest.approx(np.pi, rel=1e-6)
    assert e_sky[4:] == pytest.approx(np.pi / 2, rel=2e-3)  # the box behind the wall's plane hides nothing
    back = trimesh.load(str(mesh_out), process=False)
    assert len(back.vertices) == 8 and np.allclose(back.vertices, rows[:, :3])
    attrs = back.metadata["_ply_raw"]["vertex"]["data"]
    for name in ("E_sky", "E_sun", "sun_fraction", "lux"):
        assert np.allclose(attrs[name], rows[:, header.index(name)], rtol=1e-6)
    # coloured by E_sky: the roof's vertices (the largest) are the brightest
    shade = back.visual.vertex_colors[:, :3].astype(int).sum(axis=1)
    assert shade[:4].min() > shade[4:].max()
    bad = run("irradiance", scene, "--points", tmp_path / "none.csv", "--mesh-out", mesh_out)
    assert bad.returncode == 2 and "--mesh-out needs --mesh" in bad.stderr

BAD = [
    ("render", "{missing}", "-o", "{out}.png"),
    ("render", "{scene}", "-o", "{out}.tiff"),
    ("render", "{scene}", "-o", "{tmp}/no/such/dir/x.png"),
    ("render", "{scene}", "-o", "{out}.png", "--gl", "vulkan"),
    ("render", "{scene}", "-o", "{out}.png", "--set", "render.N1=10"),
    ("render", "{scene}", "-o", "{out}.png", "--set", "render.Nc=11"),
    ("render", "{scene}", "-o", "{out}.png", "--set", "site.latitude=95"),
    ("render", "{scene}", "-o", "{out}.png", "--set", "site.time='2026-01-01T00:00:00'"),
    ("render", "{scene}", "-o", "{out}.png", "--set", "render.colour=1"),
    ("render", "{scene}", "-o", "{out}.png", "--method", "magic"),
    ("sun", "--lat", "100", "--lon", "0", "--time", "2026-01-01T00:00:00+00:00"),
    ("sun", "--lat", "10", "--lon", "0", "--time", "2026-01-01T00:00:00"),
    ("sky", "--lat", "10", "--lon", "0", "--time", "2026-01-01T12:00:00+00:00", "--P", "1.5"),
    ("irradiance", "{scene}", "--points", "{tmp}/nope.csv"),
    ("irradiance", "{scene}", "--grid", "ground:0,0,1e308,10,5,5", "-o", "{out}.csv"),
    ("irradiance", "{scene}", "--grid", "facade:0,0,1e200,0,0,10,5,5", "-o", "{out}.csv"),
    ("irradiance", "{scene}", "--points", "{tmp}/far.csv", "-o", "{out}.csv"),
    ("frobnicate",),
]


@pytest.mark.parametrize("argv", BAD)
def test_bad_input_is_one_line_exit_2(tmp_path, argv, capsys):
    scene = write_scene(tmp_path, camera="[camera]\nposition=[10,10,10]\nlook_at=[0,0,0]\nwidth=8\nheight=6\n")
    subs = {"scene": scene, "missing": tmp_path / "missing.toml", "out": tmp_path / "out", "tmp": tmp_path}
    (tmp_path / "far.csv").write_text("x,y,z,nx,ny,nz\n0,0,1,0,0,1\n1e308,0,1,0,0,1\n")  # beyond the bound
    args = [a.format(**subs) for a in argv]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("lumiscape: error:") and "Traceback" not in err
    assert not [p for p in tmp_path.iterdir() if p.name.startswith("out") or p.name.startswith(".")]


@pytest.mark.gl
def test_a_reader_that_goes_away_ends_the_run_quietly(tmp_path, gl_backend):
    """`irradiance ... | head -1`: no traceback and no internal error when stdout closes."""
    scene = write_scene(tmp_path)
    proc = subprocess.run(f"{sys.executable} -m lumiscape irradiance {scene} --grid ground:-5,-5,5,5,60,60 --quiet "
                          f"--gl {gl_backend} | head -1", shell=True, capture_output=True, text=True)
    assert proc.stdout.startswith("x,y,z,") and proc.stderr == ""


def test_existing_output_untouched_on_error(tmp_path, capsys):
    scene = write_scene(tmp_path, camera="[camera]\nposition=[10,10,10]\nlook_at=[0,0,0]\n")
    out = tmp_path / "keep.png"
    out.write_bytes(b"precious")
    assert main(["render", str(scene), "-o", str(out), "--set", "render.N2=2"]) == 2
    assert out.read_bytes() == b"precious"
