"""The Perez all-weather sky (Perez, Seals and Michalsky 1993, "All-weather model for sky
luminance distribution - preliminary configuration and validation", Solar Energy 50(3)
235-245, with its erratum, Solar Energy 51(5) 423), driven by an hour's direct normal and
diffuse horizontal irradiance, as Radiance's gendaylit and gendaymtx drive it.

Relative luminance toward a sky point at zenith angle zeta and angle gamma from the sun
(their eq. 1):

    l(zeta, gamma) = (1 + a exp(b / cos zeta)) (1 + c exp(d gamma) + e cos^2 gamma)

with a..e from the sky's clearness epsilon and brightness Delta (Perez et al. 1990, Solar
Energy 44(5) 271-289, eqs. 1-2):

    epsilon = ((DHI + DNI) / DHI + kappa Z^3) / (1 + kappa Z^3),  kappa = 1.041 (Z in radians)
    Delta   = DHI m / I0,  m the relative air mass (Kasten 1966), I0 the extraterrestrial
              normal irradiance of the day, 1366.1 W/m^2 / r^2 (r the Earth-Sun distance, au)

and, per clearness bin, x = x1 + x2 Z + Delta (x3 + x4 Z) (eq. 6); in the first bin (overcast)
c = exp((Delta (c1 + c2 Z))^c3) - c4 and d = -exp(Delta (d1 + d2 Z)) + d3 + Delta d4 (eqs. 7-8).
As gendaylit does: the sun's zenith angle is taken as 90 deg with the sun below the horizon and
3 deg above 87 deg altitude (so the circumsolar peak stays off the zenith), epsilon at most
11.9, Delta at least 0.01, and at least 0.2 for 1.065 < epsilon < 2.8; negative luminances
are 0. ``cos zeta`` is taken as at least 0.01, so that a positive b cannot overflow at the
horizon (the model is not defined there).

lumiscape uses the luminance distribution as the shape of the sky's radiance (as gendaylit
with -O1 does) and scales it so that the sky's unoccluded horizontal irradiance equals the
hour's DHI; the sun is a separate disc of the hour's DNI. Units: W/m^2, radians unless said.
"""
from __future__ import annotations

import numpy as np

#: Clearness bins' lower bounds (Perez et al. 1990 Table 1); the last bin is open.
CLEARNESS_BINS = np.array([1.000, 1.065, 1.230, 1.500, 1.950, 2.800, 4.500, 6.200])
#: Perez et al. (1993) Table 1: per clearness bin, (a1..a4, b1..b4, c1..c4, d1..d4, e1..e4).
COEFFICIENTS = np.array([
    [1.3525, -0.2576, -0.2690, -1.4366, -0.7670, 0.0007, 1.2734, -0.1233, 2.8000, 0.6004,
     1.2375, 1.0000, 1.8734, 0.6297, 0.9738, 0.2809, 0.0356, -0.1246, -0.5718, 0.9938],
    [-1.2219, -0.7730, 1.4148, 1.1016, -0.2054, 0.0367, -3.9128, 0.9156, 6.9750, 0.1774,
     6.4477, -0.1239, -1.5798, -0.5081, -1.7812, 0.1080, 0.2624, 0.0672, -0.2190, -0.4285],
    [-1.1000, -0.2515, 0.8952, 0.0156, 0.2782, -0.1812, -4.5000, 1.1766, 24.7219, -13.0812,
     -37.7000, 34.8438, -5.0000, 1.5218, 3.9229, -2.6204, -0.0156, 0.1597, 0.4199, -0.5562],
    [-0.5484, -0.6654, -0.2672, 0.7117, 0.7234, -0.6219, -5.6812, 2.6297, 33.3389, -18.3000,
     -62.2500, 52.0781, -3.5000, 0.0016, 1.1477, 0.1062, 0.4659, -0.3296, -0.0876, -0.0329],
    [-0.6000, -0.3566, -2.5000, 2.3250, 0.2937, 0.0496, -5.6812, 1.8415, 21.0000, -4.7656,
     -21.5906, 7.2492, -3.5000, -0.1554, 1.4062, 0.3988, 0.0032, 0.0766, -0.0656, -0.1294],
    [-1.0156, -0.3670, 1.0078, 1.4051, 0.2875, -0.5328, -3.8500, 3.3750, 14.0000, -0.9999,
     -7.1406, 7.5469, -3.4000, -0.1078, -1.0750, 1.5702, -0.0672, 0.4016, 0.3017, -0.4844],
    [-1.0000, 0.0211, 0.5025, -0.5119, -0.3000, 0.1922, 0.7023, -1.6317, 19.0000, -5.0000,
     1.2438, -1.9094, -4.0000, 0.0250, 0.3844, 0.2656, 1.0468, -0.3788, -2.4517, 1.4656],
    [-1.0500, 0.0289, 0.4260, 0.3590, -0.3250, 0.1156, 0.7781, 0.0025, 31.0625, -14.5000,
     -46.1148, 55.3750, -7.2312, 0.4050, 13.3500, 0.6234, 1.5000, -0.6426, 1.8564, 0.5636],
]).reshape(8, 5, 4)
KAPPA = 1.041
#: Mean extraterrestrial normal irradiance, W/m^2 (pvlib's `get_extra_radiation` default),
#: scaled by the inverse square of the Earth-Sun distance for the day's value.
SOLAR_CONSTANT_WM2 = 1366.1
#: The sun's zenith angle used by the model: at most 90 deg, at least 3 deg (gendaylit).
MIN_SUN_ZENITH_DEG, MAX_SUN_ZENITH_DEG = 3.0, 90.0


