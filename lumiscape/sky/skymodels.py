"""Sky models and their registry (paper §2.2, §5; the scene key `[atmosphere] model`).

Every model answers the same two questions for one sun position:
``radiance(directions) -> (n, 3)`` in W m^-2 sr^-1 per channel (r, g, b) toward world
directions (0 below the horizon), and ``direct_normal() -> (3,)`` in W m^-2 per channel.

- ``single-scattering``: the physical clear sky of `atmosphere.py`; its sun/sky energies are
  later matched to the site's monthly transmittance (`seasonal.py`, paper §5).
- ``uniform``: constant radiance L; horizontal irradiance pi L.
- ``cie-overcast``: Moon & Spencer (1942), CIE traditional overcast sky,
  L(Z) = L_z (1 + 2 cos Z) / 3; horizontal irradiance 7 pi L_z / 9.
- ``cie-general``: CIE Standard General Sky, ISO 15469:2004 / CIE S 011/E:2003, types 1-15,
  L/L_z = phi(Z) f(chi) / (phi(0) f(Z_s)).
- ``perez``: the Perez all-weather sky (Perez, Seals and Michalsky 1993; `perez.py`) of one
  hour's measured irradiance: ``horizontal_irradiance`` is the diffuse horizontal irradiance
  (DHI), ``direct_normal_Wm2`` the direct normal irradiance (DNI), which also shapes the sky.

The standard skies are luminance distributions without colour: lumiscape gives them a
neutral colour, each channel carrying one third of the broadband radiance, so that the three
channels add up to the broadband value (W m^-2 sr^-1). They have no direct sun unless the
scene gives ``direct_normal_Wm2``; their energies are fixed by the scene (``zenith_radiance``
or ``horizontal_irradiance``), so the seasonal correction does not apply to them.
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from lumiscape.sky.atmosphere import AtmosphereParameters, SingleScatteringSky
from lumiscape.errors import InputError, require_range

#: CIE Standard General Sky parameters (a, b, c, d, e) by type (ISO 15469:2004, Table 1).
CIE_GENERAL_PARAMETERS = {
    1: (4.0, -0.70, 0, -1.0, 0.00), 2: (4.0, -0.70, 2, -1.5, 0.15),
    3: (1.1, -0.80, 0, -1.0, 0.00), 4: (1.1, -0.80, 2, -1.5, 0.15),
    5: (0.0, -1.00, 0, -1.0, 0.00), 6: (0.0, -1.00, 2, -1.5, 0.15),
    7: (0.0, -1.00, 5, -2.5, 0.30), 8: (0.0, -1.00, 10, -3.0, 0.45),
    9: (-1.0, -0.55, 2, -1.5, 0.15), 10: (-1.0, -0.55, 5, -2.5, 0.30),
    11: (-1.0, -0.55, 10, -3.0, 0.45), 12: (-1.0, -0.32, 10, -3.0, 0.45),
    13: (-1.0, -0.32, 16, -3.0, 0.30), 14: (-1.0, -0.15, 16, -3.0, 0.30),
    15: (-1.0, -0.15, 24, -2.8, 0.15),
}


def cie_gradation(zenith, a, b):
    """Gradation function phi(Z) = 1 + a exp(b / cos Z); phi(pi/2) = 1 (ISO 15469)."""
    cos_z = np.cos(zenith)
    with np.errstate(divide="ignore", over="ignore"):
        expo = np.where(cos_z > 1e-9, np.exp(b / np.maximum(cos_z, 1e-9)), 0.0)
    return 1.0 + a * expo


def cie_indicatrix(chi, c, d, e):
    """Scattering indicatrix f(chi) = 1 + c (exp(d chi) - exp(d pi/2)) + e cos^2 chi (ISO 15469)."""
    return 1.0 + c * (np.exp(d * chi) - np.exp(d * np.pi / 2.0)) + e * np.cos(chi) ** 2


def cie_general_relative_luminance(zenith, chi, sun_zenith, sky_type):
    """L / L_z of the CIE Standard General Sky of `sky_type` (1-15); angles in radians."""
    a, b, c, d, e = CIE_GENERAL_PARAMETERS[sky_type]
    return (cie_gradation(zenith, a, b) * cie_indicatrix(chi, c, d, e)
            / (cie_gradation(0.0, a, b) * cie_indicatrix(sun_zenith, c, d, e)))


class _StandardSky(ABC):
    """A broadband luminance distribution, scaled and given a neutral colour."""

    physical = False
    name = "standard"

    def __init__(self, sun_direction, scale_key, scale_value, direct_normal_Wm2=0.0):
        self.sun_direction = np.asarray(sun_direction, dtype=float)
        self.sun_direction /= np.linalg.norm(self.sun_direction)
        self._direct = float(direct_normal_Wm2)
        zenith_rel = float(self.relative(np.array([[0.0, 0.0, 1.0]]))[0])
        if scale_key == "zenith_radiance":
            self.zenith_radiance = float(scale_value)
        else:  # horizontal_irradiance: divide by the distribution's own horizontal integral
            self.zenith_radiance = float(scale_value) / self.horizontal_integral_relative() * zenith_rel
        self._scale = self.zenith_radiance / zenith_rel

    @abstractmethod
    def relative(self, d):
        """Radiance relative to the zenith's, for unit directions d (n, 3)."""

    def horizontal_integral_relative(self, n=720):
        """integral of relative(d) cos(Z) d(omega) over the sky by a midpoint rule in (Z, phi)."""
        zen = (np.arange(n // 2) + 0.5) * (0.5 * np.pi / (n // 2))
        phi = (np.arange(n) + 0.5) * (2 * np.pi / n)
        Z, F = np.meshgrid(zen, phi, indexing="ij")
        d = np.stack([np.sin(Z) * np.sin(F), np.sin(Z) * np.cos(F), np.cos(Z)], -1).reshape(-1, 3)
        w = (np.cos(Z) * np.sin(Z)).ravel() * (0.5 * np.pi / (n // 2)) * (2 * np.pi / n)
        return float((self.relative(d) * w).sum())

    def broadband_radiance(self, directions):
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.where(d[:, 2] >= 0.0, self._scale * self.relative(d), 0.0)

    def radiance(self, directions):
        return np.repeat(self.broadband_radiance(directions)[:, None] / 3.0, 3, axis=1)

    def direct_normal(self):
        return np.full(3, self._direct / 3.0) if self.sun_direction[2] > 0 else np.zeros(3)


class UniformSky(_StandardSky):
    """Constant radiance L over the sky; horizontal irradiance pi L."""

    name = "uniform"

    def relative(self, d):
        return np.ones(len(d))


class CIEOvercastSky(_StandardSky):
    """Moon & Spencer overcast sky, L(Z) = L_z (1 + 2 cos Z) / 3."""

    name = "cie-overcast"

    def relative(self, d):
        return (1.0 + 2.0 * np.clip(d[:, 2], 0.0, 1.0)) / 3.0


class CIEGeneralSky(_StandardSky):
    """CIE Standard General Sky of one type, 1-15 (ISO 15469:2004)."""

    name = "cie-general"

    def __init__(self, sun_direction, sky_type, scale_key, scale_value, direct_normal_Wm2=0.0):
        self.sky_type = int(sky_type)
        super().__init__(sun_direction, scale_key, scale_value, direct_normal_Wm2)

    def relative(self, d):
        zen = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
        sun_zen = np.arccos(np.clip(self.sun_direction[2], -1.0, 1.0))
        chi = np.arccos(np.clip(d @ self.sun_direction, -1.0, 1.0))
        return cie_general_relative_luminance(zen, chi, sun_zen, self.sky_type)


class PerezSky(_StandardSky):
    """The Perez all-weather sky of one hour (`perez.py`), scaled to its DHI."""

    name = "perez"

    def __init__(self, sun, dhi, direct_normal_Wm2=0.0):
        from lumiscape.sky import perez

        self._sun_model = perez.model_sun_direction(sun.altitude_deg, sun.azimuth_deg)
        self._params = perez.perez_parameters(direct_normal_Wm2, dhi, sun.altitude_deg, sun.distance_au)
        super().__init__(sun.direction, "horizontal_irradiance", dhi, direct_normal_Wm2)

    def relative(self, d):
        from lumiscape.sky import perez

        return perez.relative_luminance(d, self._sun_model, self._params)[0]  # the base class scales it


class PhysicalSky:
    """Adapter giving the single-scattering sky the common model interface."""

    physical = True
    name = "single-scattering"

    def __init__(self, sun, elevation_m, params: AtmosphereParameters):
        self.sun_direction = sun.direction
        self.model = SingleScatteringSky(sun.direction, sun.distance_au, elevation_m, params)

    def radiance(self, directions):
        return self.model.radiance(directions)

    def direct_normal(self):
        return self.model.direct_normal()

    @property
    def extraterrestrial(self):
        return self.model.extraterrestrial


SKY_MODELS = ("single-scattering", "uniform", "cie-overcast", "cie-general", "perez")


PHYSICAL_KEYS = ("wavelengths_nm", "band_irradiance_Wm2", "aerosol_scattering", "aerosol_single_scattering_albedo",
                 "aerosol_asymmetry", "rayleigh_scale_height_m", "aerosol_scale_height_m")


def sky_model_settings(config: dict):
    """(model name, settings dict) from the scene's ``[atmosphere]`` table, every given key
    checked whichever model it belongs to (an InputError names the key, the value and what is
    allowed): for the physical sky an `AtmosphereParameters`, for the standard skies the
    scale key and value, the direct normal irradiance and the CIE type."""
    name = config.get("model", "single-scattering")
    if not isinstance(name, str) or name not in SKY_MODELS:
        raise InputError(f"atmosphere.model = {name!r}: expected one of {', '.join(SKY_MODELS)}")
    keys = {k: config[k] for k in PHYSICAL_KEYS if k in config}
    for k in ("wavelengths_nm", "band_irradiance_Wm2"):
        if k in keys:
            if not isinstance(keys[k], (list, tuple)) or len(keys[k]) != 3:
                raise InputError(f"atmosphere.{k} = {keys[k]!r}: expected a list of three numbers (r, g, b)")
            keys[k] = tuple(float(require_range(f"atmosphere.{k}", v)) for v in keys[k])
    for k in PHYSICAL_KEYS[2:]:
        if k in keys:
            keys[k] = require_range(f"atmosphere.{k}", keys[k])
    params = AtmosphereParameters(**keys)
    for k in ("zenith_radiance", "horizontal_irradiance"):
        if k in config:
            require_range(f"atmosphere.{k}", config[k], 0.0, 1e5)
    direct = require_range("atmosphere.direct_normal_Wm2", config.get("direct_normal_Wm2", 0.0), 0.0, 2000.0)
    sky_type = require_range("atmosphere.type", config.get("type", 12), 1, 15, integer=True)
    if "seasonal_correction" in config and not isinstance(config["seasonal_correction"], bool):
        raise InputError(f"atmosphere.seasonal_correction = {config['seasonal_correction']!r}: expected true or false")
    if name == "single-scattering":
        return name, {"params": params}
    has_z, has_h = "zenith_radiance" in config, "horizontal_irradiance" in config
    if has_z == has_h:
        raise InputError(f"atmosphere: model {name!r} needs exactly one of zenith_radiance or horizontal_irradiance")
    key = "zenith_radiance" if has_z else "horizontal_irradiance"
    if name == "perez" and key != "horizontal_irradiance":  # the hour's DHI shapes the sky, not only its scale
        raise InputError("atmosphere: model 'perez' needs horizontal_irradiance (the hour's diffuse horizontal "
                         "irradiance, W/m^2), not zenith_radiance")
    return name, {"key": key, "value": float(config[key]), "direct": direct, "type": sky_type}


def make_sky_model(config: dict, sun, elevation_m=0.0):
    """Build the sky model named by ``config['model']`` (the scene's ``[atmosphere]`` table).

    `sun` is a `SunPosition`. Keys are validated (`sky_model_settings`).
    """
    name, s = sky_model_settings(config)
    if name == "single-scattering":
        return PhysicalSky(sun, elevation_m, s["params"])
    if name == "uniform":
        return UniformSky(sun.direction, s["key"], s["value"], s["direct"])
    if name == "cie-overcast":
        return CIEOvercastSky(sun.direction, s["key"], s["value"], s["direct"])
    if name == "perez":
        return PerezSky(sun, s["value"], s["direct"])
    return CIEGeneralSky(sun.direction, s["type"], s["key"], s["value"], s["direct"])
