"""Weather files and the Perez all-weather sky (issue: annual studies): the readers against
the files' own rows, the sky against independent quadrature and published behaviour."""
import numpy as np
import pytest

from lumiscape.errors import InputError
from lumiscape.sky import perez
from lumiscape.sky.weather import pvlib_data_file, read_weather, sun_positions

GREENSBORO = pvlib_data_file("723170TYA.CSV")


def test_tmy3_file_gives_its_site_hours_and_a_consistent_sun():
    w = read_weather(GREENSBORO)
    assert len(w) == 8760 and w.format == "tmy3"
    assert (w.latitude, w.longitude, w.elevation, w.utc_offset_h) == (36.1, -79.95, 273.0, -5.0)
    # hour-ending stamps: the first row (01:00) is the hour 00:00-01:00, its sun at 00:30 local
    assert str(w.times[0]) == "2026-01-01T05:30:00" and str(w.times[-1]) == "2027-01-01T04:30:00"
    assert (w.month[-1], w.day[-1], w.hour_end[0], w.hour_end[-1]) == (12, 31, 1, 24)
    # the file's GHI is its DHI plus DNI on the horizontal at the hours' middles (0.03% a year)
    alt, _, _ = sun_positions(w)
    rebuilt = w.dhi + w.dni * np.clip(np.sin(np.radians(alt)), 0, None)
    assert rebuilt.sum() == pytest.approx(w.ghi.sum(), rel=1e-3)
    assert 4300 < (alt > 0).sum() < 4500


EPW_HEADER = [
    "LOCATION,Greensboro,NC,USA,TMY3,723170,36.10,-79.95,-5.0,273.0",
    "DESIGN CONDITIONS,0", "TYPICAL/EXTREME PERIODS,0", "GROUND TEMPERATURES,0",
    "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0", "COMMENTS 1,written by the test from the TMY3 file",
    "COMMENTS 2,", "DATA PERIODS,1,1,Data,Sunday, 1/ 1,12/31",
]


def _write_epw(path, w, ghi=None):
    """An EPW of the TMY3 file's hours, written field by field (EnergyPlus's 35 columns)."""
    ghi = w.ghi if ghi is None else ghi
    rows = []
    for k in range(len(w)):
        fields = [1990, int(w.month[k]), int(w.day[k]), int(w.hour_end[k]), 60, "?", 20.0, 10.0, 50, 101325,
                  0, 0, 300, ghi[k], w.dni[k], w.dhi[k], 0, 0, 0, 0, 180, 2.0, 5, 5, 20, 9999, 9, 999999999, 10,
                  0.1, 0, 88, 0.2, 0, 0]
        rows.append(",".join(str(f) for f in fields))
    path.write_text("\n".join(EPW_HEADER + rows) + "\n")


def test_epw_file_reads_as_the_same_hours(tmp_path):
    tmy = read_weather(GREENSBORO)
    path = tmp_path / "greensboro.epw"
    _write_epw(path, tmy)
    epw = read_weather(path)
    assert epw.format == "epw" and epw.name == "Greensboro"
    assert (epw.latitude, epw.longitude, epw.elevation, epw.utc_offset_h) == (36.1, -79.95, 273.0, -5.0)
    assert np.array_equal(epw.times, tmy.times)
    for key in ("ghi", "dni", "dhi"):
        assert np.allclose(getattr(epw, key), getattr(tmy, key))


def test_bad_weather_files_are_one_line_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_weather(tmp_path / "none.epw")
    junk = tmp_path / "junk.csv"
    junk.write_text("hello, world\n1,2\n")
    with pytest.raises(InputError, match="neither EPW"):
        read_weather(junk)
    tmy = read_weather(GREENSBORO)
    ghi = tmy.ghi.copy()
    ghi[4000] = 9999  # EPW's missing marker
    bad = tmp_path / "missing.epw"
    _write_epw(bad, tmy, ghi)
    with pytest.raises(InputError, match=r"GHI = 9999 W/m\^2 at row 4001"):
        read_weather(bad)
    cut = tmp_path / "cut.epw"
    cut.write_text("\n".join(EPW_HEADER + ["1990,1,1,1,60,?,20"]) + "\n")
    with pytest.raises(InputError, match="cut.epw"):
        read_weather(cut)


