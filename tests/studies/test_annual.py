"""Annual studies from a weather file (issue: annual studies): the year's sums against the
file and pvlib, the vertical sky component against closed forms, the daylight coefficients
and the sun path against per-hour passes, the refinement rule, resume, and the command line."""
import numpy as np
import pytest

from helpers import write_scene
from lumiscape.cli import main
from lumiscape.render.options import options_from_config
from lumiscape.scene.loader import load_scene
from lumiscape.sky.weather import pvlib_data_file, read_weather, sun_positions
from lumiscape.studies.annual import AnnualStudy, refine_along_days

GREENSBORO = pvlib_data_file("723170TYA.CSV")
SITE = dict(lat=36.1, lon=-79.95, time="2026-06-21T12:00:00-05:00")


def _normal(tilt_deg, azimuth_deg):
    t, a = np.radians(tilt_deg), np.radians(azimuth_deg)
    return np.array([np.sin(t) * np.sin(a), np.sin(t) * np.cos(a), np.cos(t)])


def _study(tmp_path, points, normals, weather, objects="", gl_backend=None, **kw):
    scene = load_scene(write_scene(tmp_path, objects=objects, **SITE))
    box, options = options_from_config(scene.section("render"))
    return scene, box, options, AnnualStudy(scene, box, options, np.asarray(points, float), np.asarray(normals, float),
                                            weather, gl_backend=gl_backend, **kw)


# ---------------------------------------------------------------- the refinement (GL-free)

def test_refinement_copies_only_what_a_swept_disc_proves(rng):
    days = np.arange(60)
    truth = np.ones((60, 5), np.float32)
    truth[20:26, 0] = [0.3, 0.0, 0.0, 0.0, 0.5, 0.9]  # a shadow between the keys 16 and 24
    truth[41:44, 1] = [0.0, 0.0, 0.0]  # a thin one, between agreeing keys 40 and 48
    truth[:, 2] = 0.0  # always hidden
    truth[30:35, 3] = 0.25  # partial

    def evaluate(j, rows):
        return truth[j, rows]

    def sweep(a, b, rows):  # an oracle swept disc: wholly lit or hidden over a..b, else NaN
        span = truth[a:b + 1, rows]
        return np.where((span == 1).all(0), 1.0, np.where((span == 0).all(0), 0.0, np.nan))

    F, positions, work = refine_along_days(days, evaluate, 5, 8, sweep)
    assert np.array_equal(F, truth)
    assert work < 0.5 * truth.size  # receivers 2 and 4 are proven between keys, never bisected
    # without the sweep, agreeing ends are copied: the thin shadow between keys 40 and 48 is lost
    F2, _, _ = refine_along_days(days, evaluate, 5, 8)
    assert not np.array_equal(F2[:, 1], truth[:, 1]) and np.array_equal(F2[:, [0, 2, 3, 4]], truth[:, [0, 2, 3, 4]])


def test_runs_of_days_are_refined_separately():
    # a clock hour whose sun is up on two runs of days (spring and autumn): each run's ends are keys
    days = np.r_[np.arange(0, 10), np.arange(200, 215)]
    truth = np.zeros((len(days), 1), np.float32)
    truth[:10] = 1.0
    F, _, _ = refine_along_days(days, lambda j, rows: truth[j, rows], 1, 8)
    assert np.array_equal(F, truth)


# --------------------------------------------------------------- open site: the file and pvlib

