"""Studies over time (issue 8): windows, integrals against independent computations, the same
numbers on every executor, retries, resume and the command line."""
import datetime as dt
import socket
import subprocess
import sys

import numpy as np
import pytest

from helpers import write_scene
from lumiscape.cli import main, sky_report
from lumiscape.errors import InputError
from lumiscape.render.options import options_from_config
from lumiscape.scene.loader import load_scene
from lumiscape.studies.study import Study, StudyFailed, StudyWindow, compute_step, parse_clock, parse_step, solar_to_clock
from lumiscape.sky.sun import solar_position, solar_positions

TOKYO = dict(lat=35.68, lon=139.77, time="2026-12-21T12:00:00+09:00")
PHYSICAL = 'model = "single-scattering"\nP = 0.8'
TOWER = '[[object]]\nprimitive = "box"\nsize = [10, 10, 30]\ntranslate = [0, 0, 15]\n'
DAY = dt.date(2026, 12, 21)


def _study(path, points, normals, start, end, step_s, cache=None, solar_time=False, **kw):
    scene = load_scene(path)
    box, options = options_from_config(scene.section("render"))
    window = StudyWindow.build(DAY, start, end, step_s, scene.time.tzinfo, scene.latitude, scene.longitude, solar_time)
    return Study(scene, box, options, points, normals, window, cache_dir=cache, **kw)


def _ground(xs, ys):
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1)
    return pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))


# ------------------------------------------------------------------------- time window

def test_steps_and_clock_times_parse_with_units():
    assert parse_step("10min") == 600 and parse_step("600s") == 600 and parse_step("0.5h") == 1800
    assert parse_step("15") == 900  # bare numbers are minutes
    assert parse_clock("08:30", "--from") == 8.5 and parse_clock("24:00", "--to") == 24.0
    for bad in ("0s", "abc", "25h", "-5min", "nanmin"):
        with pytest.raises(InputError, match="--step"):
            parse_step(bad)
    for bad in ("8", "24:01", "08:60", "x:y"):
        with pytest.raises(InputError, match="--from"):
            parse_clock(bad, "--from")


def test_window_weights_are_the_trapezoid_rule_and_end_exactly():
    tz = dt.timezone(dt.timedelta(hours=9))
    w = StudyWindow.build(DAY, 8.0, 9.0, 1500, tz)  # 25-min steps: 08:00, 08:25, 08:50, 09:00
    assert [t.strftime("%H:%M") for t in w.times] == ["08:00", "08:25", "08:50", "09:00"]
    assert w.weights_h.sum() == pytest.approx(1.0)
    assert w.weights_h == pytest.approx([25 / 120, 25 / 60, (25 + 10) / 120, 10 / 120])
    with pytest.raises(InputError, match="--to must be after --from"):
        StudyWindow.build(DAY, 9.0, 8.0, 600, tz)


def test_true_solar_noon_puts_the_sun_due_south():
    tz = dt.timezone(dt.timedelta(hours=9))
    noon = solar_to_clock(DAY, 12.0, 35.68, 139.77, tz)
    # Tokyo lies 4.77 deg east of its zone's meridian (-19.1 min) and on Dec 21 the equation
    # of time is about +1.9 min, so solar noon comes near 11:39 clock time
    assert abs((noon - dt.datetime(2026, 12, 21, 11, 39, tzinfo=tz)).total_seconds()) < 90
    assert solar_position(35.68, 139.77, noon).azimuth_deg == pytest.approx(180.0, abs=0.02)
    morning = solar_to_clock(DAY, 9.0, 35.68, 139.77, tz)
    # three solar hours are three clock hours but for the drift of the equation of time
    # (about 30 s a day near the December solstice: under 4 s in 3 h)
    assert (noon - morning).total_seconds() == pytest.approx(3 * 3600, abs=5)


# ------------------------------------------------------------- against independent values

def _in_hull(points2, hull2):
    """(n,) bool: points inside a convex polygon (counter-clockwise vertices)."""
    inside = np.ones(len(points2), bool)
    for a, b in zip(hull2, np.roll(hull2, -1, axis=0)):
        inside &= (b[0] - a[0]) * (points2[:, 1] - a[1]) - (b[1] - a[1]) * (points2[:, 0] - a[0]) >= 0
    return inside


def _convex_hull(p):
    p = sorted(map(tuple, np.round(p, 12)))

    def half(seq):
        out = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(q)
        return out
    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


