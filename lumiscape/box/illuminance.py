"""Illuminance at calculation points from the occlusion results (paper §2.1 eq. 1, §3 (1);
paper §3 eq. 1; Table 1 rows "illuminance").

Units: irradiance W/m^2 per channel (r, g, b; the channels of the seasonally corrected model
add up to broadband W/m^2); illuminance lux through the luminous efficacies of `seasonal.py`.
Frames: normals and directions are world unit vectors.
"""
from __future__ import annotations

import numpy as np

from lumiscape.arrays import distinct_rows
from lumiscape.sky.seasonal import EFFICACY_BEAM_LM_PER_W, EFFICACY_SKY_LM_PER_W


def sky_irradiance(box, visible, normals, chunk=2048) -> np.ndarray:
    """Sky irradiance of eq. 1 (paper §2.1): ``E = sum_i H_i C_i cos(phi_i)``, W/m^2 per channel.

    visible: (p, n) H_i in [0, 1] (fractional with supersampled coverage); normals: (p, 3)
    unit surface normals. ``C_i cos(phi_i)`` is `ReceivingBox.cosine_weights`: ``max(0, n . G_i)``
    with G_i the element's cosine moment, and for an element that the surface's plane cuts the
    light of its front sub-cells; elements behind the surface give nothing. (An element of
    which the passes draw nothing in front of the plane has the H of its nearest neighbour
    that they do draw: `coverage.ElementMap`.)
    """
    visible = np.asarray(visible, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    out = np.empty((len(normals), 3))
    for s in range(0, len(normals), chunk):
        # the weights depend on the normal alone, and the points of one flat surface share it:
        # computed once per distinct normal (the same arithmetic, so the same numbers)
        distinct, which = distinct_rows(normals[s:s + chunk])
        weights = box.cosine_weights(distinct)  # (distinct, e, c)
        out[s:s + chunk] = np.einsum("pe,pec->pc", visible[s:s + chunk], weights[which])
    return out


def open_sky_irradiance(box, normals, chunk=65536) -> np.ndarray:
    """Eq. 1 with nothing occluded (every H_i = 1): the sky irradiance (p, 3) W/m^2 per channel
    that a surface of each unit normal (p, 3) receives from the whole sky above its horizon and
    the receiver plane; the same weights as `sky_irradiance`, summed once per distinct normal."""
    normals = np.asarray(normals, dtype=np.float64)
    out = np.empty((len(normals), 3))
    for s in range(0, len(normals), chunk):
        distinct, which = distinct_rows(normals[s:s + chunk])
        total = np.empty((len(distinct), 3))
        for d in range(0, len(distinct), 2048):
            part = distinct[d:d + 2048]
            total[d:d + 2048] = box.cosine_weights(part).sum(axis=1)
        out[s:s + chunk] = total[which]
    return out


def sun_samples_ahead(box, normals) -> np.ndarray:
    """(p, k) bool: the layer-3 samples of the disc that can light a surface of each unit
    normal: in front of its plane and above the horizon (the passes discard what lies behind
    the plane, and the ground hides the rest), so that a disc that the surface's plane or
    the horizon cuts counts only its part that shines on it."""
    d = box.sun_sample_direction
    return (np.asarray(normals, float) @ d.T > 0.0) & (d[:, 2] > 0.0)[None, :]


def disc_wholly_ahead(box, normals) -> np.ndarray:
    """(p,) bool: every sample of the disc is ahead (`sun_samples_ahead`): its cone, of the
    disc's radius r about the sun's direction s, clears the plane (n . s > sin r) and the
    horizon (s_z > sin r). Samples lie within r of s, so this decides without them."""
    s = box.frame[2]
    margin = np.sin(box.sun_radius_rad) + 1e-12
    return (np.asarray(normals, float) @ s > margin) & (s[2] > margin)


def sun_visible_fraction(box, sun_visible, normals=None) -> np.ndarray:
    """Visible fraction of the sun disc per channel (p, 3) from layer 3 (paper §3 (1)).

    sun_visible: (p, k) unoccluded share of each layer-3 element inside the disc; the
    elements' weights (uniform, or limb-darkened per channel) sum to 1. normals (p, 3): the
    surfaces' unit normals; samples behind a surface's plane or below the horizon count as
    hidden (`sun_samples_ahead`). A wholly visible (hidden) disc is exactly 1 (0).
    """
    s = np.asarray(sun_visible, dtype=np.float64)
    share = np.zeros((len(s), 3))
    if not s.shape[1]:
        return share
    if normals is not None:
        normals = np.asarray(normals, float)
        cut = ~disc_wholly_ahead(box, normals)
        if cut.any():
            s = s.copy()
            s[cut] *= sun_samples_ahead(box, normals[cut])
    full, empty = s.min(axis=1) >= 1.0, s.max(axis=1) <= 0.0
    share[full] = 1.0
    mixed = np.nonzero(~(full | empty))[0]
    # an explicit sum, not a matrix product: BLAS may round a row differently depending on
    # how many rows share the call, and a point must not depend on its batch
    for a in range(0, len(mixed), 1024):
        rows = mixed[a:a + 1024]
        share[rows] = np.clip((s[rows][:, :, None] * box.sun_weight[None]).sum(axis=1), 0.0, 1.0)
    return share


def sun_irradiance(direct_normal, sun_direction, normals, fraction) -> np.ndarray:
    """Direct irradiance (p, 3), W/m^2: the unoccluded parallel beam from the sun's centre,
    ``I_DS max(0, n . s)``, times the disc's visible fraction (the penumbra, §3 (1))."""
    cos_i = np.clip(np.asarray(normals, float) @ np.asarray(sun_direction, float), 0.0, None)
    return fraction * cos_i[:, None] * np.asarray(direct_normal, float)[None, :]


def illuminance_lux(E_sky, E_sun) -> np.ndarray:
    """Illuminance (lux) from broadband sky and sun irradiance (W/m^2), Littlefair (1985) efficacies."""
    return EFFICACY_SKY_LM_PER_W * np.asarray(E_sky) + EFFICACY_BEAM_LM_PER_W * np.asarray(E_sun)