def model_sun_zenith(altitude_deg) -> np.ndarray:
    """The sun's zenith angle the model takes (radians), clamped to 3-90 deg."""
    zen = 90.0 - np.asarray(altitude_deg, float)
    return np.radians(np.clip(zen, MIN_SUN_ZENITH_DEG, MAX_SUN_ZENITH_DEG))


def clearness_and_brightness(dni, dhi, altitude_deg, distance_au=1.0):
    """(epsilon, Delta) per hour (arrays) from DNI, DHI (W/m^2), the sun's altitude (deg) and
    the Earth-Sun distance (au); epsilon 1 and Delta 0.01 where DHI is 0 (a sky that gives nothing)."""
    import pvlib

    dni, dhi, altitude_deg = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (dni, dhi, altitude_deg)))
    Z = model_sun_zenith(altitude_deg)
    z3 = KAPPA * Z ** 3
    with np.errstate(divide="ignore", invalid="ignore"):
        epsilon = np.where(dhi > 0, ((dhi + dni) / dhi + z3) / (1.0 + z3), 1.0)
    epsilon = np.clip(epsilon, 1.0, 11.9)
    airmass = pvlib.atmosphere.get_relative_airmass(np.degrees(Z), model="kasten1966")
    airmass = np.nan_to_num(np.asarray(airmass, float), nan=pvlib.atmosphere.get_relative_airmass(90.0, model="kasten1966"))
    extra = SOLAR_CONSTANT_WM2 / np.asarray(distance_au, float) ** 2
    delta = np.maximum(dhi * airmass / extra, 0.01)
    return epsilon, delta


def perez_parameters(dni, dhi, altitude_deg, distance_au=1.0) -> np.ndarray:
    """(h, 5) the model's a, b, c, d, e per hour (inputs broadcast to (h,))."""
    epsilon, delta = clearness_and_brightness(dni, dhi, altitude_deg, distance_au)
    Z = model_sun_zenith(altitude_deg) * np.ones_like(epsilon)
    category = np.clip(np.searchsorted(CLEARNESS_BINS, epsilon, side="right") - 1, 0, 7)
    delta = np.where((epsilon > 1.065) & (epsilon < 2.8), np.maximum(delta, 0.2), delta)
    x = COEFFICIENTS[category]  # (h, 5, 4)
    params = x[:, :, 0] + x[:, :, 1] * Z[:, None] + delta[:, None] * (x[:, :, 2] + x[:, :, 3] * Z[:, None])
    first = category == 0
    if first.any():
        xf, zf, df = x[first], Z[first], delta[first]
        base = df * (xf[:, 2, 0] + xf[:, 2, 1] * zf)  # > 0: c1, c2 > 0 and Z, Delta >= 0
        params[first, 2] = np.exp(base ** xf[:, 2, 2]) - xf[:, 2, 3]
        params[first, 3] = -np.exp(df * (xf[:, 3, 0] + xf[:, 3, 1] * zf)) + xf[:, 3, 2] + df * xf[:, 3, 3]
    return params


#: Hours per block of `relative_luminance`, whose steps work in place on a block's arrays so
#: that they stay in the cache: 256 hours toward the annual box's 43,488 sub-cell directions
#: take 0.42 s (0.50 s in one block, 0.84 s with a new array per step; same results to the bit).
LUMINANCE_HOURS_PER_BLOCK = 8


def relative_luminance(directions, sun_directions, params) -> np.ndarray:
    """(h, n) l(zeta, gamma) of eq. 1 toward world unit directions (n, 3) for hours with
    (model) sun directions (h, 3) and parameters (h, 5); 0 below the horizon."""
    d = np.asarray(directions, float)
    s = np.asarray(sun_directions, float).reshape(-1, 3)
    p = np.asarray(params, float).reshape(-1, 5)
    cos_zeta = np.maximum(d[:, 2], 0.01)
    below = d[:, 2] < 0.0
    # cos gamma for every hour at once (one BLAS call, as for the whole array: a block of one
    # hour would take another routine and round otherwise), then worked on in place per block
    lum = np.clip(s @ d.T, -1.0, 1.0)
    for lo in range(0, len(s), LUMINANCE_HOURS_PER_BLOCK):
        hours = slice(lo, lo + LUMINANCE_HOURS_PER_BLOCK)
        a, b, c, dd, e = (p[hours, k, None] for k in range(5))
        cos_gamma = lum[hours]
        # the sun's term: 1 + c exp(d gamma) + e cos^2 gamma
        term = np.arccos(cos_gamma)
        term *= dd
        np.exp(term, out=term)
        term *= c
        term += 1.0
        cos_gamma *= cos_gamma
        cos_gamma *= e
        term += cos_gamma
        # the gradation: 1 + a exp(b / cos zeta)
        gradation = b / cos_zeta
        with np.errstate(over="ignore"):
            np.exp(gradation, out=gradation)
        gradation *= a
        gradation += 1.0
        with np.errstate(invalid="ignore"):
            term *= gradation
        term[~np.isfinite(term)] = 0.0
        np.maximum(term, 0.0, out=term)
        term[:, below] = 0.0
        lum[hours] = term
    return lum


def model_sun_direction(altitude_deg, azimuth_deg) -> np.ndarray:
    """(h, 3) unit vectors toward the sun as the model places it (zenith clamped to 3-90 deg)."""
    alt = np.pi / 2 - model_sun_zenith(altitude_deg)
    az = np.radians(np.asarray(azimuth_deg, float))
    return np.stack([np.cos(alt) * np.sin(az), np.cos(alt) * np.cos(az), np.sin(alt) * np.ones_like(az)], -1).reshape(-1, 3)
