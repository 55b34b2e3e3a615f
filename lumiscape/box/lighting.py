"""Sun and sky for one moment, with the box and the seasonal correction applied
(paper §2.1 (1), §5; Table 1 row "sky luminance distribution").

`Illumination` holds everything later steps need: the sun, the sky model (tabulated once per
sun position), the receiving parallelepiped with coefficients already scaled by ``s_sky``,
and the corrected direct normal irradiance per channel (``s_sun I'_DS``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.sky.atmosphere import SKY_TABLE_SIZE, SkyRadianceTable
from lumiscape.errors import InputError
from lumiscape.box.parallelepiped import BoxSettings, ReceivingBox, build_box
from lumiscape.sky.seasonal import LOW_SUN_GUARD_DEG, SeasonalCorrection, resolve_transmittance, seasonal_factors
from lumiscape.sky.skymodels import make_sky_model
from lumiscape.sky.sun import SunPosition


@dataclass
class Illumination:
    """Sun and sky of one moment. Radiances W m^-2 sr^-1, irradiances W m^-2, per channel.

    box: coefficients C and G already multiplied by ``sky_scale``; direct_normal: the sun's
    corrected direct normal irradiance (3,) (zero with the sun down); model_direct_normal and
    model_sky_horizontal: the model's own values before correction (eqs. 5, 6).
    """

    sun: SunPosition
    model: object
    radiance_table: object
    box: ReceivingBox
    direct_normal: np.ndarray
    sky_scale: float
    sun_scale: float
    correction: SeasonalCorrection | None
    model_direct_normal: np.ndarray
    model_sky_horizontal: np.ndarray

    def sky_radiance(self, directions) -> np.ndarray:
        """Corrected sky radiance (n, 3) toward world directions (0 below the horizon)."""
        return self.sky_scale * self.radiance_table.radiance(directions)

    @property
    def sun_up(self) -> bool:
        return bool(self.direct_normal.sum() > 0.0)

    def horizontal_global(self) -> float:
        """Unoccluded horizontal global irradiance, broadband W/m^2 (corrected)."""
        sky = float(self.box.horizontal_sky_irradiance().sum())
        return sky + float(self.direct_normal.sum()) * max(0.0, float(self.sun.direction[2]))


def _radiance_source(model, sun, size=SKY_TABLE_SIZE):
    if getattr(model, "physical", False):
        return SkyRadianceTable(model, sun.direction, size, size)
    return model  # analytic standard skies are cheap to evaluate directly


def _model_sums(sun, atmosphere, elevation, settings):
    model = make_sky_model(atmosphere, sun, elevation)
    table = _radiance_source(model, sun, settings.sky_table)
    box = build_box(settings, sun, table.radiance)
    return model, table, box, model.direct_normal(), box.horizontal_sky_irradiance()


def build_illumination(sun: SunPosition, atmosphere: dict, box_settings: BoxSettings, latitude, longitude,
                       month: int, elevation=0.0, correct: bool | None = None) -> Illumination:
    """Sun, sky, box and correction for one moment.

    atmosphere: the scene's ``[atmosphere]`` table. correct: apply the seasonal correction
    (default: for physical skies only, unless ``seasonal_correction = false``).
    """
    model, table, box, direct, sky_h = _model_sums(sun, atmosphere, elevation, box_settings)
    if correct is None:
        correct = bool(atmosphere.get("seasonal_correction", True))
        if not isinstance(atmosphere.get("seasonal_correction", True), bool):
            raise InputError(f"atmosphere.seasonal_correction = {atmosphere['seasonal_correction']!r}: expected true or false")
    correct = correct and getattr(model, "physical", False)
    correction = None
    s_sun = s_sky = 1.0
    if correct:
        P, source = resolve_transmittance(atmosphere, latitude, longitude, month)
        guard = None
        if 0.0 < sun.altitude_deg < LOW_SUN_GUARD_DEG:
            low = SunPosition(LOW_SUN_GUARD_DEG, sun.azimuth_deg, sun.distance_au)
            *_, g_direct, g_sky = _model_sums(low, atmosphere, elevation, box_settings)
            guard = (float(g_direct.sum()), float(g_sky.sum()))
        correction = seasonal_factors(P, source, sun.altitude_deg, sun.distance_au,
                                      float(direct.sum()), float(sky_h.sum()), guard)
        if correction.s_sun is not None:
            s_sun, s_sky = correction.s_sun, correction.s_sky
    if sun.altitude_deg <= 0.0:
        s_sun = 0.0  # no sun terms below the horizon (an effect the scene does not call for); the twilight sky stays uncorrected
    box.C = box.C * s_sky
    box.G = box.G * s_sky
    box.subcell_G = box.subcell_G * s_sky
    return Illumination(sun, model, table, box, s_sun * np.asarray(direct, float), s_sky, s_sun,
                        correction, np.asarray(direct, float), np.asarray(sky_h, float))



#: The sky grid of the boxes that only carry the sun: the layer-3 passes and their culling use
#: layer 3 alone, whatever the faces' grid (the smallest keeps building them cheap).
SUN_ONLY_GRID = {"N1": 3, "Nc": 1, "N2": 1, "subcells": 1, "side_rule": "uniform"}


def sun_only_illumination(box_settings: BoxSettings, altitude_deg, azimuth_deg, distance_au) -> Illumination:
    """An Illumination that carries only the geometry of one sun position (a unit sun, no sky:
    the box's coefficients are zero, on the smallest sky grid, with `box_settings`' layer 3):
    the layer-3 passes and their culling need no more. Angles in degrees, distance in au."""
    from dataclasses import replace

    sun = SunPosition(float(altitude_deg), float(azimuth_deg), float(distance_au))
    box = build_box(replace(box_settings, **SUN_ONLY_GRID), sun, None)
    unit = np.full(3, 1.0 / 3.0)
    return Illumination(sun, None, None, box, unit, 1.0, 1.0, None, unit, np.zeros(3))
