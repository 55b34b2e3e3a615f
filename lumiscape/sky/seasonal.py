"""Seasonal correction of the sun and sky energies (paper §5, eqs. 3-8).

The physical sky's own direct normal irradiance ``sum_l I'_DS(l)`` (eq. 5) and horizontal
sky irradiance ``sum_l I'_sky(l) = sum_l sum_i C_i(l) cos(phi_i)`` (eq. 6) are scaled to the
values of two empirical formulas driven by the site's monthly atmospheric transmittance P:

- Bouguer (eq. 3), direct normal: ``I_DS = I0 P^(1 / sin theta)``;
- Nagata (eq. 4; Nagata & Sawada 1979, as used by Udagawa 1986), horizontal sky:
  ``I_sky = sin theta (0.5 + (0.4 - 0.3 P) sin theta)(0.66 - 0.32 sin theta)(I0 - I_DS)``;
- ``s_sun = I_DS / sum I'_DS`` (eq. 7), ``s_sky = I_sky / sum I'_sky`` (eq. 8).

I0 is the solar constant, 1361 W/m^2 (Kopp & Lean 2011), divided by r_AU^2. theta is the sun
altitude. One factor per term, for all channels, keeps the model's colours.

Low sun: the empirical formulas are not trusted below ``LOW_SUN_GUARD_DEG`` = 3 deg (Bouguer's
1/sin(theta) air mass diverges; Nagata's fit has no data there). Below it, the factors are
held at their values for a 3 deg sun of the same azimuth (the caller evaluates the model
there), and both factors are clamped to [0, ``FACTOR_CLAMP``].

Transmittance P (dimensionless, 0 < P <= 1) comes from the scene (`P`, or twelve `monthly_P`),
or by default from the Linke turbidity climatology of Remund et al. (2003) that pvlib ships
(`pvlib.clearsky.lookup_linke_turbidity`, monthly value), through Kasten's (1980) formula at
air mass 1: ``P = exp(-0.8662 T_L delta_R(1))``, ``delta_R(1) = 1 / 8.267`` (Kasten's Rayleigh optical thickness at air mass 1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.errors import InputError, require_range

SOLAR_CONSTANT_WM2 = 1361.0
LOW_SUN_GUARD_DEG = 3.0
FACTOR_CLAMP = 20.0
#: Luminous efficacies, lm/W (Littlefair 1985, review of measured clear-sky values).
EFFICACY_BEAM_LM_PER_W = 93.0
EFFICACY_SKY_LM_PER_W = 130.0


def extraterrestrial_irradiance(distance_au=1.0):
    """I0 in W/m^2: the solar constant scaled by the inverse square of the Earth-Sun distance."""
    return SOLAR_CONSTANT_WM2 / float(distance_au) ** 2


def bouguer_direct_normal(I0, P, altitude_deg):
    """Direct normal irradiance by Bouguer's formula, eq. 3, W/m^2 (0 with the sun down)."""
    s = np.sin(np.radians(altitude_deg))
    if s <= 0:
        return 0.0
    if s < 1e-9:  # an air mass beyond 1e9: the beam is gone (1 / s would overflow)
        return float(I0) if P >= 1.0 else 0.0
    return float(I0 * P ** (1.0 / s))


def nagata_sky_horizontal(I0, P, altitude_deg):
    """Horizontal sky irradiance by Nagata's formula, eq. 4, W/m^2 (0 with the sun down)."""
    s = np.sin(np.radians(altitude_deg))
    if s <= 0:
        return 0.0
    i_ds = bouguer_direct_normal(I0, P, altitude_deg)
    return float(s * (0.5 + (0.4 - 0.3 * P) * s) * (0.66 - 0.32 * s) * (I0 - i_ds))


def transmittance_from_linke(linke_turbidity):
    """Monthly transmittance P from Linke turbidity by Kasten's formula at air mass 1."""
    return float(np.exp(-0.8662 * float(linke_turbidity) / 8.267))


