"""Sun position and disc (paper §2.2 (c), §5; world frame, degrees).

The solar position comes from NREL's Solar Position Algorithm (Reda & Andreas 2004) as
implemented by pvlib: its SPA module, loaded on its own (`_spa`), called as
`pvlib.solarposition.get_solarposition` (method ``nrel_numpy``) calls it, with the same numbers
to the bit (tests/sky/test_sun.py).
We use the *true* (geometric, unrefracted) elevation: the sky model is a single-scattering
model on a spherical Earth without refraction, so the geometric direction is the consistent one.

Frames: world frame is right-handed, metres, x east, y north, z up. Azimuth is measured
from north, clockwise (east = 90 deg). `direction` is a unit vector toward the sun.
"""
from __future__ import annotations

import datetime as _dt
import functools
from dataclasses import dataclass

import numpy as np

from lumiscape.scene.site import parse_time, validate_site
from lumiscape.errors import InputError

#: Mean angular radius of the solar disc at 1 au, degrees (959.63 arcsec, the IAU nominal solar radius at 1 au).
SUN_ANGULAR_RADIUS_1AU_DEG = 0.2666


@dataclass(frozen=True)
class SunPosition:
    """The sun seen from a site at one moment.

    altitude_deg: geometric elevation above the horizon, degrees (negative below it).
    azimuth_deg: from north, clockwise, degrees in [0, 360).
    distance_au: Earth-Sun distance, astronomical units.
    """

    altitude_deg: float
    azimuth_deg: float
    distance_au: float = 1.0

    @property
    def angular_radius_deg(self) -> float:
        """Angular radius of the disc, degrees: 0.2666 deg / r_AU."""
        return SUN_ANGULAR_RADIUS_1AU_DEG / self.distance_au

    @property
    def angular_radius(self) -> float:
        """Angular radius of the disc, radians."""
        return np.radians(self.angular_radius_deg)

    @property
    def direction(self) -> np.ndarray:
        """Unit vector toward the sun in the world frame (x east, y north, z up)."""
        return direction_from_angles(self.altitude_deg, self.azimuth_deg)

    @property
    def above_horizon(self) -> bool:
        return self.altitude_deg > 0.0

    @classmethod
    def from_direction(cls, direction, distance_au: float = 1.0) -> "SunPosition":
        """Build from a world-frame direction toward the sun (need not be normalised)."""
        d = np.asarray(direction, dtype=float)
        norm = np.linalg.norm(d)
        if not np.isfinite(norm) or norm == 0:
            raise InputError(f"sun direction {list(d)}: must be a finite non-zero vector")
        d = d / norm
        altitude = np.degrees(np.arcsin(np.clip(d[2], -1.0, 1.0)))
        azimuth = np.degrees(np.arctan2(d[0], d[1])) % 360.0
        return cls(float(altitude), float(azimuth), float(distance_au))


def direction_from_angles(altitude_deg, azimuth_deg) -> np.ndarray:
    """World-frame unit vector(s) for altitude and azimuth (from north, clockwise), degrees."""
    alt = np.radians(np.asarray(altitude_deg, dtype=float))
    az = np.radians(np.asarray(azimuth_deg, dtype=float))
    return np.stack([np.cos(alt) * np.sin(az), np.cos(alt) * np.cos(az), np.sin(alt)], axis=-1)


#: What pvlib.solarposition.get_solarposition (method ``nrel_numpy``) and
#: nrel_earthsun_distance pass to SPA: pvlib's default delta T (TT - UT) of 67 s, SPA's
#: refraction at the horizon (0.5667 deg) and 4 threads. Pressure and temperature change only
#: the refracted ("apparent") elevation, which is not used here (the true one is): SPA gets
#: the sea-level standard (1013.25 mbar, 12 deg C), whatever the site's elevation.
_SPA_DELTA_T_S = 67.0
_SPA_REFRACTION_DEG = 0.5667
_SPA_THREADS = 4
_SPA_PRESSURE_MBAR = 1013.25
_SPA_TEMPERATURE_C = 12.0


@functools.cache
def _spa():
    """NREL's SPA as pvlib implements it: the module ``pvlib/spa.py``, loaded by itself.

    ``import pvlib`` runs all of pvlib's package, scipy.integrate and pandas among it: 2.5 s of
    every run's start on this machine, against 1 ms for SPA's module, which needs only numpy.
    The module is pvlib's own installed file, so the numbers are pvlib's (the tests compare
    them with ``pvlib.solarposition.get_solarposition``). Where that file cannot be loaded on
    its own (a pvlib that has moved or reorganised it), pvlib's package provides it."""
    import importlib.util
    import os

    numba = os.environ.get("PVLIB_USE_NUMBA")
    try:
        spec = importlib.util.find_spec("pvlib")
        path = os.path.join(list(spec.submodule_search_locations)[0], "spa.py")
        module_spec = importlib.util.spec_from_file_location("lumiscape._pvlib_spa", path)
        module = importlib.util.module_from_spec(module_spec)
        # numpy, as method "nrel_numpy" has it (pvlib reloads its module without numba for it)
        os.environ["PVLIB_USE_NUMBA"] = "0"
        module_spec.loader.exec_module(module)
        for name in ("solar_position", "earthsun_distance"):
            getattr(module, name)
        return module
    except Exception:  # (any failure: pvlib's own import of its module is the reference path)
        from pvlib.solarposition import _spa_python_import

        return _spa_python_import("numpy")
    finally:
        if numba is None:
            os.environ.pop("PVLIB_USE_NUMBA", None)
        else:
            os.environ["PVLIB_USE_NUMBA"] = numba


