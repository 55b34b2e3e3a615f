"""Seasonal correction (paper §5, eqs. 3-8) against hand-computed values."""
import numpy as np
import pytest

from lumiscape.errors import InputError
from lumiscape.box.lighting import build_illumination
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.sky.seasonal import (bouguer_direct_normal, climatology_transmittance, nagata_sky_horizontal,
                                resolve_transmittance, transmittance_from_linke)
from lumiscape.sky.sun import SunPosition, solar_position

TOKYO = (35.68, 139.77)


def test_bouguer_and_nagata_published_check():
    assert bouguer_direct_normal(1367.0, 0.80, 30.0) == pytest.approx(875.0, abs=0.5)
    # 0.5 (0.5 + 0.16 * 0.5)(0.66 - 0.16)(1367 - 874.9) = 71.3
    assert nagata_sky_horizontal(1367.0, 0.80, 30.0) == pytest.approx(71.0, abs=0.5)


def test_linke_climatology_tokyo():
    values = [climatology_transmittance(*TOKYO, m) for m in (1, 4, 7)]
    assert values == pytest.approx([0.80, 0.73, 0.63], abs=0.015)
    assert transmittance_from_linke(0.0) == 1.0


def test_transmittance_sources():
    assert resolve_transmittance({"P": 0.7}, *TOKYO, 3) == (0.7, "given")
    months = [0.1 * (i % 9 + 1) for i in range(12)]
    assert resolve_transmittance({"monthly_P": months}, *TOKYO, 3) == (pytest.approx(months[2]), "monthly")
    assert resolve_transmittance({}, *TOKYO, 1)[1] == "climatology"
    for bad in ({"P": 0.0}, {"P": 1.2}, {"P": -0.1}, {"monthly_P": [0.5] * 11}, {"P": 0.5, "monthly_P": [0.5] * 12}):
        with pytest.raises(InputError):
            resolve_transmittance(bad, *TOKYO, 1)


def _corrected_ratio(time, P):
    sun = solar_position(*TOKYO, time)
    illum = build_illumination(sun, {"P": P}, BoxSettings(), *TOKYO, 1)
    direct_h = illum.direct_normal.sum() * np.sin(np.radians(sun.altitude_deg))
    return direct_h / illum.box.horizontal_sky_irradiance().sum(), sun


def _formula_ratio(altitude, P):
    s = np.sin(np.radians(altitude))
    i_ds = P ** (1 / s)  # per unit I0
    i_sky = s * (0.5 + (0.4 - 0.3 * P) * s) * (0.66 - 0.32 * s) * (1 - i_ds)
    return i_ds * s / i_sky


def test_paper_january_july_ratios():
    jan, sun_j = _corrected_ratio("2026-01-21T12:00:00+09:00", 0.80)
    jul, sun_l = _corrected_ratio("2026-07-21T07:41:00+09:00", 0.62)
    assert abs(sun_j.altitude_deg - sun_l.altitude_deg) < 0.2
    assert jan == pytest.approx(7.3, abs=0.05) and jul == pytest.approx(2.5, abs=0.05)  # 'about', as the issue says
    assert jan == pytest.approx(_formula_ratio(sun_j.altitude_deg, 0.80), rel=0.01)
    assert jul == pytest.approx(_formula_ratio(sun_l.altitude_deg, 0.62), rel=0.01)


def test_equal_altitude_equal_horizontal_E():
    values = []
    for az in (95.0, 180.0, 262.5):
        illum = build_illumination(SunPosition(40.0, az, 1.0), {"P": 0.7}, BoxSettings(), *TOKYO, 4)
        values.append(illum.horizontal_global())
    assert max(values) / min(values) - 1 < 1e-6


def test_transmittance_limits():
    vacuum = build_illumination(SunPosition(40.0, 180.0), {"P": 1.0}, BoxSettings(), *TOKYO, 4)
    assert vacuum.box.horizontal_sky_irradiance().sum() == 0.0  # Nagata: no sky without an atmosphere
    assert vacuum.direct_normal.sum() == pytest.approx(1361.0, rel=1e-9)
    murky = build_illumination(SunPosition(40.0, 180.0), {"P": 1e-6}, BoxSettings(), *TOKYO, 4)
    assert np.all(np.isfinite(murky.direct_normal)) and murky.direct_normal.sum() < 1e-6
    assert murky.box.horizontal_sky_irradiance().sum() > 0


def test_low_sun_guard_is_finite_and_continuous():
    values = []
    for alt in (0.05, 1.0, 2.99, 3.01, 5.0):
        illum = build_illumination(SunPosition(alt, 180.0), {"P": 0.75}, BoxSettings(), *TOKYO, 1)
        assert np.all(np.isfinite(illum.direct_normal)) and illum.correction.s_sun is not None
        assert illum.correction.guarded == (alt < 3.0)
        values.append(illum.horizontal_global())
    assert all(np.isfinite(values)) and values == sorted(values)
    assert values[3] / values[2] == pytest.approx(1.0, abs=0.02)


def test_sun_below_horizon_has_no_factors():
    illum = build_illumination(SunPosition(-2.0, 270.0), {"P": 0.75}, BoxSettings(), *TOKYO, 1)
    assert illum.correction.s_sun is None and illum.direct_normal.sum() == 0.0
    assert illum.box.horizontal_sky_irradiance().sum() > 0  # twilight sky, uncorrected
    night = build_illumination(SunPosition(-20.0, 270.0), {"P": 0.75}, BoxSettings(), *TOKYO, 1)
    assert night.box.horizontal_sky_irradiance().sum() == 0.0
