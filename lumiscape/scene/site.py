"""The site of a scene: its coordinates and its local time (with the clock it is read on).

Units: degrees (latitude north, longitude east), metres above sea level; times are aware
datetimes (a UTC offset or an IANA zone).
"""
from __future__ import annotations

import datetime as _dt
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from lumiscape.errors import InputError, require_range


def parse_time(text, timezone: str | None = None) -> _dt.datetime:
    """Parse an ISO 8601 local time into an aware datetime.

    The time must carry a UTC offset (``2026-01-21T12:00:00+09:00``), or `timezone` must name
    an IANA zone (``Asia/Tokyo``). A naive time with no zone is an error, never a guess. With
    both, the offset must be the zone's at that time (else an error names both), and the
    result carries the zone, so that other dates derived from it (a study's) follow the
    zone's daylight saving time rather than the fixed offset.
    """
    if isinstance(text, _dt.datetime):
        moment = text
    else:
        try:
            moment = _dt.datetime.fromisoformat(str(text).strip())
        except ValueError:
            raise InputError(f"time {text!r}: not an ISO 8601 date-time (e.g. 2026-01-21T12:00:00+09:00)") from None
    if timezone is not None:
        try:
            zone = ZoneInfo(str(timezone))
        except (ZoneInfoNotFoundError, ValueError):
            raise InputError(f"timezone {timezone!r}: not an IANA time zone name (e.g. Asia/Tokyo)") from None
        if moment.tzinfo is None:
            moment = moment.replace(tzinfo=zone)
        else:
            zone_offset = zone.utcoffset(moment.replace(tzinfo=None))
            if moment.utcoffset() != zone_offset:
                raise InputError(f"time {str(text)!r}: its UTC offset {_offset_text(moment.utcoffset())} is not "
                                 f"{timezone}'s on that date ({_offset_text(zone_offset)}); give one of the two")
            moment = moment.astimezone(zone)
    if moment.tzinfo is None or moment.utcoffset() is None:
        raise InputError(f"time {str(text)!r}: has no UTC offset; add one (+09:00) or give a timezone")
    return moment


def _offset_text(offset: _dt.timedelta) -> str:
    minutes = int(offset.total_seconds() // 60)
    sign = "+" if minutes >= 0 else "-"
    return f"{sign}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"


def clock_name(tzinfo) -> str:
    """The clock that local times in `tzinfo` are read on: an IANA zone's name, or a fixed
    offset (which does not follow daylight saving time)."""
    key = getattr(tzinfo, "key", None)
    if key:
        return key
    offset = tzinfo.utcoffset(None) if tzinfo is not None else None
    return f"UTC{_offset_text(offset)} (a fixed offset: give site.timezone to follow daylight saving time)" \
        if offset is not None else "unknown"


def validate_site(latitude, longitude, elevation=0.0, names=("latitude", "longitude", "elevation")):
    """Check and convert site coordinates: degrees, degrees east (-180..360, returned in
    -180..180), metres above sea level. `names`: what the messages call the three values
    (``site.latitude`` in a scene file, ``--lat`` on the command line)."""
    lat = require_range(names[0], latitude, -90.0, 90.0)
    lon = require_range(names[1], longitude, -180.0, 360.0)
    lon = ((lon + 180.0) % 360.0) - 180.0 if lon > 180.0 else lon  # 0-360 east becomes -180..180
    elev = require_range(names[2], elevation, -500.0, 9000.0)
    return lat, lon, elev
