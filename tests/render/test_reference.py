"""The converged references themselves against analytic cases (within 0.2%)."""
import numpy as np
import pytest

from lumiscape.reference import RayCaster, sky_reference, sun_reference
from lumiscape.sky.skymodels import make_sky_model
from lumiscape.sky.sun import SunPosition

SUN = SunPosition(40.0, 180.0)


def walls(w, h, L):
    a = np.array([[[-w / 2, -L, 0], [-w / 2, L, 0], [-w / 2, L, h]], [[-w / 2, -L, 0], [-w / 2, L, h], [-w / 2, -L, h]]])
    b = a.copy()
    b[..., 0] = w / 2
    return np.concatenate([a, b])


@pytest.mark.parametrize("embree", [False, True])
def test_uniform_sky_canyon(embree):
    if embree:
        pytest.importorskip("embreex")
    w, h = 10.0, 10.0
    caster = RayCaster(walls(w, h, 4000.0), prefer_embree=embree)
    uniform = make_sky_model({"model": "uniform", "zenith_radiance": 1.0}, SUN)
    est = sky_reference(caster, uniform.radiance, np.array([0, 0, 1e-6]), np.array([0, 0, 1.0]), rel_tol=5e-4)
    exact = np.pi * w / np.sqrt(w * w + 4 * h * h)
    assert est.rel_error <= 5e-4
    assert est.value.sum() == pytest.approx(exact, rel=2e-3)


@pytest.mark.parametrize("x1, x2", [(-20.0, 3.0), (-40.0, -2.0)])
def test_uniform_sky_under_a_long_overhang(x1, x2):
    """A horizontal point under a long canopy at height h spanning x1..x2 (long in y): the
    canopy's view factor from the point is (x2 / sqrt(x2^2 + h^2) - x1 / sqrt(x1^2 + h^2)) / 2,
    so E = pi L (1 - F)."""
    h, L = 4.0, 4000.0
    plate = np.array([[[x1, -L, h], [x2, -L, h], [x2, L, h]], [[x1, -L, h], [x2, L, h], [x1, L, h]]])
    uniform = make_sky_model({"model": "uniform", "zenith_radiance": 1.0}, SUN)
    est = sky_reference(RayCaster(plate, prefer_embree=False), uniform.radiance, np.zeros(3), np.array([0, 0, 1.0]),
                        rel_tol=5e-4)
    F = (x2 / np.hypot(x2, h) - x1 / np.hypot(x1, h)) / 2
    assert est.value.sum() == pytest.approx(np.pi * (1 - F), rel=2e-3)


def test_overcast_open_point():
    overcast = make_sky_model({"model": "cie-overcast", "zenith_radiance": 1.0}, SUN)
    est = sky_reference(RayCaster(np.zeros((0, 3, 3))), overcast.radiance, np.zeros(3), np.array([0, 0, 1.0]), rel_tol=5e-4)
    assert est.value.sum() == pytest.approx(7 * np.pi / 9, rel=2e-3)


@pytest.mark.parametrize("d", [-0.8, -0.3, 0.0, 0.4, 0.9])
def test_sun_disc_cut_by_a_straight_edge(d):
    """A half-plane occluder whose edge passes d radii from the disc centre (d > 0: centre visible)."""
    sun = SunPosition(40.0, 180.0)
    r = sun.angular_radius
    s = sun.direction
    # plate at height 20 m south of the edge; the point sees the edge at elevation 40 deg - d r
    H = 20.0
    ang = np.radians(40.0) - d * r
    y = H / np.tan(ang)
    plate = np.array([[[-3000, -3000, H], [3000, -3000, H], [3000, 0, H]], [[-3000, -3000, H], [3000, 0, H], [-3000, 0, H]]])
    est = sun_reference(RayCaster(plate, prefer_embree=False), s, r, np.array([0.0, y, 0.0]), rel_tol=2e-4)
    assert est.rel_error <= 2e-4
    hidden = (np.arccos(d) - d * np.sqrt(1 - d * d)) / np.pi
    assert float(est.value) == pytest.approx(1 - hidden, abs=2e-3)


def test_one_cast_of_sky_visibility_gives_every_sky_its_analytic_value():
    """`SkyVisibility` casts once; a uniform and an overcast sky over the same receivers then
    give their closed forms: a canyon's floor pi w / sqrt(w^2 + 4 h^2) (uniform), an open
    horizontal point 7 pi / 9 (overcast), open receivers tilted by beta pi (1 + cos beta) / 2
    (uniform; the ground hides what lies below the horizon), and each within a few of its own
    error estimates."""
    from lumiscape.reference import SkyVisibility

    w, h = 10.0, 10.0
    caster = RayCaster(walls(w, h, 4000.0), prefer_embree=False)
    beta = np.radians([0.0, 20.0, 50.0, 90.0])
    tilted = np.column_stack([np.sin(beta), np.zeros(4), np.cos(beta)])
    points = np.array([[0, 0, 1e-6]] + [[0, 0, 1000.0]] * 4)  # above the walls: open
    normals = np.vstack([[0, 0, 1.0], tilted])
    vis = SkyVisibility(caster, points, normals, side=128, sets=3)
    uniform = make_sky_model({"model": "uniform", "zenith_radiance": 1.0}, SUN)
    overcast = make_sky_model({"model": "cie-overcast", "zenith_radiance": 1.0}, SUN)
    E, err = vis.irradiance(uniform.radiance)
    exact = np.r_[np.pi * w / np.sqrt(w * w + 4 * h * h), np.pi * (1 + np.cos(beta)) / 2]
    assert E.sum(axis=1) == pytest.approx(exact, rel=2e-3)
    assert np.all(err > 0) and np.all(np.abs(E.sum(axis=1) - exact) <= 4 * err)  # (a loose estimate: see SkyVisibility)
    E_over, _ = vis.irradiance(overcast.radiance)
    assert E_over[1].sum() == pytest.approx(7 * np.pi / 9, rel=2e-3)
    # the cast's bits, kept, give the same values without casting again
    again = SkyVisibility(RayCaster(np.zeros((0, 3, 3))), points, normals, side=128, sets=3, visible=vis.visible)
    assert np.array_equal(again.irradiance(uniform.radiance)[0], E)


def test_sky_visibility_agrees_with_the_converged_reference_behind_an_overhang():
    """Under a canopy (partly open) and a non-uniform sky, the one-cast estimate and
    `sky_reference`'s converged one agree within their errors."""
    from lumiscape.reference import SkyVisibility

    h, L = 4.0, 4000.0
    plate = np.array([[[-20.0, -L, h], [3.0, -L, h], [3.0, L, h]], [[-20.0, -L, h], [3.0, L, h], [-20.0, L, h]]])
    caster = RayCaster(plate, prefer_embree=False)
    sky = make_sky_model({"model": "cie-overcast", "zenith_radiance": 1.0}, SUN)
    normal = np.array([0.3, 0.1, 0.95])
    normal /= np.linalg.norm(normal)
    E, err = SkyVisibility(caster, np.zeros((1, 3)), normal[None], side=160).irradiance(sky.radiance)
    ref = sky_reference(caster, sky.radiance, np.zeros(3), normal, rel_tol=5e-4)
    tol = 4 * np.hypot(err[0], ref.rel_error * ref.value.sum())
    assert abs(E[0].sum() - ref.value.sum()) <= tol
    assert tol < 6e-3 * ref.value.sum()  # (the sub-grids overstate the error: see SkyVisibility)
