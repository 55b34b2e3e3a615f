"""Sun position against independently computed values (PHYSICS.md checks)."""
import datetime as dt

import numpy as np
import pytest

from lumiscape.errors import InputError
from lumiscape.scene.site import parse_time
from lumiscape.sky.sun import SunPosition, solar_position, time_of_altitude

TOKYO = (35.68, 139.77)


@pytest.mark.parametrize("time,altitude,azimuth", [
    ("2026-01-21T12:00:00+09:00", 34.37, 182.2),
    ("2026-07-21T07:41:00+09:00", 34.50, None),
    ("2026-04-21T08:06:00+09:00", 36.36, None),
])
def test_tokyo_positions(time, altitude, azimuth):
    sun = solar_position(*TOKYO, time)
    assert sun.altitude_deg == pytest.approx(altitude, abs=0.01)
    if azimuth is not None:
        assert sun.azimuth_deg == pytest.approx(azimuth, abs=0.1)


def test_direction_matches_angles():
    sun = solar_position(*TOKYO, "2026-01-21T12:00:00+09:00")
    d = sun.direction
    assert np.linalg.norm(d) == pytest.approx(1.0)
    assert np.degrees(np.arcsin(d[2])) == pytest.approx(sun.altitude_deg)
    # azimuth from north, clockwise: just west of south at noon in January -> x slightly negative, y negative
    assert d[1] < 0 and d[0] < 0


def test_iana_zone_equals_offset():
    a = solar_position(*TOKYO, "2026-01-21T12:00:00", timezone="Asia/Tokyo")
    b = solar_position(*TOKYO, "2026-01-21T12:00:00+09:00")
    assert a.altitude_deg == pytest.approx(b.altitude_deg, abs=1e-9)


def test_disc_radius_over_the_year():
    radii = [solar_position(*TOKYO, f"2026-{m:02d}-05T12:00:00+09:00").angular_radius_deg for m in range(1, 13)]
    assert min(radii) == pytest.approx(0.2621, abs=3e-4) and max(radii) == pytest.approx(0.2710, abs=3e-4)
    assert max(radii) - min(radii) > 0.007  # perihelion in January, aphelion in July


def test_equal_altitude_time_is_computed():
    noon = solar_position(*TOKYO, "2026-01-21T12:00:00+09:00").altitude_deg
    tz = parse_time("2026-01-21T12:00:00+09:00").tzinfo
    april = time_of_altitude(*TOKYO, dt.date(2026, 4, 21), noon, tz)
    assert solar_position(*TOKYO, april).altitude_deg == pytest.approx(noon, abs=0.01)
    # PHYSICS.md: equal altitude falls near 07:56 that day, not the paper's 08:06
    assert abs((april - april.replace(hour=7, minute=56, second=0, microsecond=0)).total_seconds()) < 120


@pytest.mark.parametrize("bad", ["2026-01-21T12:00:00", "yesterday", "2026-13-01T00:00:00+00:00"])
def test_bad_times(bad):
    with pytest.raises(InputError):
        solar_position(*TOKYO, bad)


@pytest.mark.parametrize("lat,lon", [(91, 0), (-90.5, 0), (0, 400)])
def test_bad_site(lat, lon):
    with pytest.raises(InputError, match="latitude|longitude"):
        solar_position(lat, lon, "2026-01-21T12:00:00+09:00")


def test_from_direction_roundtrip():
    s = SunPosition(23.0, 250.0)
    back = SunPosition.from_direction(s.direction)
    assert back.altitude_deg == pytest.approx(23.0) and back.azimuth_deg == pytest.approx(250.0)


def test_spa_positions_are_pvlibs_own_to_the_bit():
    """The sun comes from pvlib's SPA module loaded alone (no pvlib package import): the same
    numbers as pvlib's public get_solarposition (nrel_numpy), nrel_earthsun_distance and its
    equation of time, for sites north and south, a high one, zones with and without daylight
    saving, random times to the microsecond, several moments at once. (To the bit with pandas
    3's microsecond indexes; pandas 2's nanoseconds round the POSIX time differently, by up to
    1.2e-7 deg in the sun's place.)"""
    import datetime as dt
    import sys
    from zoneinfo import ZoneInfo

    import pandas as pd
    import pvlib

    from lumiscape.sky.sun import _spa, equation_of_time_minutes, solar_positions

    assert _spa().__name__ == "lumiscape._pvlib_spa" and "lumiscape._pvlib_spa" not in sys.modules
    rng = np.random.default_rng(5)
    year = dt.datetime(2026, 1, 1, tzinfo=ZoneInfo("Europe/Zurich"))
    cases = [((35.68, 139.77, 40.0), [dt.datetime(2026, 1, 21, 12, tzinfo=ZoneInfo("Asia/Tokyo"))]),
             ((-33.87, 151.21, 0.0), [dt.datetime(2026, 12, 21, 6, 30, 15, 123456, tzinfo=ZoneInfo("Australia/Sydney")),
                                      dt.datetime(2026, 6, 21, 17, 5, tzinfo=ZoneInfo("Australia/Sydney"))]),
             ((46.55, 7.98, 3454.0), [year + dt.timedelta(seconds=float(x)) for x in rng.uniform(0, 365 * 86400, 300)]),
             ((64.15, -21.94, 10.0), [dt.datetime(2026, 7, 1, 0, 0, tzinfo=dt.timezone(dt.timedelta(hours=-2, minutes=-30)))])]
    for (lat, lon, elev), times in cases:
        ours = solar_positions(lat, lon, times, elev)
        index = pd.DatetimeIndex([pd.Timestamp(t) for t in times])
        exact = str(index.dtype).startswith("datetime64[us")
        spa = pvlib.solarposition.get_solarposition(index, lat, lon, altitude=elev, method="nrel_numpy")
        distance = pvlib.solarposition.nrel_earthsun_distance(index).to_numpy()
        got = np.array([[p.altitude_deg, p.azimuth_deg, p.distance_au] for p in ours])
        want = np.column_stack([spa["elevation"], spa["azimuth"] % 360.0, distance])
        eot = [equation_of_time_minutes(lat, lon, t) for t in times[:20]]
        if exact:
            assert np.array_equal(got, want)
            assert eot == spa["equation_of_time"].tolist()[:20]
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
            np.testing.assert_allclose(eot, spa["equation_of_time"].to_numpy()[:20], rtol=0, atol=1e-6)
