"""The scene's [atmosphere] table, checked as a whole when the scene is loaded (so that its
errors name the scene file, not a later step): the sky model's settings and the monthly
atmospheric transmittance P (paper §5)."""
from __future__ import annotations

from lumiscape.sky.seasonal import resolve_transmittance
from lumiscape.sky.skymodels import sky_model_settings


def check_atmosphere(scene):
    """Raise an InputError naming the key if `scene`'s [atmosphere] table cannot be used."""
    atmosphere = scene.section("atmosphere")
    sky_model_settings(atmosphere)
    if "P" in atmosphere or "monthly_P" in atmosphere:
        resolve_transmittance(atmosphere, scene.latitude, scene.longitude, scene.time.month)
