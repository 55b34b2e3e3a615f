"""Shading: radiance toward the camera from the illuminance at each point (paper §3,
§6). No interreflection (§2.2 (1)).

Materials are Lambertian (diffuse reflectance rho per channel) plus a normalised Phong lobe
``f_s = ks (m + 2) / (2 pi) max(0, r . l)^m`` around the mirror direction r of the view
(Lewis 1994, "Making shaders more physically plausible"). Skylight contributes to both terms
through the unoccluded box elements (layer 2 resolves the bright region around the sun, §6);
the sun contributes through its corrected beam times its visible fraction (§3 (1)).
Units: radiance W m^-2 sr^-1 per channel; directions are world unit vectors.
"""
from __future__ import annotations

import numpy as np

from lumiscape.arrays import distinct_rows


def reflect(view_to_camera, normals):
    """Mirror directions r = 2 (n . o) n - o of the unit directions o toward the camera."""
    o = np.asarray(view_to_camera, float)
    n = np.asarray(normals, float)
    return 2.0 * np.einsum("ij,ij->i", n, o)[:, None] * n - o


def phong_lobe(cos_angle, shininess):
    """Normalised Phong lobe (m + 2) / (2 pi) max(0, cos)^m, sr^-1."""
    m = np.asarray(shininess, float)
    return (m + 2.0) / (2.0 * np.pi) * np.clip(cos_angle, 0.0, None) ** m


def sky_specular(box, visible, normals, mirror, shininess, chunk=1024):
    """Specular sky irradiance per channel (p, 3): sum_i H_i lobe(r . d_i) max(0, n . G_i),
    W m^-2 sr^-1 before ks. visible (p, n) H_i; mirror (p, 3) unit mirror directions."""
    out = np.empty((len(normals), 3))
    for s in range(0, len(normals), chunk):
        sl = slice(s, s + chunk)
        cosw = box.cosine_weights(normals[sl])
        lobe = phong_lobe(mirror[sl] @ box.direction.T, shininess[sl, None])
        out[sl] = np.einsum("pe,pec->pc", visible[sl] * lobe, cosw)
    return out


def open_sky_specular(box, normals, mirror, shininess, chunk=4096):
    """`sky_specular` with nothing occluded (every H_i = 1), (p, 3) W m^-2 sr^-1 before ks.
    The cosine weights depend on the normal alone: points that share one (a flat face) take
    them once, as a matrix product with their lobes."""
    normals = np.asarray(normals, float)
    out = np.empty((len(normals), 3))
    distinct, which = distinct_rows(normals)
    order = np.argsort(which, kind="stable")
    bounds = np.searchsorted(which[order], np.arange(len(distinct) + 1))
    weights = box.cosine_weights(distinct)  # (distinct, e, 3)
    for u in range(len(distinct)):
        members = order[bounds[u]:bounds[u + 1]]
        cosw = weights[u]
        for s in range(0, len(members), chunk):
            part = members[s:s + chunk]
            out[part] = phong_lobe(mirror[part] @ box.direction.T, shininess[part, None]) @ cosw
    return out


def surface_radiance(diffuse, ks, shininess, normals, mirror, E_sky, E_sun, sun_direction, sky_spec=None):
    """Radiance toward the camera (p, 3) of lit surface points."""
    radiance = diffuse / np.pi * (E_sky + E_sun)
    if sky_spec is not None:
        radiance += ks[:, None] * sky_spec
    sun_lobe = phong_lobe(mirror @ np.asarray(sun_direction, float), shininess)
    radiance += (ks * sun_lobe)[:, None] * E_sun
    return radiance


def background_radiance(illumination, rays, ground_albedo=0.2):
    """Radiance of pixels that see no geometry (p, 3): the corrected sky model, the sun disc
    (uniform radiance I_DS / disc solid angle), and below the horizon a Lambertian ground of
    `ground_albedo` under the unoccluded sky and sun."""
    rays = np.asarray(rays, float)
    out = illumination.sky_radiance(rays)
    sun = illumination.sun
    if illumination.sun_up:
        r = sun.angular_radius
        disc = 2.0 * np.pi * (1.0 - np.cos(r))
        inside = rays @ sun.direction >= np.cos(r)
        out[inside] += illumination.direct_normal / disc
    below = rays[:, 2] < 0.0
    if below.any():
        E = illumination.box.horizontal_sky_irradiance()
        E = E + illumination.direct_normal * max(0.0, float(sun.direction[2]))
        out[below] = ground_albedo / np.pi * E
    return out
