"""Sky models and the receiving parallelepiped against independent quadratures and formulas."""
import numpy as np
import pytest

from lumiscape.sky.atmosphere import AtmosphereParameters, SkyRadianceTable, rayleigh_scattering
from lumiscape.errors import InputError
from lumiscape.box.parallelepiped import BoxSettings, build_box, box_frame
from lumiscape.sky.skymodels import PhysicalSky, make_sky_model
from lumiscape.sky.sun import SunPosition, direction_from_angles


def hemisphere_quadrature(radiance, n=600):
    """Midpoint rule in (zenith, azimuth) of integral L cos(Z) d(omega) over the upper hemisphere."""
    dz, dp = 0.5 * np.pi / n, 2 * np.pi / (2 * n)
    zen = (np.arange(n) + 0.5) * dz
    phi = (np.arange(2 * n) + 0.5) * dp
    Z, F = np.meshgrid(zen, phi, indexing="ij")
    d = np.stack([np.sin(Z) * np.sin(F), np.sin(Z) * np.cos(F), np.cos(Z)], -1).reshape(-1, 3)
    w = (np.cos(Z) * np.sin(Z)).ravel() * dz * dp
    return (radiance(d) * w[:, None]).sum(0)


@pytest.fixture(scope="module")
def physical():
    return {alt: PhysicalSky(SunPosition(alt, 150.0), 0.0, AtmosphereParameters()) for alt in (5, 30, 60, 90)}


def test_rayleigh_coefficients():
    assert rayleigh_scattering(np.array([680e-9, 550e-9, 440e-9])) * 1e6 == pytest.approx([5.80, 13.56, 33.1], rel=5e-3)


@pytest.mark.parametrize("N1,Nc,N2", [(11, 3, 9), (7, 1, 5), (3, 1, 1), (31, 5, 15)])
@pytest.mark.parametrize("alt,az", [(90.0, 0.0), (89.999, 123.0), (30.0, 200.0), (2.0, 90.0), (-5.0, 300.0)])
def test_box_solid_angles_sum_to_4pi(N1, Nc, N2, alt, az):
    sky = make_sky_model({"model": "uniform", "zenith_radiance": 1.0}, SunPosition(alt, az))
    box = build_box(BoxSettings(N1=N1, Nc=Nc, N2=N2), SunPosition(alt, az), sky.radiance)
    assert box.solid_angle.sum() / (4 * np.pi) == pytest.approx(1.0, abs=1e-9)
    top = box.volume_index == 0
    core = box.volume_index == len(box.volumes) - 2
    assert box.solid_angle[top].sum() + box.solid_angle[core].sum() == pytest.approx(2 * np.pi / 3, rel=1e-12)


def test_frame_is_orthonormal_and_stable_at_zenith():
    for alt, az in ((90.0, 0.0), (90.0, 77.0), (45.0, 10.0)):
        u, v, w = box_frame(alt, az)
        M = np.stack([u, v, w])
        assert M @ M.T == pytest.approx(np.eye(3), abs=1e-12)
        assert np.cross(u, v) == pytest.approx(w, abs=1e-12)
        assert w == pytest.approx(direction_from_angles(alt, az), abs=1e-12)


@pytest.mark.parametrize("alt", [5, 30, 60, 90])
def test_unoccluded_box_sum_matches_quadrature(physical, alt):
    sky = physical[alt]
    table = SkyRadianceTable(sky, sky.sun_direction)
    box = build_box(BoxSettings(), SunPosition(alt, 150.0), table.radiance)
    reference = hemisphere_quadrature(sky.radiance, n=400)  # the model itself, not the table
    assert box.horizontal_sky_irradiance().sum() == pytest.approx(reference.sum(), rel=5e-3)


@pytest.mark.parametrize("alt", [5, 30, 90])
@pytest.mark.parametrize("size,rms,worst", [(129, 3e-4, 3e-3), (65, 1.2e-3, 1.2e-2), (33, 5e-3, 3.5e-2)])
def test_radiance_table_against_the_model(physical, alt, size, rms, worst):
    """The tabulated sky (the default size, 65, and the draft preset's 33) against the model
    itself at random directions above the horizon, the sun's aureole included."""
    sky = physical[alt]
    table = SkyRadianceTable(sky, sky.sun_direction, size, size)
    d = np.random.default_rng(alt).normal(size=(6000, 3))
    d[:, 2] = np.abs(d[:, 2])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[d[:, 2] > 0.005]
    true = sky.radiance(d).sum(axis=1)
    rel = (table.radiance(d).sum(axis=1) - true) / true
    assert np.sqrt(np.mean(rel ** 2)) < rms and np.abs(rel).max() < worst


