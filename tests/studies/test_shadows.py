"""Shadow studies as pictures (issue: annual studies, item 6): the frames of a time window,
their animation, and the shadow-range plan against an independent ray cast."""
import numpy as np

from helpers import ray_hits, write_scene
from lumiscape.cli import main
from lumiscape.render.options import options_from_config
from lumiscape.scene.loader import load_scene
from lumiscape.sky.sun import solar_positions
from lumiscape.studies.maps import parse_grid
from lumiscape.studies.shadows import plan_points, shadow_fractions
from lumiscape.studies.study import StudyWindow

TOWER = '[[object]]\nprimitive = "box"\nsize = [10, 10, 30]\ntranslate = [0, 0, 15]\n'
CAMERA = ('[camera]\nposition = [-60.0, -70.0, 40.0]\nlook_at = [0.0, 0.0, 5.0]\nup = [0.0, 0.0, 1.0]\n'
          'fov_deg = 50.0\nwidth = 64\nheight = 48\n')
SITE = dict(lat=36.1, lon=-79.95, time="2026-12-21T12:00:00-05:00")


def test_shadow_plan_is_the_ray_cast_shadow_of_each_hour(tmp_path, gl):
    import datetime as dt

    scene = load_scene(write_scene(tmp_path, objects=TOWER, **SITE))
    box, options = options_from_config(scene.section("render"))
    grid = parse_grid("ground:-61,-61,61,61,61,61")  # cell centres at even metres: none on the walls (x, y = 5)
    window = StudyWindow.build(dt.date(2026, 12, 21), 9.0, 15.0, 3 * 3600.0, scene.time.tzinfo)
    points, normals = plan_points(scene, grid)
    roof = (np.abs(points[:, 0]) < 5) & (np.abs(points[:, 1]) < 5)
    assert np.allclose(points[roof, 2], 30.05) and np.allclose(points[~roof, 2], 0.05)  # on the surfaces seen from above
    fractions = shadow_fractions(gl, scene, box, options, window.times, points, normals)
    for k, sun in enumerate(solar_positions(scene.latitude, scene.longitude, window.times)):
        lit = ~ray_hits(points, np.tile(sun.direction, (len(points), 1)), scene.vertices, scene.triangles)
        outside = (np.abs(points[:, 0]) > 5.5) | (np.abs(points[:, 1]) > 5.5)  # not under the tower
        agree = ((fractions[k] >= 0.5) == lit)[outside]
        assert agree.mean() > 0.99, (window.times[k], agree.mean())
        assert 0.02 < (~lit[outside]).mean() < 0.5  # each hour's shadow is on the plan


def test_render_over_a_time_window_writes_frames_an_animation_and_a_plan(tmp_path, gl_backend, capsys):
    import imageio.v3 as iio
    import OpenImageIO as oiio

    scene = tmp_path / "scene.toml"
    sunny = 'model = "uniform"\nzenith_radiance = 1.0\ndirect_normal_Wm2 = 500.0'  # a constant sky, a sun that moves
    scene.write_text(write_scene(tmp_path, objects=TOWER, atmosphere=sunny, **SITE).read_text() + CAMERA)
    out, gif, plan = tmp_path / "f.png", tmp_path / "a.gif", tmp_path / "plan.png"
    assert main(["render", str(scene), "-o", str(out), "--date", "2026-12-21", "--from", "10:00", "--to", "14:00",
                 "--step", "2h", "--animation", str(gif), "--shadow-plan", str(plan), "--plan-grid",
                 "ground:-60,-60,60,60,40,40", "--gl", gl_backend, "--quiet"]) == 0
    frames = sorted(tmp_path.glob("f_*.png"))
    assert [f.name for f in frames] == ["f_0000.png", "f_0001.png", "f_0002.png"]
    animation = iio.imread(gif, index=None)
    assert animation.shape == (3, 48, 64, 3)
    first = oiio.ImageBuf(str(frames[0]))
    assert first.spec().getattribute("DateTime") == "2026:12:21 10:00:00"
    assert oiio.ImageBuf(str(plan)).spec().width > 400
    # the frames share one exposure: the sky is uniform and constant here, so its pixels are
    # equal in every frame, though the sun's height (and each frame's own white level) changes
    pixels = [oiio.ImageBuf(str(f)).get_pixels(oiio.UINT8) for f in frames]
    assert np.array_equal(pixels[0][0, 0], pixels[1][0, 0]) and pixels[0][0, 0].max() > 0
    assert not np.array_equal(pixels[0], pixels[1])  # the shadow moved


def test_window_flags_need_a_date(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(write_scene(tmp_path, objects=TOWER, **SITE).read_text() + CAMERA)
    assert main(["render", str(scene), "-o", str(tmp_path / "x.png"), "--animation", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert "--animation: only with --date" in err and err.count("\n") == 1
    assert main(["render", str(scene), "-o", str(tmp_path / "x.png"), "--date", "2026-12-21",
                 "--animation", str(tmp_path / "a.avi")]) == 2
    assert "a.avi" in capsys.readouterr().err
    assert not list(tmp_path.glob("x*.png"))
