"""Sparse calculation points with interpolation that refines where it must (issue: accuracy).

With ``render.point_stride = s`` the occlusion passes run at every s-th pixel in each direction
("anchors"). Every other visible pixel inside a cell of four anchors is interpolated
bilinearly from them when the cell is uniform; ``render.interpolation`` picks the rule:

``strict`` (the default):
- all four anchors see geometry, lie on the same object, and their normals agree with the
  pixel's within 2 deg (so the cell spans no edge or crease);
- their sun visible fractions are all 1 or all 0 (no shadow edge crosses the cell);
- their total irradiance agrees within 5% of the largest (no sky-light gradient to miss).

``loose`` (the draft preset): the anchors may lie on other objects, normals may differ from
the pixel's by up to 30 deg and totals by 20%; shadow edges are still refined.

Either way the sun's term of an interpolated pixel is recomputed with its own normal from the
interpolated visible fraction (exactly 0 or 1 in a uniform cell), so it is exact across
creases; only the skylight is interpolated. Every other pixel is refined: computed by the
passes like an anchor. The rules are conservative for shadow edges a cell's corners can see,
and their error is measured by benchmarks/accuracy.py like any other setting. Units follow
`render.points.PointLighting`.
"""
from __future__ import annotations

import numpy as np

#: rule -> (same object required, largest normal angle deg, irradiance tolerance)
RULES = {"strict": (True, 2.0, 0.05), "loose": (False, 30.0, 0.20)}
INTERPOLATION_RULES = tuple(RULES)


def refinement_mask(anchor_ok, same_object, normal_cos, fractions, totals, rule="strict"):
    """(n,) bool: which in-cell pixels may be interpolated (see the module docstring).

    anchor_ok, same_object: (n,) bool; normal_cos: (n, 4) cosines between the pixel's normal and
    its anchors'; fractions, totals: (n, 4) the anchors' sun fractions and E_total sums.
    """
    need_same, angle, tolerance = RULES[rule]
    shadow_uniform = np.all(fractions >= 1.0, axis=1) | np.all(fractions <= 0.0, axis=1)
    spread = totals.max(axis=1) - totals.min(axis=1)
    smooth = spread <= tolerance * np.maximum(totals.max(axis=1), 1e-30)
    same = same_object if need_same else True
    return anchor_ok & same & np.all(normal_cos >= np.cos(np.radians(angle)), axis=1) & shadow_uniform & smooth


def sparse_lighting(vis, camera, stride, lighting, scene, sun_term=None, rule="strict"):
    """PointLighting for every visible point of `vis` from anchors every `stride` pixels.

    lighting(indices) -> (PointLighting, candidates) lights the given visible points.
    sun_term(indices, fraction (m,)) -> (E_sun (m, 3), fraction (m,)): the direct irradiance
    of those points with their own normals, and the fraction with 0 where a face is turned
    from the sun (None: the sun's term is interpolated too).
    """
    from lumiscape.render.points import PointLighting

    height, width = camera.height, camera.width
    point_of_pixel = np.full(height * width, -1, np.int64)
    point_of_pixel[vis.pixels] = np.arange(len(vis.pixels))
    rows, cols = np.divmod(vis.pixels, width)
    is_anchor = (rows % stride == 0) & (cols % stride == 0)
    # anchor grid includes the last row/column so that every pixel lies inside a cell
    anchor_rows = np.unique(np.r_[np.arange(0, height, stride), height - 1])
    anchor_cols = np.unique(np.r_[np.arange(0, width, stride), width - 1])
    is_anchor |= np.isin(rows, anchor_rows[-1:]) & np.isin(cols, anchor_cols) | \
        np.isin(cols, anchor_cols[-1:]) & np.isin(rows, anchor_rows)
    anchors = np.nonzero(is_anchor)[0]
    lit_a, candidates = lighting(anchors)
    n = len(vis.pixels)
    E_sky = np.zeros((n, 3))
    E_sun = np.zeros((n, 3))
    frac = np.zeros(n)
    spec = None if lit_a.sky_spec is None else np.zeros((n, 3))
    E_sky[anchors], E_sun[anchors], frac[anchors] = lit_a.E_sky, lit_a.E_sun, lit_a.sun_fraction
    if spec is not None:
        spec[anchors] = lit_a.sky_spec
    rest = np.nonzero(~is_anchor)[0]
    r, c = rows[rest], cols[rest]
    i0 = np.searchsorted(anchor_rows, r, side="right") - 1
    j0 = np.searchsorted(anchor_cols, c, side="right") - 1
    r0, r1 = anchor_rows[i0], anchor_rows[np.minimum(i0 + 1, len(anchor_rows) - 1)]
    c0, c1 = anchor_cols[j0], anchor_cols[np.minimum(j0 + 1, len(anchor_cols) - 1)]
    corner_pix = np.stack([r0 * width + c0, r0 * width + c1, r1 * width + c0, r1 * width + c1], axis=1)
    corner_pt = point_of_pixel[corner_pix]
    ok = np.all(corner_pt >= 0, axis=1)
    safe = np.where(corner_pt >= 0, corner_pt, 0)
    obj = scene.triangle_object[vis.primitive.ravel()[vis.pixels]]
    same = np.all(obj[safe] == obj[rest][:, None], axis=1)
    ncos = np.einsum("nk,nck->nc", vis.normals[rest], vis.normals[safe])
    totals = (E_sky[safe] + E_sun[safe]).sum(axis=2)
    interp = refinement_mask(ok, same, ncos, frac[safe], totals, rule)
    # bilinear weights inside the cell
    ty = np.where(r1 > r0, (r - r0) / np.maximum(r1 - r0, 1), 0.0)
    tx = np.where(c1 > c0, (c - c0) / np.maximum(c1 - c0, 1), 0.0)
    w = np.stack([(1 - ty) * (1 - tx), (1 - ty) * tx, ty * (1 - tx), ty * tx], axis=1)
    idx, wi, ci = rest[interp], w[interp], safe[interp]
    E_sky[idx] = np.einsum("nc,nck->nk", wi, E_sky[ci])
    E_sun[idx] = np.einsum("nc,nck->nk", wi, E_sun[ci])
    frac[idx] = np.einsum("nc,nc->n", wi, frac[ci])
    if sun_term is not None and len(idx):
        E_sun[idx], frac[idx] = sun_term(idx, frac[idx])
    if spec is not None:
        spec[idx] = np.einsum("nc,nck->nk", wi, spec[ci])
    refine = rest[~interp]
    counts = dict(lit_a.counts)
    if len(refine):
        lit_r, _ = lighting(refine)
        E_sky[refine], E_sun[refine], frac[refine] = lit_r.E_sky, lit_r.E_sun, lit_r.sun_fraction
        if spec is not None:
            spec[refine] = lit_r.sky_spec
        for key, value in lit_r.counts.items():
            if isinstance(value, (int, float)) and key in counts and key != "polygons":
                counts[key] += value
    counts.update({"anchor_points": int(len(anchors)), "interpolated_points": int(len(idx)),
                   "refined_points": int(len(refine))})
    return PointLighting(E_sky, E_sun, frac, spec, counts), candidates