def test_sky_table_setting_reaches_the_table():
    from lumiscape.box.lighting import build_illumination
    from lumiscape.render.options import QUALITY_PRESETS, options_from_config

    sun = SunPosition(35.0, 170.0)
    box, _ = options_from_config(QUALITY_PRESETS["draft"])
    assert box.sky_table == 33
    illum = build_illumination(sun, {"model": "single-scattering", "P": 0.75}, box, 35.0, 139.0, 1)
    assert illum.radiance_table.values.shape[:2] == (33, 33)
    with pytest.raises(InputError, match="render.sky_table = 3"):
        options_from_config({"sky_table": 3})


def test_uniform_and_overcast_horizontal():
    sun = SunPosition(40.0, 180.0)
    uniform = make_sky_model({"model": "uniform", "zenith_radiance": 2.0}, sun)
    box = build_box(BoxSettings(), sun, uniform.radiance)
    assert box.horizontal_sky_irradiance().sum() == pytest.approx(2.0 * np.pi, rel=1e-9)  # exact moments
    overcast = make_sky_model({"model": "cie-overcast", "zenith_radiance": 1.0}, sun)
    assert hemisphere_quadrature(overcast.radiance).sum() == pytest.approx(7 * np.pi / 9, rel=1e-4)
    box = build_box(BoxSettings(), sun, overcast.radiance)
    assert box.horizontal_sky_irradiance().sum() == pytest.approx(7 * np.pi / 9, rel=2e-3)
    scaled = make_sky_model({"model": "cie-overcast", "horizontal_irradiance": 100.0}, sun)
    assert hemisphere_quadrature(scaled.radiance).sum() == pytest.approx(100.0, rel=1e-3)


# ISO 15469 Table 1, typed in again here so the test does not read the code's table.
CIE = {1: (4.0, -0.70, 0, -1.0, 0.00), 2: (4.0, -0.70, 2, -1.5, 0.15), 3: (1.1, -0.80, 0, -1.0, 0.00),
       4: (1.1, -0.80, 2, -1.5, 0.15), 5: (0.0, -1.00, 0, -1.0, 0.00), 6: (0.0, -1.00, 2, -1.5, 0.15),
       7: (0.0, -1.00, 5, -2.5, 0.30), 8: (0.0, -1.00, 10, -3.0, 0.45), 9: (-1.0, -0.55, 2, -1.5, 0.15),
       10: (-1.0, -0.55, 5, -2.5, 0.30), 11: (-1.0, -0.55, 10, -3.0, 0.45), 12: (-1.0, -0.32, 10, -3.0, 0.45),
       13: (-1.0, -0.32, 16, -3.0, 0.30), 14: (-1.0, -0.15, 16, -3.0, 0.30), 15: (-1.0, -0.15, 24, -2.8, 0.15)}


@pytest.mark.parametrize("sky_type", sorted(CIE))
def test_cie_general_against_formula(sky_type):
    a, b, c, d, e = CIE[sky_type]
    sun = SunPosition(35.0, 120.0)
    model = make_sky_model({"model": "cie-general", "type": sky_type, "zenith_radiance": 1.0}, sun)
    zs = np.radians(55.0)
    for alt, az in ((90.0, 0.0), (20.0, 120.0), (60.0, 300.0), (5.0, 200.0)):
        Z = np.radians(90.0 - alt)
        dvec = direction_from_angles(alt, az)
        chi = np.arccos(np.clip(dvec @ sun.direction, -1, 1))
        phi = lambda z: 1 + a * np.exp(b / np.cos(z))  # noqa: E731
        f = lambda x: 1 + c * (np.exp(d * x) - np.exp(d * np.pi / 2)) + e * np.cos(x) ** 2  # noqa: E731
        expected = phi(Z) * f(chi) / (phi(0.0) * f(zs))
        got = model.broadband_radiance(dvec[None])[0]
        assert got == pytest.approx(expected, rel=1e-9)
    assert model.broadband_radiance(np.array([[0, 0, 1.0]]))[0] == pytest.approx(1.0, rel=1e-12)


def test_physical_sky_shape(physical):
    sky = physical[30]
    sun = SunPosition(30, 150.0)
    # symmetric about the sun's vertical plane
    for alt, daz in ((10, 40), (45, 90), (70, 170)):
        left = sky.radiance(direction_from_angles(alt, 150 - daz)[None])
        right = sky.radiance(direction_from_angles(alt, 150 + daz)[None])
        assert left == pytest.approx(right, rel=1e-9)
    # brighter toward the sun
    near = sky.radiance(direction_from_angles(30, 160)[None]).sum()
    far = sky.radiance(direction_from_angles(30, 330)[None]).sum()
    assert near > 2 * far
    # bluer at the zenith than near the horizon at high sun
    high = physical[60]
    z = high.radiance(np.array([[0, 0, 1.0]]))[0]
    h = high.radiance(direction_from_angles(3, 330)[None])[0]
    assert z[2] / z[0] > h[2] / h[0]
    assert sky.direct_normal()[0] > sky.direct_normal()[2]  # red passes better than blue
    assert sun.above_horizon