def test_open_ground_and_facades_over_a_year_match_the_file_and_pvlib(tmp_path, gl_backend):
    import pandas as pd
    import pvlib

    weather = read_weather(GREENSBORO)
    faces = [(0, 180), (90, 180), (90, 90), (90, 0)]
    normals = np.array([_normal(*f) for f in faces])
    points = np.tile([0.0, 0.0, 1.0], (len(faces), 1))
    *_, study = _study(tmp_path, points, normals, weather, gl_backend=gl_backend)
    m = study.run(workers=0).metrics
    # the horizontal receiver: the file's own global horizontal irradiation (0.5%)
    assert m["H_total_kWhm2"][0] == pytest.approx(weather.ghi.sum() / 1000, rel=5e-3)
    # facades: pvlib's Perez (1990) transposition, ground black (albedo 0), within 3% a year
    alt, az, dist = sun_positions(weather)
    index = pd.DatetimeIndex(weather.times).tz_localize("UTC")
    for k, (tilt, azimuth) in enumerate(faces[1:], start=1):
        poa = pvlib.irradiance.get_total_irradiance(
            tilt, azimuth, 90 - alt, az, weather.dni, weather.ghi, weather.dhi,
            dni_extra=pvlib.irradiance.get_extra_radiation(index), airmass=pvlib.atmosphere.get_relative_airmass(90 - alt),
            albedo=0.0, model="perez")
        total = (np.nan_to_num(np.asarray(poa["poa_sky_diffuse"])).sum()
                 + np.nan_to_num(np.asarray(poa["poa_direct"]))[alt > 0].sum()) / 1000
        assert m["H_total_kWhm2"][k] == pytest.approx(total, rel=0.03), faces[k]
    up = alt > 0
    # open ground sees every sun-up hour, less the part of the disc below the horizon at the
    # hours whose middle has the sun within its radius of it (a circular segment)
    radius = 0.2666 / dist
    h = np.clip(alt[up] / radius[up], -1, 1)
    above = 1 - (np.arccos(h) - h * np.sqrt(1 - h ** 2)) / np.pi
    assert up.sum() - above.sum() > 3  # a few hours of the year graze the horizon
    assert m["sun_hours"][0] == pytest.approx(above.sum(), abs=0.3)
    assert m["APSH_pct"][0] == pytest.approx(100.0, abs=0.02) and m["WPSH_pct"][0] == pytest.approx(100.0, abs=0.02)
    assert np.allclose(m["VSC_pct"][1:], 39.62, atol=0.1)  # BRE 209: 39.6% for an open window
    assert sum(m[f"sun_hours_{s}"][0] for s in ("DJF", "MAM", "JJA", "SON")) == pytest.approx(m["sun_hours"][0])
    assert sum(m[f"H_total_kWhm2_{k:02d}"][0] for k in range(1, 13)) == pytest.approx(m["H_total_kWhm2"][0])
    # a south facade sees the sun only while it is south of east-west: fewer hours than the ground
    assert m["sun_hours"][0] > m["sun_hours"][1] > m["sun_hours"][3] > 0


# ------------------------------------------------------------------ VSC behind an obstruction

def test_vertical_sky_component_behind_a_long_obstruction_is_the_closed_form(tmp_path, gl_backend):
    # a wall 2 km long, 20 m in front of a window, whose top is 25 deg above the window's centre
    theta = np.radians(25.0)
    height = 1.0 + 20.0 * np.tan(theta)
    wall = (f'[[object]]\nprimitive = "box"\nsize = [2000, 1, {height}]\ntranslate = [0, 20.5, {height / 2}]\n')
    weather = read_weather(GREENSBORO)
    two_days = weather.subset((weather.month == 3) & (weather.day <= 2))
    *_, study = _study(tmp_path, [[0.0, 0.0, 1.0]], [[0.0, 1.0, 0.0]], two_days, objects=wall, gl_backend=gl_backend)
    vsc = study.run(workers=0).metrics["VSC_pct"][0]
    # CIE overcast sky over the strip above the obstruction's profile angle theta, integrated
    # by hand: ((pi/2)(1 - sin theta) + (4/3) cos^2 theta) / (7 pi / 3)
    closed = 100 * ((np.pi / 2) * (1 - np.sin(theta)) + (4 / 3) * np.cos(theta) ** 2) / (7 * np.pi / 3)
    assert closed == pytest.approx(27.31, abs=0.01)
    assert vsc == pytest.approx(closed, abs=0.3)


# --------------------------------------------------- daylight coefficients against per-hour passes