def _spa_positions(latitude, longitude, times, elevation):
    """(true elevation, azimuth, earth-sun distance, equation of time): (n,) degrees, degrees,
    au, minutes, of aware datetimes, computed as ``get_solarposition(..., method="nrel_numpy")``
    and ``nrel_earthsun_distance`` compute them. POSIX seconds are a time's microseconds over
    1e6, as pvlib computes them from pandas 3's microsecond indexes (pandas 2 held nanoseconds,
    and its rounding moved the sun by up to 1.2e-7 deg at fractional seconds)."""
    spa = _spa()
    # (a naive time is UTC, as pandas and pvlib take it)
    utc = [t.replace(tzinfo=_dt.timezone.utc) if t.tzinfo is None else t.astimezone(_dt.timezone.utc) for t in times]
    epoch = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
    microseconds = np.array([(u - epoch) // _dt.timedelta(microseconds=1) for u in utc], dtype=np.int64)
    unixtime = microseconds / np.int64(1_000_000)
    position = spa.solar_position(unixtime, latitude, longitude, elevation, _SPA_PRESSURE_MBAR, _SPA_TEMPERATURE_C,
                                  _SPA_DELTA_T_S, _SPA_REFRACTION_DEG, _SPA_THREADS)
    distance = spa.earthsun_distance(unixtime, _SPA_DELTA_T_S, _SPA_THREADS)
    return np.atleast_1d(position[3]), np.atleast_1d(position[4]), np.atleast_1d(distance), np.atleast_1d(position[5])


def solar_position(latitude, longitude, time, elevation=0.0, timezone=None) -> SunPosition:
    """Sun position by NREL SPA (pvlib's) for a site and an aware local time.

    latitude, longitude: degrees (north, east positive); elevation: metres.
    time: ISO 8601 string with offset, or aware datetime; `timezone` names an IANA zone for
    a naive time.
    """
    lat, lon, elev = validate_site(latitude, longitude, elevation)
    moment = parse_time(time, timezone)
    altitude, azimuth, distance, _ = _spa_positions(lat, lon, [moment], elev)
    return SunPosition(float(altitude[0]), float(azimuth[0]) % 360.0, float(distance[0]))


def solar_positions(latitude, longitude, times, elevation=0.0):
    """Vectorised `solar_position` over a sequence of aware datetimes; returns a list."""
    lat, lon, elev = validate_site(latitude, longitude, elevation)
    times = list(times)
    if not times:
        return []
    altitude, azimuth, distance, _ = _spa_positions(lat, lon, times, elev)
    return [SunPosition(float(e), float(a) % 360.0, float(r)) for e, a, r in zip(altitude, azimuth, distance)]


def equation_of_time_minutes(latitude, longitude, moment) -> float:
    """Apparent minus mean solar time at the aware datetime `moment`, minutes (NREL SPA, as
    pvlib's get_solarposition gives it)."""
    lat, lon, _ = validate_site(latitude, longitude, 0.0)
    return float(_spa_positions(lat, lon, [moment], 0.0)[3][0])


def time_of_altitude(latitude, longitude, date, altitude_deg, timezone_offset, elevation=0.0,
                     morning=True) -> _dt.datetime:
    """Local time on `date` when the sun reaches `altitude_deg` (morning or afternoon branch).

    Solved on SPA positions by Brent's method (scipy) within the 5-minute step that crosses it,
    to 0.05 s.
    `timezone_offset` is a `datetime.tzinfo`. Raises InputError when the sun never reaches
    that altitude on that day.
    """
    day = _dt.datetime(date.year, date.month, date.day, tzinfo=timezone_offset)
    minutes = np.arange(0, 24 * 60, 5)
    times = [day + _dt.timedelta(minutes=int(m)) for m in minutes]
    alts = np.array([p.altitude_deg for p in solar_positions(latitude, longitude, times, elevation)])
    noon = int(np.argmax(alts))
    if alts[noon] < altitude_deg:
        raise InputError(f"altitude {altitude_deg:.3f} deg: the sun never reaches it on {date.isoformat()} "
                         f"(noon altitude {alts[noon]:.3f} deg)")
    branch = range(noon, 0, -1) if morning else range(noon, len(alts) - 1)
    step = -1 if morning else 1
    for i in branch:
        if alts[i + step] < altitude_deg <= alts[i]:
            lo, hi = times[i + step], times[i]  # alt(lo) < target <= alt(hi)
            break
    else:
        raise InputError(f"altitude {altitude_deg:.3f} deg: not crossed on the {'morning' if morning else 'afternoon'} of {date.isoformat()}")
    from scipy.optimize import brentq  # (scipy comes with pvlib)

    def above(seconds):  # altitude above the target, deg, `seconds` after lo
        return solar_position(latitude, longitude, lo + _dt.timedelta(seconds=seconds), elevation).altitude_deg - altitude_deg

    span = (hi - lo).total_seconds()
    if above(span) == 0.0:
        return hi
    return lo + _dt.timedelta(seconds=brentq(above, 0.0, span, xtol=0.05))