def _quadrature(fn, n=1200):
    """Midpoint rule over the upper hemisphere in (zenith, azimuth): an independent integral."""
    zen = (np.arange(n // 2) + 0.5) * (np.pi / 2 / (n // 2))
    az = (np.arange(n) + 0.5) * (2 * np.pi / n)
    Z, A = np.meshgrid(zen, az, indexing="ij")
    d = np.stack([np.sin(Z) * np.sin(A), np.sin(Z) * np.cos(A), np.cos(Z)], -1).reshape(-1, 3)
    dw = (np.sin(Z) * (np.pi / 2 / (n // 2)) * (2 * np.pi / n)).ravel()
    return d, dw, fn(d)


@pytest.mark.parametrize("dni,dhi,alt", [(850.0, 90.0, 55.0), (300.0, 250.0, 30.0), (0.0, 120.0, 20.0), (600.0, 60.0, 8.0)])
def test_perez_sky_gives_its_dhi_on_the_horizontal(dni, dhi, alt):
    from lumiscape.sky.skymodels import make_sky_model
    from lumiscape.sky.sun import SunPosition

    sun = SunPosition(alt, 160.0, 1.0)
    sky = make_sky_model({"model": "perez", "horizontal_irradiance": dhi, "direct_normal_Wm2": dni}, sun)
    d, dw, L = _quadrature(lambda d: sky.radiance(d).sum(1))
    assert (L * d[:, 2] * dw).sum() == pytest.approx(dhi, rel=2e-3)
    assert sky.direct_normal().sum() == pytest.approx(dni)


def test_perez_clear_sky_is_bright_round_the_sun_and_overcast_at_the_zenith():
    sun_alt, sun_az = 40.0, 180.0
    s = perez.model_sun_direction(sun_alt, sun_az)
    toward = lambda alt, az: np.array([[np.cos(np.radians(alt)) * np.sin(np.radians(az)),
                                        np.cos(np.radians(alt)) * np.cos(np.radians(az)), np.sin(np.radians(alt))]])
    clear = perez.perez_parameters(800.0, 80.0, sun_alt)  # epsilon about 6: a clear sky
    near_sun = perez.relative_luminance(toward(45.0, 180.0), s, clear)[0, 0]
    opposite = perez.relative_luminance(toward(45.0, 0.0), s, clear)[0, 0]
    assert near_sun > 4 * opposite
    eps, _ = perez.clearness_and_brightness(800.0, 80.0, sun_alt)
    assert 4.5 < eps[0] < 12
    overcast = perez.perez_parameters(0.0, 150.0, sun_alt)  # epsilon 1: the first bin
    zenith = perez.relative_luminance(toward(90.0, 0.0), s, overcast)[0, 0]
    horizon = perez.relative_luminance(toward(2.0, 0.0), s, overcast)[0, 0]
    # an overcast sky is brighter at the zenith than at the horizon (1.8 here; the CIE
    # overcast sky, a heavier one: 3)
    assert 1.4 < zenith / horizon < 3.5


def test_perez_coefficients_follow_the_clearness_bins():
    # within a bin a..e are linear in Delta; at a bin edge they jump to the next bin's table
    alt = 50.0
    Z = perez.model_sun_zenith(alt)
    # DHI 100: epsilon from DNI by eq. 1 inverted, in the middle of bin 6 (4.5-6.2)
    eps = 5.0
    k = 1.041 * Z ** 3
    dni = 100.0 * ((eps * (1 + k) - k) - 1.0)
    p = perez.perez_parameters(dni, 100.0, alt)[0]
    e2, delta = perez.clearness_and_brightness(dni, 100.0, alt)
    assert e2[0] == pytest.approx(eps)
    x = perez.COEFFICIENTS[6]
    assert np.allclose(p, x[:, 0] + x[:, 1] * Z + delta[0] * (x[:, 2] + x[:, 3] * Z))
