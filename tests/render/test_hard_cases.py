"""Hard cases stay numerically stable (issue: hard cases), for both methods where both apply."""
from pathlib import Path

import numpy as np
import pytest

from lumiscape.scene.camera import Camera
from lumiscape.culling.candidates import CandidateSelector
from lumiscape.box.lighting import build_illumination
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.render.options import RenderOptions
from lumiscape.render.pipeline import moment_illumination, render
from lumiscape.render.points import light_points
from lumiscape.render.timings import Timings
from lumiscape.scene.loader import build_scene
from lumiscape.sky.sun import SunPosition, solar_position

pytestmark = pytest.mark.gl
UNIFORM = {"model": "uniform", "zenith_radiance": 1.0, "direct_normal_Wm2": 800.0}
SITE = {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"}


def scene_of(objects, atmosphere=UNIFORM, site=SITE):
    return build_scene({"site": site, "atmosphere": atmosphere, "object": objects}, Path("/tmp/hard.toml"))


def mesh(vertices, triangles):
    return {"vertices": np.asarray(vertices, float).tolist(), "triangles": np.asarray(triangles).tolist()}


def cube(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])])
    f = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3],
         [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]]
    return mesh(v, f)


def both_methods(gl, scene, illum, points, normals, **opts):
    out = {}
    for method in ("conventional", "proposed"):
        options = RenderOptions(method=method, **opts)
        cand = CandidateSelector(scene, illum.box, options, points, normals) if method == "proposed" else None
        out[method] = light_points(gl, scene, illum, np.asarray(points, float), np.asarray(normals, float),
                                   options, Timings(), candidates=cand)
    return out


def finite(lit):
    return all(np.all(np.isfinite(a)) for a in (lit.E_sky, lit.E_sun, lit.sun_fraction)) and lit.E_sky.min() >= 0


def test_sun_at_the_zenith(gl):
    # the subsolar point at the June solstice: 23.44 N; local apparent noon at longitude 0
    sun = solar_position(23.44, 0.0, "2026-06-21T12:02:00+00:00")
    assert sun.altitude_deg > 89.5
    illum = build_illumination(sun, {"P": 0.75}, BoxSettings(), 23.44, 0.0, 6)
    scene = scene_of([cube([5, 5, 0], [8, 8, 10])])
    res = both_methods(gl, scene, illum, [[0, 0, 0], [6.5, 6.5, 10]], [[0, 0, 1], [0, 0, 1]])
    for lit in res.values():
        assert finite(lit) and lit.sun_fraction[0] == pytest.approx(1.0)
    exact = SunPosition(90.0, 0.0)
    illum = build_illumination(exact, {"P": 0.75}, BoxSettings(), 0.0, 0.0, 3)
    assert illum.box.solid_angle.sum() == pytest.approx(4 * np.pi)
    assert np.all(np.isfinite(illum.box.C))


@pytest.mark.parametrize("alt", [0.0, -0.5, -3.0, -30.0])
def test_sun_at_and_below_the_horizon(gl, alt):
    illum = build_illumination(SunPosition(alt, 250.0), {"P": 0.75}, BoxSettings(), 35.0, 135.0, 6)
    scene = scene_of([cube([5, 5, 0], [8, 8, 10])], {"P": 0.75})
    res = both_methods(gl, scene, illum, [[0, 0, 0]], [[0, 0, 1]])
    for lit in res.values():
        assert finite(lit)
        assert lit.E_sun.sum() == 0.0 and lit.sun_fraction.sum() == 0.0  # no sun terms
    if alt > -6:
        assert res["proposed"].E_sky.sum() > 0  # twilight sky
    if alt <= -30:
        assert res["proposed"].E_sky.sum() == 0.0


def test_polar_night_and_day():
    night = [solar_position(80.0, 15.0, f"2026-12-21T{h:02d}:00:00+01:00").altitude_deg for h in range(24)]
    day = [solar_position(80.0, 15.0, f"2026-06-21T{h:02d}:00:00+02:00").altitude_deg for h in range(24)]
    assert max(night) < 0 and min(day) > 0