def test_daylight_coefficients_and_sun_path_match_per_hour_passes(tmp_path, gl_backend, gl):
    from lumiscape.box.lighting import build_illumination
    from lumiscape.render.points import light_points, sun_visible_fractions
    from lumiscape.render.timings import Timings
    from lumiscape.sky.sun import SunPosition
    from lumiscape.box.lighting import sun_only_illumination
    from lumiscape.culling.candidates import point_candidates

    town = '[generate]\nkind = "landscape"\npolygons = 600\nseed = 7\n'
    weather = read_weather(GREENSBORO)
    week = weather.subset((weather.month == 3) & (weather.day >= 10) & (weather.day < 17))
    scene = load_scene(write_scene(tmp_path, objects=town, **SITE))
    lo, hi = scene.vertices.min(0), scene.vertices.max(0)
    rng = np.random.default_rng(5)
    xy = lo[:2] + (hi[:2] - lo[:2]) * rng.uniform(0.2, 0.8, (40, 2))
    from lumiscape.studies.maps import surfaces_from_above

    z, normals, hit = surfaces_from_above(scene.vertices, scene.triangles, xy)
    assert hit.all()
    points = np.column_stack([xy, z]) + 0.05 * normals
    box, options = options_from_config(scene.section("render"))
    result = AnnualStudy(scene, box, options, points, normals, week, gl_backend=gl_backend, keep_hourly=True).run(workers=0)
    alt, az, dist = sun_positions(week)
    # the sky at 12 daytime hours: that hour's Perez sky in a sun-oriented box
    hours = np.nonzero(week.dhi > 0)[0][::6][:12]
    errors = []
    for h in hours:
        atmosphere = {"model": "perez", "horizontal_irradiance": float(week.dhi[h]), "direct_normal_Wm2": float(week.dni[h])}
        illum = build_illumination(SunPosition(float(alt[h]), float(az[h]), float(dist[h])), atmosphere, box,
                                   week.latitude, week.longitude, 3, correct=False)
        ref = light_points(gl, scene, illum, points, normals, options, Timings(),
                           candidates=point_candidates(scene, illum.box, options, points, normals),
                           passes=("skylight",)).E_sky.sum(1)
        seen = ref > 0.05 * week.dhi[h]
        errors.append((result.hourly["E_sky"][h][seen] - ref[seen]) / ref[seen])
    errors = np.concatenate(errors)
    assert np.sqrt(np.mean(errors ** 2)) < 0.012
    # the sun at every sun-up hour of the week
    ref_f = np.zeros((len(week), len(points)))
    for h in np.nonzero(alt > 0)[0]:
        illum = sun_only_illumination(box, alt[h], az[h], dist[h])
        ref_f[h] = sun_visible_fractions(gl, scene, illum, points, normals, options, Timings(),
                                         candidates=point_candidates(scene, illum.box, options, points, normals))
    assert np.abs(result.metrics["sun_hours"] - ref_f.sum(0)).max() <= 0.1
    assert 0.2 < (ref_f[alt > 0] == 0).mean() < 0.8  # the town shades a good share of the receivers


# ------------------------------------------------------------------------- resume and the CLI

def test_annual_tasks_resume_from_the_cache(tmp_path, gl_backend):
    weather = read_weather(GREENSBORO)
    days = weather.subset((weather.month == 6) & (weather.day <= 3))
    tower = '[[object]]\nprimitive = "box"\nsize = [10, 10, 30]\ntranslate = [0, 0, 15]\n'
    pts, nrm = [[0.0, -20.0, 0.05], [20.0, 0.0, 0.05]], [[0, 0, 1.0], [0, 0, 1.0]]
    *_, first = _study(tmp_path, pts, nrm, days, objects=tower, gl_backend=gl_backend, cache_dir=tmp_path / "c")
    a = first.run(workers=0)
    *_, again = _study(tmp_path, pts, nrm, days, objects=tower, gl_backend=gl_backend, cache_dir=tmp_path / "c")
    b = again.run(workers=0)
    assert b.stats["reused"] == len(again.tasks()) and b.stats["computed"] == 0
    for key in a.metrics:
        assert np.array_equal(a.metrics[key], b.metrics[key])
    *_, other = _study(tmp_path, pts, nrm, days, objects=tower, gl_backend=gl_backend, cache_dir=tmp_path / "c", key_days=4)
    assert other.fingerprint != first.fingerprint


def test_study_command_with_a_weather_file(tmp_path, gl_backend, capsys):
    tower = '[[object]]\nprimitive = "box"\nsize = [10, 10, 30]\ntranslate = [0, 0, 15]\n'
    scene = write_scene(tmp_path, objects=tower, **SITE)
    out, hourly, maps = tmp_path / "year.csv", tmp_path / "year.npz", tmp_path / "maps"
    args = ["study", str(scene), "--weather", str(GREENSBORO), "--grid", "ground:-30,-30,30,30,3,3,0.05", "-o", str(out),
            "--hourly", str(hourly), "--maps", str(maps), "--workers", "0", "--gl", gl_backend, "--quiet"]
    assert main(args) == 0
    header = out.read_text().splitlines()[0].split(",")
    for column in ("sun_hours", "APSH_pct", "WPSH_pct", "VSC_pct", "H_total_kWhm2", "H_total_kWhm2_12", "inside"):
        assert column in header
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape == (9, len(header))
    centre = rows[4, header.index("inside")]
    assert centre == 1  # the middle receiver is inside the tower
    with np.load(hourly) as data:
        assert data["E_sky"].shape == (8760, 9) and data["E_sky"].dtype == np.float32
    assert {p.name for p in maps.iterdir()} >= {"sun_hours.png", "APSH_pct.png", "VSC_pct.png"}
    err = capsys.readouterr().err
    assert "8,760 hours" in err
    # the scene's own site.weather, relative to the scene file
    (tmp_path / "w.csv").write_bytes(GREENSBORO.read_bytes())
    scene2 = tmp_path / "with_weather.toml"
    scene2.write_text(scene.read_text().replace('[site]\n', '[site]\nweather = "w.csv"\n', 1))
    assert main(["study", str(scene2), "--grid", "ground:-30,-30,30,30,3,3,0.05", "-o", str(tmp_path / "b.csv"),
                 "--workers", "0", "--gl", gl_backend, "--quiet"]) == 0
    assert np.array_equal(np.loadtxt(tmp_path / "b.csv", delimiter=",", skiprows=1), rows)