@pytest.mark.gl
def test_shadow_hours_match_the_shadow_polygon_from_the_sun_path(tmp_path, gl_backend):
    """Shade hours beside a 10 x 10 x 30 m tower against the tower's shadow polygon (its corners
    projected along the sun direction onto the ground) at one-minute sun positions."""
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    pts, nrm = _ground(np.linspace(-45, 45, 7), np.linspace(12, 120, 7))
    step = 1200
    result = _study(scene, pts, nrm, 8.0, 16.0, step, gl_backend=gl_backend).run(workers=0)
    tz = dt.timezone(dt.timedelta(hours=9))
    minutes = [dt.datetime(2026, 12, 21, 8, tzinfo=tz) + dt.timedelta(minutes=m) for m in range(0, 481)]
    corners = np.array([[x, y, z] for x in (-5, 5) for y in (-5, 5) for z in (0, 30)], float)
    shade = np.zeros(len(pts))
    for k, sun in enumerate(solar_positions(35.68, 139.77, minutes)):
        s = sun.direction
        shadow = corners[:, :2] - corners[:, 2:3] * s[:2] / s[2]
        weight = 0.5 if k in (0, len(minutes) - 1) else 1.0
        shade += weight / 60.0 * _in_hull(pts[:, :2], _convex_hull(shadow))
    assert shade.max() > 2.0 and (shade == 0).any()  # the grid spans long shade and open ground
    assert np.abs(result.shade_hours - shade).max() <= step / 3600.0
    assert result.sun_hours + result.shade_hours == pytest.approx(np.full(len(pts), 8.0))


def test_daily_irradiation_is_the_integral_of_the_sky_command(tmp_path, gl_backend):
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, **TOKYO)
    pts, nrm = np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]])
    result = _study(scene, pts, nrm, 8.0, 16.0, 2400, gl_backend=gl_backend).run(workers=0)
    tz = dt.timezone(dt.timedelta(hours=9))
    times = [dt.datetime(2026, 12, 21, 8, tzinfo=tz) + dt.timedelta(minutes=m) for m in range(0, 481, 15)]
    rows = [sky_report(35.68, 139.77, t.isoformat(), P=0.8)["corrected"] for t in times]
    direct = np.array([r["direct_horizontal_Wm2"] for r in rows])
    sky = np.array([r["sky_horizontal_Wm2"] for r in rows])
    w = np.full(len(times), 15 / 60)
    w[[0, -1]] /= 2
    assert result.H_direct[0] == pytest.approx(w @ direct, rel=0.005)
    assert result.H_sky[0] == pytest.approx(w @ sky, rel=0.005)
    assert result.H_total[0] == pytest.approx(w @ (direct + sky), rel=0.005)
    assert result.sky_factor[0] == pytest.approx(1.0, abs=1e-12) and result.sun_hours[0] == pytest.approx(8.0)


@pytest.mark.gl
def test_sky_factor_is_the_share_of_sky_against_ray_casting(tmp_path, gl_backend):
    from lumiscape.reference import RayCaster, sky_reference
    from lumiscape.sky.skymodels import make_sky_model

    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    pts = np.array([[0.0, -6.0, 1.0], [0.0, -12.0, 0.0], [14.0, 9.0, 0.0]])
    nrm = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    result = _study(scene, pts, nrm, 12.0, 12.5, 1800, gl_backend=gl_backend).run(workers=0)
    # a facade facing away from the tower sees the open half sky
    assert result.sky_factor[0] == pytest.approx(0.5, abs=2e-3)
    loaded = load_scene(scene)
    caster = RayCaster(loaded.vertices[loaded.triangles], prefer_embree=False)
    uniform = make_sky_model({"model": "uniform", "zenith_radiance": 1.0}, solar_position(0, 0, TOKYO["time"]))
    for p, n, got in zip(pts[1:], nrm[1:], result.sky_factor[1:]):
        ref = sky_reference(caster, uniform.radiance, p + 1e-6 * n, n, rel_tol=1e-3).value.sum() / np.pi
        assert ref < 0.9  # the tower hides a good part of the sky
        assert got == pytest.approx(ref, rel=0.02)


# ------------------------------------------------------------------ executors and resume

def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.gl
@pytest.mark.slow
def test_same_numbers_in_process_with_1_or_2_workers_and_on_an_explicit_scheduler(tmp_path, gl_backend):
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    pts, nrm = _ground(np.linspace(-30, 30, 5), np.linspace(8, 60, 4))

    def run(**kw):
        r = _study(scene, pts, nrm, 9.0, 15.0, 5400, gl_backend=gl_backend).run(**kw)
        return np.concatenate([r.sun_hours, r.shade_hours, r.H_direct, r.H_sky, r.sky_factor, r.fraction.ravel()]), r

    reference, r0 = run(workers=0)
    assert r0.stats["executor"] == "in-process" and r0.shade_hours.max() > 0
    for n in (1, 2):
        values, r = run(workers=n)
        assert r.stats["executor"] == "dask" and r.stats["workers"] == n
        assert np.array_equal(values, reference)
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], stderr=subprocess.DEVNULL)]
    try:  # (the worker and the client wait for the scheduler themselves)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"], stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
        values, r = run(scheduler=address)
        assert np.array_equal(values, reference)
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=30)


class Flaky:
    """A step function that fails on chosen steps a given number of times (counted in files,
    so copies of it on Dask workers share the count)."""

    def __init__(self, folder, fail_hours, times):
        self.folder, self.fail_hours, self.times = folder, fail_hours, times

    def __call__(self, scene, setup, when):
        if when.hour in self.fail_hours:
            done = len(list(self.folder.glob(f"fail_{when.hour}_*")))
            if done < self.times:
                (self.folder / f"fail_{when.hour}_{done}").touch()
                raise RuntimeError(f"injected failure at {when.hour}h")
        return compute_step(scene, setup, when)