def test_closed_crack_is_exactly_dark(gl):
    scene = scene_of([cube([-1, -1, 0], [1, 1, 2])])
    illum = build_illumination(SunPosition(50.0, 180.0), UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    pts = np.array([[0, 0, 0.0], [0.999, 0.999, 0.0], [0, 0, 1.0], [-0.5, 0.3, 1.999]])
    n = np.array([[0, 0, 1.0], [0, 0, 1.0], [1, 0, 0.0], [0, 0, -1.0]])
    for lit in both_methods(gl, scene, illum, pts, n).values():
        assert np.all(lit.E_sky == 0.0) and np.all(lit.E_sun == 0.0)


@pytest.mark.parametrize("supersample", [1, 2, 4])
def test_tilted_receivers_open_exactly_and_enclosed_exactly_dark(gl, supersample):
    # Tilted planes cut elements, some with their centre behind the plane: such an element
    # gives its front part's light and takes the H of its nearest drawn neighbour. Open, a
    # receiver gets exactly the open sky of its normal; inside a closed cube, exactly nothing.
    from lumiscape.box.illuminance import open_sky_irradiance

    scene = scene_of([cube([-1, -1, 0], [1, 1, 2])])
    illum = build_illumination(SunPosition(50.0, 180.0), UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    tilts = np.array([[0.6, 0.0, 0.8], [0.3, -0.5, 0.81], [-0.05, 0.99, 0.1], [0.7, 0.7, -0.1], [0.0, -1.0, 0.0]])
    tilts /= np.linalg.norm(tilts, axis=1, keepdims=True)
    far = np.tile([500.0, 500.0, 0.5], (len(tilts), 1))
    inside = np.tile([0.1, -0.2, 1.0], (len(tilts), 1))
    for lit in both_methods(gl, scene, illum, np.r_[far, inside], np.r_[tilts, tilts], supersample=supersample).values():
        assert np.allclose(lit.E_sky[:len(tilts)], open_sky_irradiance(illum.box, tilts), rtol=1e-9, atol=0)
        assert np.all(lit.E_sky[len(tilts):] == 0.0)


def test_edges_corners_t_junctions_and_coplanar_occluders(gl):
    # a ground made of two quads with a T-junction, and a coplanar plate lying on it
    ground = mesh([[-10, -10, 0], [10, -10, 0], [10, 0, 0], [-10, 0, 0], [0, 0, 0], [10, 10, 0], [-10, 10, 0]],
                  [[0, 1, 2], [0, 2, 3], [3, 4, 6], [4, 5, 6], [4, 2, 5]])
    plate = mesh([[1, 1, 0], [3, 1, 0], [3, 3, 0], [1, 3, 0]], [[0, 1, 2], [0, 2, 3]])
    scene = scene_of([ground, plate])
    illum = build_illumination(SunPosition(40.0, 180.0), UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    pts = [[0, 0, 0], [-10, -10, 0], [10, 0, 0], [2, 2, 0], [1, 1, 0]]  # T-junction, corner, edge, on/at the plate
    n = [[0, 0, 1]] * len(pts)
    open_sky = build_illumination(SunPosition(40.0, 180.0), UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    for lit in both_methods(gl, scene, illum, pts, n).values():
        assert lit.E_sky.sum(1) == pytest.approx(np.full(len(pts), open_sky.box.horizontal_sky_irradiance().sum()), rel=1e-12)
        assert lit.sun_fraction == pytest.approx(np.ones(len(pts)), abs=1e-12)


def test_normal_perpendicular_to_the_sun_and_flipped_windings(gl):
    sun = SunPosition(30.0, 90.0)  # due east
    illum = build_illumination(sun, UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    wall_north = np.cross(sun.direction, [0, 0, 1.0])
    wall_north /= np.linalg.norm(wall_north)
    tri = mesh([[0, 0, 0], [0, 0, 3], [0, 3, 0]], [[0, 2, 1]])  # flipped winding
    scene = scene_of([tri, mesh([[5, 5, 5], [6, 5, 5], [5, 6, 5]], [[0, 1, 2]])])
    for lit in both_methods(gl, scene, illum, [[0.5, 0.5, 0.5]], [wall_north]).values():
        assert finite(lit) and lit.E_sun.sum() == 0.0
    cam = Camera.from_config({"position": [-5, 1, 1], "look_at": [0, 1, 1], "width": 8, "height": 8, "fov_deg": 20})
    res = render(gl, scene, cam, BoxSettings(), RenderOptions(), illumination=illum)
    assert np.all(np.isfinite(res.radiance)) and res.E_sky.max() > 0  # the back of a flipped triangle is lit


def _canyon(scale, offset):
    w = h = 10.0 * scale
    L = 400.0 * h
    walls = [mesh([[-w / 2, -L, 0], [-w / 2, L, 0], [-w / 2, L, h], [-w / 2, -L, h]], [[0, 1, 2], [0, 2, 3]]),
             mesh([[w / 2, -L, 0], [w / 2, L, 0], [w / 2, L, h], [w / 2, -L, h]], [[0, 1, 2], [0, 2, 3]])]
    for m in walls:
        m["vertices"] = (np.array(m["vertices"]) + offset).tolist()
    return scene_of(walls), np.array([[0.0, 0.0, 0.0]]) + offset


# Powers of two: scaling then changes no float32 mantissa, so the numbers must agree exactly
# up to float64 rounding (walls 1.2 mm high, and 20 km high in a scene 16,000 km long).
@pytest.mark.parametrize("scale,offset", [(1.0, [1e6, -2e6, 30.0]), (2.0 ** -13, [0, 0, 0]), (2.0 ** 11, [0, 0, 0])])
def test_far_from_origin_and_scale_invariance(gl, scale, offset):
    illum = build_illumination(SunPosition(55.0, 200.0), UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    ref_scene, ref_p = _canyon(1.0, np.zeros(3))
    scene, p = _canyon(scale, np.asarray(offset, float))
    n = np.array([[0, 0, 1.0]])
    ref = both_methods(gl, ref_scene, illum, ref_p, n)
    got = both_methods(gl, scene, illum, p, n)
    for m in ref:
        assert got[m].E_sky.sum() == pytest.approx(ref[m].E_sky.sum(), rel=1e-6)
        assert got[m].sun_fraction == pytest.approx(ref[m].sun_fraction, abs=1e-6)


def test_degenerate_thin_tiny_huge_and_near_plane(gl):
    objects = [
        mesh([[0, 0, 1], [1, 1, 1], [2, 2, 1]], [[0, 1, 2]]),            # zero area (collinear)
        mesh([[0, 0, 2], [0, 0, 2], [1, 0, 2]], [[0, 1, 2]]),            # repeated vertex
        mesh([[-1e5, -1e5, 50], [1e5, -1e5, 50], [0, 1e5, 50]], [[0, 1, 2]]),  # huge triangle overhead
        mesh([[3, 0, 0], [3, 0.001, 0], [3, 0, 40]], [[0, 1, 2]]),       # thin sliver
        mesh([[0.0, 0.0, 0.0005], [0.001, 0, 0.0005], [0, 0.001, 0.0005]], [[0, 1, 2]]),  # tiny, crossing the near plane
        cube([4, 4, 0], [5, 5, 1]), cube([4, 4, 0], [5, 5, 1]),          # duplicate faces
    ]
    scene = scene_of(objects)
    assert scene.removed_degenerate == 2
    illum = build_illumination(SunPosition(60.0, 120.0), UNIFORM, BoxSettings(), 35.0, 135.0, 6)
    res = both_methods(gl, scene, illum, [[0, 0, 0], [10, 10, 0]], [[0, 0, 1], [0, 0, 1]])
    for lit in res.values():
        assert finite(lit)
        assert lit.E_sky.sum() < 1e-9 and lit.sun_fraction.max() == 0.0  # the huge triangle hides the sky


def test_only_ground_and_camera_inside_an_object(gl):
    ground = {"primitive": "plane", "size": [100, 100]}
    scene = scene_of([ground])
    cam = Camera.from_config({"position": [0, -30, 10], "look_at": [0, 0, 0], "width": 16, "height": 12})
    illum = moment_illumination(scene, BoxSettings())
    res = render(gl, scene, cam, BoxSettings(), RenderOptions(), illumination=illum)
    assert np.all(np.isfinite(res.radiance))
    lit = res.E_sky[res.E_sky > 0]
    assert lit == pytest.approx(np.full(lit.shape, np.pi), rel=1e-12)
    inside = scene_of([ground, cube([-5, -5, 0], [5, 5, 5])])
    cam = Camera.from_config({"position": [0, 0, 2], "look_at": [1, 1, 2], "width": 16, "height": 12})
    res = render(gl, inside, cam, BoxSettings(), RenderOptions(), illumination=moment_illumination(inside, BoxSettings()))
    assert np.all(np.isfinite(res.radiance)) and res.E_sky.max() == 0.0 and res.E_sun.max() == 0.0


@pytest.mark.parametrize("grid", [dict(N1=3, Nc=1, N2=1, N3=1), dict(N1=31, Nc=5, N2=21, N3=21), dict(N1=11, N2=1, N3=1)])
def test_element_grid_extremes(gl, grid):
    illum = build_illumination(SunPosition(45.0, 180.0), UNIFORM, BoxSettings(**grid), 35.0, 135.0, 6)
    scene = scene_of([cube([3, -1, 0], [5, 1, 4])])
    res = both_methods(gl, scene, illum, [[0, 0, 0], [4, 0, 10]], [[0, 0, 1], [0, 0, 1]])
    for lit in res.values():
        assert finite(lit)
        assert lit.E_sky[1].sum() == pytest.approx(np.pi, rel=1e-9)
        assert 0 < lit.E_sky[0].sum() < np.pi


def _small_render(backend):
    from lumiscape.gpu import create_context

    gl = create_context(backend)
    cfg = {"site": {"latitude": 35.68, "longitude": 139.77, "time": "2026-01-21T12:00:00+09:00"},
           "atmosphere": {"P": 0.8}, "generate": {"polygons": 1500, "seed": 9}}
    scene = build_scene(cfg, Path("/tmp/small.toml"))
    cam = Camera.from_config({"position": [-60, -70, 30], "look_at": [0, 0, 0], "width": 20, "height": 15})
    res = render(gl, scene, cam, BoxSettings(), RenderOptions())
    return np.stack([res.radiance[..., 0], res.E_sky, res.E_sun, res.sun_fraction])


def test_bit_identical_runs_and_backends(gl_backend, on_other_backend):
    a, b = _small_render(gl_backend), _small_render(gl_backend)
    assert np.array_equal(a, b)
    assert np.array_equal(a, on_other_backend(_small_render))
