"""The same view at the same sun altitude on several dates (paper §5-§6, Figs. 6-7).

For each date the time of day at which the sun reaches the reference altitude is solved for
(NREL SPA, `sun.time_of_altitude`), and the month's transmittance P is used. The paper turns
the view and the scene about the vertical so that the angle between the view and the sun is
the same on every date; the sky is symmetric about the sun's vertical plane and depends on the
sun's altitude only, so turning everything by the change of azimuth is the same as keeping
the sun at the reference azimuth: that is what is done here (geometry and camera untouched).

Outputs: one image per date (one exposure for all, the reference date's, so that brightness
differences show), a side-by-side sheet labelled with date, time, altitude and P, and the
sampled colours at marked points in sun and in shade (Fig. 7).
"""
from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

import numpy as np

from lumiscape.errors import InputError
from lumiscape.box.lighting import build_illumination
from lumiscape.output import display_image
from lumiscape.render.pipeline import render
from lumiscape.sky.sun import SunPosition, solar_position, time_of_altitude

@dataclass
class SeasonFrame:
    date: dt.date
    time: dt.datetime
    altitude_deg: float
    azimuth_deg: float
    P: float
    result: object


def season_frames(gl, scene, camera, box, options, dates, morning=True, quiet=True):
    """Render the scene at the reference altitude (the scene's own time) on each date."""
    ref = solar_position(scene.latitude, scene.longitude, scene.time, scene.elevation)
    if ref.altitude_deg <= 0:
        raise InputError(f"site.time {scene.time.isoformat()}: the sun is below the horizon; no altitude to match")
    frames = []
    atmosphere = dict(scene.section("atmosphere"))
    for day in [scene.time.date()] + list(dates):
        if day == scene.time.date():
            when = scene.time
        else:
            when = time_of_altitude(scene.latitude, scene.longitude, day, ref.altitude_deg, scene.time.tzinfo,
                                    scene.elevation, morning=morning)
        actual = solar_position(scene.latitude, scene.longitude, when, scene.elevation)
        sun = SunPosition(actual.altitude_deg, ref.azimuth_deg, actual.distance_au)
        illum = build_illumination(sun, atmosphere, box, scene.latitude, scene.longitude, when.month, scene.elevation)
        result = render(gl, scene, camera, box, options, quiet=quiet, illumination=illum)
        P = illum.correction.P if illum.correction is not None else float("nan")
        frames.append(SeasonFrame(day, when, actual.altitude_deg, actual.azimuth_deg, P, result))
    return frames


def sample_points(result, count=2):
    """Pixels (row, col) in full sun and in full shade, chosen on the reference render: the
    sunlit pixels of median illuminance and the shaded ones of median sky light."""
    f, lux = result.sun_fraction, result.illuminance_lux
    H, W = f.shape
    rows, cols = np.mgrid[0:H, 0:W]
    interior = (rows > 2) & (rows < H - 3) & (cols > 2) & (cols < W - 3) & (lux > 0)
    picks = {}
    for label, mask, key in (("sun", interior & (f >= 1.0), lux), ("shade", interior & (f <= 0.0) & (result.E_sky > 0), result.E_sky)):
        idx = np.nonzero(mask.ravel())[0]
        if len(idx) == 0:
            continue
        order = idx[np.argsort(key.ravel()[idx], kind="stable")]
        for k in range(count):
            p = order[int((k + 1) * len(order) / (count + 1))]
            picks[f"{label}{k + 1}"] = divmod(int(p), W)
    return picks


def sheet(frames, picks, white):
    """Side-by-side 8-bit sheet with labels (Pillow's default font) and the sampled points
    marked."""
    from PIL import Image, ImageDraw, ImageFont

    images = [display_image(fr.result.radiance, white) for fr in frames]
    h, w = images[0].shape[:2]
    label_h = 34
    out = np.zeros((h + label_h, len(images) * (w + 6) + 6, 3))
    for k, (fr, img) in enumerate(zip(frames, images)):
        x0 = 6 + k * (w + 6)
        out[label_h:label_h + h, x0:x0 + w] = img / 255.0
        for name, (r, c) in picks.items():
            colour = (1.0, 0.9, 0.0) if name.startswith("sun") else (0.0, 0.9, 1.0)
            out[label_h + r, max(x0, x0 + c - 3):x0 + c + 4] = colour
            out[label_h + max(0, r - 3):label_h + r + 4, x0 + c] = colour
    canvas = Image.fromarray(np.round(out * 255).astype(np.uint8))
    draw, font = ImageDraw.Draw(canvas), ImageFont.load_default()
    for k, fr in enumerate(frames):
        x0 = 6 + k * (w + 6)
        draw.text((x0, 3), f"{fr.date.isoformat()} {fr.time.strftime('%H:%M')}", fill=(255, 255, 255), font=font)
        draw.text((x0, 17), f"alt {fr.altitude_deg:.2f} P {fr.P:.2f}", fill=(255, 255, 255), font=font)
    return np.asarray(canvas)


def colour_table(frames, picks, white):
    """Rows (point, date, r8, g8, b8, blue ratio, blue excess, lux) of the sampled display colours.

    blue_over_red: the linear blue/red ratio of the light falling on the point (its
    chromaticity; fixed for skylight alone); blue_excess: b8 - r8 of that light on a white
    Lambertian surface at the common exposure, how much bluer it looks whatever the material.
    """
    rows = []
    for fr in frames:
        img = display_image(fr.result.radiance, white)
        light = display_image(fr.result.irradiance_rgb / np.pi, white).astype(int)  # on white paper
        for name, (r, c) in picks.items():
            rgb = img[r, c].astype(int)
            rows.append({"point": name, "date": fr.date.isoformat(), "time": fr.time.strftime("%H:%M"),
                         "P": round(fr.P, 3), "r": int(rgb[0]), "g": int(rgb[1]), "b": int(rgb[2]),
                         "blue_over_red": float(fr.result.irradiance_rgb[r, c, 2]
                                                / max(fr.result.irradiance_rgb[r, c, 0], 1e-30)),
                         "blue_excess": int(light[r, c, 2] - light[r, c, 0]),
                         "lux": float(fr.result.illuminance_lux[r, c])})
    return rows
