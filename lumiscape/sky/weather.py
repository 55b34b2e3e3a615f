"""Weather files: hourly irradiance of a typical year from EPW or TMY3 files (issue: annual
studies), read through pvlib's readers (`pvlib.iotools.read_epw`, `read_tmy3`).

Both formats give hourly values *ending* at their hour, on the site's standard time (no
daylight saving): the row of hour 13 holds the mean of 12:00-13:00. So each hour's
sun is taken at the hour's middle (12:30), and each hour weighs 1 h. A typical year's months
come from different years: the stamps are moved to one year (`YEAR`), which decides only
the sun positions' year (SPA's small year-to-year changes), never the data.

Units: irradiance W/m^2 (hourly means, so an hour's value is also its Wh/m^2); angles in
degrees; elevation metres above sea level; dew point deg C.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lumiscape.errors import InputError
from lumiscape.scene.site import validate_site

#: The year that a typical year's stamps are moved to (not a leap year, as typical years are not).
YEAR = 2026
FORMATS = ("epw", "tmy3")


@dataclass(frozen=True)
class Weather:
    """One weather file's hours and site.

    times: (h,) numpy datetime64[s] UTC of each hour's middle; month, day (h,) int of the
    hour's local standard date (month 1-12); hour_end (h,) the local standard hour that ends
    the interval (1-24); ghi, dni, dhi (h,) W/m^2 (global horizontal, direct normal, diffuse
    horizontal); dew_point_C (h,) or None; latitude, longitude (deg, east positive),
    elevation (m), utc_offset_h (the file's standard time zone), name, path, format.
    """

    times: np.ndarray
    month: np.ndarray
    day: np.ndarray
    hour_end: np.ndarray
    ghi: np.ndarray
    dni: np.ndarray
    dhi: np.ndarray
    dew_point_C: np.ndarray | None
    latitude: float
    longitude: float
    elevation: float
    utc_offset_h: float
    name: str
    path: str
    format: str

    def __len__(self):
        return len(self.times)

    def subset(self, mask) -> "Weather":
        """The hours where `mask` (h,) bool is true (a month, a season, sampled hours)."""
        from dataclasses import replace

        mask = np.asarray(mask, bool)
        return replace(self, **{k: getattr(self, k)[mask] for k in ("times", "month", "day", "hour_end", "ghi", "dni", "dhi")},
                       dew_point_C=None if self.dew_point_C is None else self.dew_point_C[mask])

    def with_site(self, latitude=None, longitude=None, elevation=None) -> "Weather":
        """The same hours at another site (the scene's own, where it gives one)."""
        from dataclasses import replace

        return replace(self, latitude=self.latitude if latitude is None else float(latitude),
                       longitude=self.longitude if longitude is None else float(longitude),
                       elevation=self.elevation if elevation is None else float(elevation))


def _sniff(path: Path) -> str:
    with open(path, "rb") as fh:
        head = fh.read(64).decode("latin-1", "replace").lstrip("\ufeff").upper()
    if head.startswith("LOCATION,"):
        return "epw"
    first = head.split("\n", 1)[0].split(",")
    if len(first) >= 7 and first[0].strip().isdigit():
        return "tmy3"
    raise InputError(f"weather file {path}: neither EPW (first line LOCATION,...) nor TMY3 "
                     f"(first line USAF,name,state,TZ,lat,lon,elevation)")


def read_weather(path, fmt=None) -> Weather:
    """Read an EPW or TMY3 file (the format from its first line unless `fmt` names it).

    Every failure is an InputError naming the file: missing, unreadable, not one of the
    formats, without the irradiance columns, or with a value outside 0-1500 W/m^2 (EPW's
    missing marker 9999 included) in a column used here.
    """
    import pandas as pd
    import pvlib

    path = Path(path)
    if not path.is_file():
        raise InputError(f"weather file {path}: not found")
    kind = fmt or _sniff(path)
    if kind not in FORMATS:
        raise InputError(f"weather format {kind!r}: expected one of {', '.join(FORMATS)}")
    try:
        if kind == "epw":
            data, meta = pvlib.iotools.read_epw(str(path), coerce_year=YEAR)
            tz, name, dew = float(meta["TZ"]), str(meta.get("city", path.stem)), "temp_dew"
        else:
            data, meta = pvlib.iotools.read_tmy3(str(path), coerce_year=YEAR, map_variables=True)
            tz, name, dew = float(meta["TZ"]), str(meta.get("Name", path.stem)).strip('"'), "temp_dew"
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - pvlib's parsers raise many kinds on a bad file
        raise InputError(f"weather file {path}: cannot be read as {kind.upper()} "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())[:120]})") from None
    for column in ("ghi", "dni", "dhi"):
        if column not in data.columns:
            raise InputError(f"weather file {path}: has no {column.upper()} column")
    values = {c: data[c].to_numpy(dtype=float) for c in ("ghi", "dni", "dhi")}
    for column, v in values.items():
        bad = ~np.isfinite(v) | (v < 0.0) | (v > 1500.0)
        if bad.any():
            first = int(np.argmax(bad))
            raise InputError(f"weather file {path}: {column.upper()} = {v[first]:g} W/m^2 at row {first + 1} "
                             f"({data.index[first]}): expected 0 to 1500 (missing data is not filled in)")
    lat, lon, elev = validate_site(meta["latitude"], meta["longitude"], meta.get("altitude", 0.0),
                                   names=(f"{path.name}: latitude", f"{path.name}: longitude", f"{path.name}: elevation"))
    if not -14.0 <= tz <= 14.0:
        raise InputError(f"weather file {path}: time zone {tz:g} h: expected -14 to 14")
    stamps = data.index
    if len(stamps) < 1:
        raise InputError(f"weather file {path}: no hours")
    # local standard time of each hour's end, moved into one year: pvlib stamps a TMY3 row at
    # its end (the last row, 24:00 of 31 December, as 00:00 of the next year) and an EPW row at
    # its start (EPW's hour 1 as 00:00)
    local_end = pd.DatetimeIndex(stamps).tz_localize(None) + pd.Timedelta(hours=1 if kind == "epw" else 0)
    middle = local_end - pd.Timedelta(minutes=30)
    utc = (middle - pd.Timedelta(hours=tz)).to_numpy().astype("datetime64[s]")
    start = local_end - pd.Timedelta(hours=1)
    hour_end = start.hour.to_numpy() + 1
    dew_values = data[dew].to_numpy(dtype=float) if dew in data.columns else None
    return Weather(times=utc, month=start.month.to_numpy(), day=start.day.to_numpy(), hour_end=hour_end,
                   ghi=values["ghi"], dni=values["dni"], dhi=values["dhi"], dew_point_C=dew_values,
                   latitude=lat, longitude=lon, elevation=elev, utc_offset_h=tz, name=name, path=str(path),
                   format=kind)


def sun_positions(weather: Weather):
    """(altitude_deg, azimuth_deg, distance_au) arrays (h,) of the sun at each hour's middle:
    NREL SPA through pvlib, geometric (unrefracted) elevation as in `sun.solar_position`."""
    import pandas as pd
    import pvlib

    index = pd.DatetimeIndex(weather.times).tz_localize("UTC")
    spa = pvlib.solarposition.get_solarposition(index, weather.latitude, weather.longitude,
                                                altitude=weather.elevation, method="nrel_numpy")
    distance = pvlib.solarposition.nrel_earthsun_distance(index).to_numpy()
    return spa["elevation"].to_numpy(), spa["azimuth"].to_numpy() % 360.0, distance


def pvlib_data_file(name: str) -> Path:
    """A file of pvlib's package data (its TMY3 files: ``723170TYA.CSV``, Greensboro NC)."""
    import pvlib

    return Path(pvlib.__file__).parent / "data" / name