@pytest.mark.gl
def test_failed_steps_are_retried_and_reported_then_named_and_resumed(tmp_path, gl_backend, capsys):
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    pts, nrm = _ground(np.linspace(-20, 20, 3), np.linspace(10, 40, 3))
    cache = tmp_path / "steps"
    clean = _study(scene, pts, nrm, 9.0, 15.0, 7200, gl_backend=gl_backend).run(workers=0)
    once = _study(scene, pts, nrm, 9.0, 15.0, 7200, gl_backend=gl_backend).run(workers=0, step_function=Flaky(tmp_path, [11], 1))
    assert [r["step"][11:16] for r in once.stats["retried"]] == ["11:00"] and not once.stats["failed"]
    assert "retrying" in capsys.readouterr().err
    assert np.array_equal(once.shade_hours, clean.shade_hours)
    study = _study(scene, pts, nrm, 9.0, 15.0, 7200, cache=cache, gl_backend=gl_backend)
    with pytest.raises(StudyFailed, match=r"1 of 5 study steps failed after 2 retries \(first: 2026-12-21T13:00"):
        study.run(workers=0, step_function=Flaky(tmp_path, [13], 3))
    assert len(list(cache.glob("*.npz"))) == 4  # the others are saved
    resumed = _study(scene, pts, nrm, 9.0, 15.0, 7200, cache=cache, gl_backend=gl_backend).run(workers=0)
    assert resumed.stats["computed"] == 1 and resumed.stats["reused"] == 4
    assert np.array_equal(resumed.H_total, clean.H_total) and np.array_equal(resumed.sky_factor, clean.sky_factor)


@pytest.mark.gl
def test_retries_run_on_dask_too(tmp_path, gl_backend):
    from distributed import Client

    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    pts, nrm = _ground([0.0, 10.0], [20.0])
    clean = _study(scene, pts, nrm, 10.0, 14.0, 7200, gl_backend=gl_backend).run(workers=0)
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as client:
        r = _study(scene, pts, nrm, 10.0, 14.0, 7200, gl_backend=gl_backend).run(client=client,
                                                                                  step_function=Flaky(tmp_path, [12], 2))
    assert len(r.stats["retried"]) == 2 and np.array_equal(r.shade_hours, clean.shade_hours)


@pytest.mark.gl
def test_a_changed_setting_is_not_taken_from_the_cache(tmp_path, gl_backend):
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    pts, nrm = _ground([0.0], [20.0])
    cache = tmp_path / "steps"
    a = _study(scene, pts, nrm, 10.0, 11.0, 3600, cache=cache, gl_backend=gl_backend)
    a.run(workers=0)
    scene.write_text(scene.read_text().replace("P = 0.8", "P = 0.7"))
    b = _study(scene, pts, nrm, 10.0, 11.0, 3600, cache=cache, gl_backend=gl_backend)
    assert b.fingerprint != a.fingerprint
    assert b.run(workers=0).stats["computed"] == 3


# ------------------------------------------------------------------------- command line

@pytest.mark.gl
def test_study_command_writes_csv_and_maps_and_resumes(tmp_path, gl_backend, capsys):
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, objects=TOWER, **TOKYO)
    out, maps = tmp_path / "study.csv", tmp_path / "maps"
    args = ["study", str(scene), "--grid", "ground:-40,-10,40,70,6,6", "--date", "2026-12-21", "--from", "09:00",
            "--to", "15:00", "--step", "2h", "-o", str(out), "--maps", str(maps), "--workers", "0",
            "--gl", gl_backend, "--quiet", "--contours", "1,2"]
    assert main(args) == 0, capsys.readouterr().err
    rows = out.read_text().strip().splitlines()
    assert rows[0].startswith("x,y,z,nx,ny,nz,sun_hours,shade_hours") and len(rows) == 37
    assert sorted(p.name for p in maps.iterdir()) == sorted(
        f"{n}.png" for n in ("sun_hours", "shade_hours", "irradiation_total", "irradiation_direct", "irradiation_sky",
                             "sky_factor"))
    assert "5 tasks computed, 0 reused" in capsys.readouterr().err
    assert main(args) == 0
    assert "0 tasks computed, 5 reused" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--step", "0s"], "--step"), (["--from", "16:00", "--to", "08:00"], "--to must be after --from"),
    (["--date", "21/12/2026"], "--date"), (["--maps", "m"], "--maps needs --grid"),
    (["--contours", "2,x"], "--contours"), (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "give one"),
])
def test_study_bad_input_is_one_line(tmp_path, capsys, extra, message):
    scene = write_scene(tmp_path, atmosphere=PHYSICAL, **TOKYO)
    points = tmp_path / "p.csv"
    points.write_text("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n")
    code = main(["study", str(scene), "--points", str(points), "-o", str(tmp_path / "o.csv"), "--quiet"] + extra)
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o.csv").exists()