def test_table_matches_model(physical):
    sky = physical[60]
    table = SkyRadianceTable(sky, sky.sun_direction)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.02
    ref, got = sky.radiance(d), table.radiance(d)
    assert np.abs(got - ref).max() < 0.01 * ref.max()


@pytest.mark.parametrize("kw", [dict(N1=10), dict(Nc=11), dict(Nc=13), dict(N2=4), dict(N3=0), dict(N1=11.5),
                                dict(side_rule="magic"), dict(half_width=0.0)])
def test_box_settings_validation(kw):
    with pytest.raises(InputError):
        BoxSettings(**kw)


@pytest.mark.parametrize("cfg", [{"model": "rainbow"}, {"model": "uniform"},
                                 {"model": "cie-general", "type": 16, "zenith_radiance": 1},
                                 {"model": "uniform", "zenith_radiance": 1, "horizontal_irradiance": 3}])
def test_sky_model_validation(cfg):
    with pytest.raises(InputError):
        make_sky_model(cfg, SunPosition(30, 180))


def test_layer3_disc():
    sun = SunPosition(50.0, 100.0, 1.0)
    sky = make_sky_model({"model": "uniform", "zenith_radiance": 1.0}, sun)
    box = build_box(BoxSettings(N3=9), sun, sky.radiance)
    assert 60 <= len(box.sun_cell_i) <= 70
    assert box.sun_weight.sum(0) == pytest.approx(np.ones(3))
    ld = build_box(BoxSettings(N3=9, limb_darkening=True), sun, sky.radiance)
    assert ld.sun_weight.sum(0) == pytest.approx(np.ones(3))
    centre = np.argmin(np.hypot(ld.sun_cell_i - 4, ld.sun_cell_j - 4))
    assert ld.sun_weight[centre, 2] > ld.sun_weight[:, 2].min()  # limb darker than centre


def test_pure_rayleigh_sky_is_finite_and_in_earth_shadow_dark():
    for alt in (40.0, -3.0, -40.0):
        sky = PhysicalSky(SunPosition(alt, 150.0), 0.0, AtmosphereParameters(aerosol_scattering=0.0))
        rad = sky.radiance(np.array([[0, 0, 1.0], [1.0, 0, 0.05]]))
        assert np.all(np.isfinite(rad)) and np.all(np.isfinite(sky.direct_normal()))
        if alt <= -40:
            assert rad.max() == 0.0 and sky.direct_normal().max() == 0.0


def test_open_sky_irradiance_of_a_uniform_sky():
    """Eq. 1 with nothing occluded (`open_sky_irradiance`, the denominators of the adaptive
    points): a uniform sky of radiance L gives pi L on a horizontal surface and pi L / 2 on a
    vertical one (half the dome, the ground below the horizon excluded), and the same numbers as
    eq. 1 with every H_i = 1."""
    from lumiscape.box.illuminance import open_sky_irradiance, sky_irradiance
    from lumiscape.render.shading import open_sky_specular, sky_specular

    sun = SunPosition(40.0, 180.0)
    box = build_box(BoxSettings(), sun, make_sky_model({"model": "uniform", "zenith_radiance": 2.0}, sun).radiance)
    normals = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.6, 0.0, 0.8]])
    got = open_sky_irradiance(box, normals).sum(axis=1)
    assert got[0] == pytest.approx(2.0 * np.pi, rel=1e-9)
    assert got[1:3] == pytest.approx([np.pi, np.pi], rel=0.01)  # (elements cut by the plane: 0.5% low)
    rng = np.random.default_rng(5)
    many = rng.normal(size=(500, 3))
    many /= np.linalg.norm(many, axis=1, keepdims=True)
    many[:200] = normals[rng.integers(0, 4, 200)]  # shared normals take the grouped path
    ones = np.ones((len(many), len(box.C)))
    assert np.allclose(open_sky_irradiance(box, many), sky_irradiance(box, ones, many), rtol=1e-12, atol=1e-12)
    mirror = rng.normal(size=(500, 3))
    mirror /= np.linalg.norm(mirror, axis=1, keepdims=True)
    shininess = rng.choice([10.0, 80.0, 400.0], 500)
    assert np.allclose(open_sky_specular(box, many, mirror, shininess), sky_specular(box, ones, many, mirror, shininess),
                       rtol=1e-10, atol=1e-12)
