"""Only the effects a scene calls for (SPEC §8): decisions, reasons, exactness of the skips."""
from pathlib import Path

import numpy as np
import pytest

from lumiscape.scene.camera import Camera
from lumiscape.errors import InputError
from lumiscape.render.options import options_from_config
from lumiscape.render.pipeline import render
from lumiscape.scene.loader import build_scene

pytestmark = pytest.mark.gl
CAMERA = {"position": [-30.0, -40.0, 20.0], "look_at": [0.0, 0.0, 2.0], "width": 24, "height": 18}


def scene(time="2026-06-21T12:00:00+09:00", specular=0.0):
    cfg = {"site": {"latitude": 35.0, "longitude": 135.0, "time": time}, "atmosphere": {"P": 0.75},
           "material": [{"name": "m", "diffuse": [0.5, 0.5, 0.5], "specular": specular, "shininess": 40}],
           "object": [{"primitive": "plane", "size": [80, 80], "material": "m"},
                      {"primitive": "box", "size": [6, 6, 8], "translate": [0, 0, 4], "material": "m"}]}
    return build_scene(cfg, Path("/tmp/effects.toml"))


def run(gl, sc, **render_cfg):
    box, options = options_from_config(render_cfg)
    return render(gl, sc, Camera.from_config(CAMERA), box, options)


def test_diffuse_scene_skips_specular_exactly(gl):
    sc = scene()
    auto = run(gl, sc)
    assert auto.stats["effects"]["specular"] == {"ran": False, "reason": "every visible material is purely diffuse"}
    forced = run(gl, sc, effects={"specular": True})
    assert forced.stats["effects"]["specular"]["ran"] and "forced on" in forced.stats["effects"]["specular"]["reason"]
    assert np.array_equal(auto.radiance, forced.radiance)
    shiny = run(gl, scene(specular=0.5))
    assert shiny.stats["effects"]["specular"]["ran"]
    assert shiny.radiance.sum() > auto.radiance.sum()


def test_night_skips_the_sun_exactly(gl):
    sc = scene(time="2026-06-21T20:30:00+09:00")
    auto = run(gl, sc)
    decision = auto.stats["effects"]["direct_light"]
    assert decision["ran"] is False and decision["reason"].startswith("sun below the horizon")
    assert auto.stats["counts"]["sun_tiles"] == 0 and auto.E_sun.max() == 0.0
    forced = run(gl, sc, effects={"direct_light": True})
    assert forced.stats["counts"]["sun_tiles"] > 0
    assert np.array_equal(auto.radiance, forced.radiance)


def test_forcing_off_changes_the_result_as_documented(gl):
    sc = scene()
    auto = run(gl, sc)
    no_sun = run(gl, sc, effects={"direct_light": False})
    assert no_sun.E_sun.max() == 0.0 and auto.E_sun.max() > 0
    open_sky = run(gl, sc, effects={"sky_occlusion": False})
    assert open_sky.stats["counts"]["sky_tiles"] == 0
    assert open_sky.E_sky.max() >= auto.E_sky.max()


def test_standard_sky_reports_no_seasonal_correction(gl):
    cfg = {"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"},
           "atmosphere": {"model": "uniform", "zenith_radiance": 1.0},
           "object": [{"primitive": "box", "size": [2, 2, 2]}]}
    res = run(gl, build_scene(cfg, Path("/tmp/u.toml")))
    assert res.stats["effects"]["seasonal_correction"]["ran"] is False
    assert res.stats["effects"]["direct_light"]["reason"] == "the sky model has no direct sun"


@pytest.mark.parametrize("bad", [{"effects": {"glare": True}}, {"effects": {"specular": "sometimes"}},
                                 {"effects": {"seasonal_correction": False}}, {"effects": True}])
def test_bad_effect_flags(bad):
    with pytest.raises(InputError, match="render.effects"):
        options_from_config(bad)