@pytest.mark.parametrize("extra,message", [
    (["--weather", "nope.epw"], "weather file nope.epw: not found"),
    (["--hourly", "h.npz"], "--hourly: only for an annual study"),
    (["--weather", str(GREENSBORO), "--date", "2026-03-01"], "--date: not used by an annual study"),
    (["--weather", str(GREENSBORO), "--key-days", "0"], "--key-days 0: expected 1 to 64"),
    (["--weather", str(GREENSBORO), "--hourly", "h.txt"], "h.txt"),
])
def test_annual_bad_input_is_one_line(tmp_path, capsys, extra, message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = write_scene(tmp_path, **SITE)
    code = main(["study", str(scene), "--grid", "ground:-1,-1,1,1,2,2", "-o", "o.csv", "--workers", "0"] + extra)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o.csv").exists()


def test_receivers_on_a_mesh_come_back_as_the_same_mesh_with_the_results(tmp_path, gl_backend):
    import trimesh

    # a south facade of 5 x 4 vertices in front of a tower, as a PLY file
    xs, zs = np.linspace(-4, 4, 5), np.linspace(1, 7, 4)
    X, Z = np.meshgrid(xs, zs)
    vertices = np.column_stack([X.ravel(), np.full(X.size, -12.0), Z.ravel()])
    faces = []
    for r in range(3):
        for c in range(4):
            a, b, d, e = r * 5 + c, r * 5 + c + 1, (r + 1) * 5 + c, (r + 1) * 5 + c + 1
            faces += [[a, b, e], [a, e, d]]  # counter-clockwise seen from the south: normal -y
    facade = tmp_path / "facade.ply"
    trimesh.Trimesh(vertices, faces, process=False).export(str(facade))
    tower = '[[object]]\nprimitive = "box"\nsize = [10, 10, 30]\ntranslate = [0, 0, 15]\n'
    scene = write_scene(tmp_path, objects=tower, **SITE)
    out, mesh_out = tmp_path / "facade.csv", tmp_path / "facade_out.ply"
    assert main(["study", str(scene), "--mesh", str(facade), "--mesh-out", str(mesh_out), "--colour-by", "sky_factor",
                 "--date", "2026-03-21", "--from", "09:00", "--to", "15:00", "--step", "2h", "-o", str(out),
                 "--workers", "0", "--gl", gl_backend, "--quiet"]) == 0
    header = out.read_text().splitlines()[0].split(",")
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert np.allclose(rows[:, header.index("ny")], -1.0)  # the mesh's own normals
    data = mesh_out.read_bytes()
    head = data[: data.index(b"end_header")].decode()
    assert "element vertex 20" in head and "property float sky_factor" in head and "property uchar red" in head
    # the binary vertex records: x y z (float), r g b a (uchar), then the attributes in order
    names = [line.split()[-1] for line in head.splitlines() if line.startswith("property") and "list" not in line]
    types = {"float": "<f4", "uchar": "u1"}
    dtype = np.dtype([(n, types[line.split()[1]]) for n, line in zip(names, [l for l in head.splitlines()
                     if l.startswith("property") and "list" not in l])])
    records = np.frombuffer(data[data.index(b"end_header\n") + 11:], dtype=dtype, count=20)
    assert np.allclose(records["sky_factor"], rows[:, header.index("sky_factor")], rtol=1e-6)
    assert np.allclose(records["sun_hours"], rows[:, header.index("sun_hours")], rtol=1e-6)
    # the colours follow sky_factor: the brightest vertex has the largest value
    shade = records["red"].astype(int) + records["green"] + records["blue"]
    assert np.argmax(shade) == np.argmax(records["sky_factor"]) or np.ptp(records["sky_factor"]) == 0