def climatology_transmittance(latitude, longitude, month):
    """P for a site and month from the Remund et al. (2003) Linke turbidity climatology."""
    import pandas as pd
    import pvlib

    stamp = pd.DatetimeIndex([pd.Timestamp(year=2026, month=int(month), day=15, tz="UTC")])
    tl = pvlib.clearsky.lookup_linke_turbidity(stamp, latitude, longitude, interp_turbidity=False)
    return transmittance_from_linke(tl.iloc[0])


def resolve_transmittance(config: dict, latitude, longitude, month):
    """(P, source) for the scene's ``[atmosphere]`` table: 'given', 'monthly' or 'climatology'."""
    if "P" in config and "monthly_P" in config:
        raise InputError("atmosphere: give P or monthly_P, not both")
    if "P" in config:
        return check_transmittance(config["P"], "atmosphere.P"), "given"
    if "monthly_P" in config:
        values = config["monthly_P"]
        if not isinstance(values, (list, tuple)) or len(values) != 12:
            raise InputError(f"atmosphere.monthly_P: expected a list of 12 values (January..December), got {values!r}")
        return check_transmittance(values[int(month) - 1], f"atmosphere.monthly_P[{int(month) - 1}]"), "monthly"
    return climatology_transmittance(latitude, longitude, month), "climatology"


def check_transmittance(value, name="P"):
    """P must lie in (0, 1]; P = 1 is a vacuum (no sky), tiny P a nearly opaque atmosphere."""
    p = require_range(name, value)
    if not 0.0 < p <= 1.0:
        raise InputError(f"{name} = {value!r}: out of range (0, 1]")
    return p


@dataclass(frozen=True)
class SeasonalCorrection:
    """Factors of eqs. 7-8 and the empirical values they match.

    s_sun, s_sky: dimensionless; None when the sun is below the horizon (no correction).
    I_DS_Wm2: Bouguer direct normal; I_sky_Wm2: Nagata horizontal sky irradiance.
    guarded: True when the low-sun guard replaced the factors.
    """

    P: float
    P_source: str
    I0_Wm2: float
    I_DS_Wm2: float
    I_sky_Wm2: float
    s_sun: float | None
    s_sky: float | None
    guarded: bool = False


def seasonal_factors(P, P_source, altitude_deg, distance_au, model_direct_normal_sum,
                     model_sky_horizontal_sum, guard_sums=None):
    """Eqs. 3-8: factors that scale the model's sun and sky to Bouguer's and Nagata's values.

    model_direct_normal_sum: sum over channels of I'_DS, W/m^2 (eq. 5).
    model_sky_horizontal_sum: sum over channels of sum_i C_i cos(phi_i), W/m^2 (eq. 6).
    guard_sums: the same two model sums for a sun at LOW_SUN_GUARD_DEG, used below it.
    """
    I0 = extraterrestrial_irradiance(distance_au)
    i_ds = bouguer_direct_normal(I0, P, altitude_deg)
    i_sky = nagata_sky_horizontal(I0, P, altitude_deg)
    if altitude_deg <= 0.0:
        return SeasonalCorrection(P, P_source, I0, 0.0, 0.0, None, None)
    guarded = altitude_deg < LOW_SUN_GUARD_DEG
    alt, sun_sum, sky_sum = altitude_deg, model_direct_normal_sum, model_sky_horizontal_sum
    if guarded:
        if guard_sums is None:
            raise ValueError("guard_sums are needed below the low-sun guard altitude")
        alt, (sun_sum, sky_sum) = LOW_SUN_GUARD_DEG, guard_sums
    ref_ds = bouguer_direct_normal(I0, P, alt)
    ref_sky = nagata_sky_horizontal(I0, P, alt)
    s_sun = float(np.clip(ref_ds / sun_sum, 0.0, FACTOR_CLAMP)) if sun_sum > 0 else 0.0
    s_sky = float(np.clip(ref_sky / sky_sum, 0.0, FACTOR_CLAMP)) if sky_sum > 0 else 0.0
    return SeasonalCorrection(P, P_source, I0, i_ds, i_sky, s_sun, s_sky, guarded)
