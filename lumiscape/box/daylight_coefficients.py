"""Daylight coefficients: eq. 1 (paper §2.1) split into what depends on the scene and what
depends on the hour's sky, so that a year of skies costs one set of occlusion passes.

Eq. 1 is ``E = sum_i H_i C_i cos(phi_i)``. With the receiving box held at one orientation
for every hour (a box of the zenith "sun": w up, faces vertical and horizontal), H_i is the
same for every hour, and

    E(hour) = sum_i D_i L_i(hour),   D_i = H_i W_i(n)

where W_i(n) is the exact cosine-weighted solid angle of element i's part above the horizon
and in front of the receiver's plane, ``integral of max(0, n . d) d(omega)`` (sr; from the
element's m x m sub-cells clipped twice, `spherical.clip_polygons_above`), and L_i(hour) the
sky's mean radiance over the element (W m^-2 sr^-1; the solid-angle mean of its sub-cells).
D is the *daylight coefficient* matrix of Tregenza and Waters (1983), here over the box's
elements. An element that the receiver's plane cuts counts only its front part (the passes
draw nothing behind the plane, so its H_i is its front part's too, up to the element's own
coverage pattern).

Error sources (measured in docs/method.md): the per-element mean radiance stands for the
radiance across a partly occluded element (the Perez sky's circumsolar peak is the only
steep part; the sun-oriented box refines it, this one does not), and H_i from a box whose
orientation no longer follows the sun. Units: sr, W m^-2 sr^-1, W m^-2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.arrays import distinct_rows
from lumiscape.box.parallelepiped import UP, BoxSettings, ReceivingBox, build_box
from lumiscape.box.spherical import clip_polygons_above, polygon_moment, polygon_solid_angle
from lumiscape.sky.sun import SunPosition

#: The fixed box's orientation: its sun at the zenith (azimuth 180 deg puts the box's u, v
#: axes on east-west and north-south, so south, north, east and west facades are parallel to
#: faces and cut no element of the side faces).
FIXED_SUN = SunPosition(90.0, 180.0, 1.0)


@dataclass
class SkyElements:
    """The fixed-orientation box and its elements' sub-cells (world frame).

    box: the `ReceivingBox` (built for a uniform sky of radiance 1 per channel, so its C is the
    clipped solid angle); corners (n, 4, 3): each element's quad on the box (from its centre);
    polygons (n, s, 8, 3): its s = m^2 sub-cells clipped to the horizon; omega (n, s) their
    solid angles (sr), moment (n, s, 3) their cosine moments (sr), direction (n, s, 3) their
    mean directions (unit; up for cells wholly below), sky (n,) bool: elements with sky above
    the horizon.
    """

    box: ReceivingBox
    corners: np.ndarray
    polygons: np.ndarray
    omega: np.ndarray
    moment: np.ndarray
    direction: np.ndarray
    sky: np.ndarray

    @property
    def n_elements(self) -> int:
        return len(self.omega)

    @property
    def open_subcells(self) -> np.ndarray:
        """(n * s,) bool: the sub-cells with sky above the horizon (omega > 0), flat, element by
        element; the others weigh nothing in `mean_radiance`."""
        return self.omega.reshape(-1) > 0.0

    def mean_radiance(self, radiance_of_open_subcells) -> np.ndarray:
        """(h, n) each element's solid-angle mean radiance from (h, k) radiances toward the
        `direction`s of the k `open_subcells` (half of the box lies below the horizon and weighs
        nothing); 0 for elements with no sky."""
        open_ = self.open_subcells
        k = int(open_.sum())
        rad = np.asarray(radiance_of_open_subcells, float).reshape(-1, k)
        out = np.zeros((len(rad), self.n_elements))
        if not k:
            return out
        counts = open_.reshape(self.omega.shape).sum(axis=1)  # open sub-cells per element
        with_sky = counts > 0
        share = self.omega.reshape(-1)[open_] / np.repeat(self.omega.sum(axis=1), counts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[with_sky]
        out[:, with_sky] = np.add.reduceat(rad * share, starts, axis=1)
        return out


def fixed_box(settings: BoxSettings) -> SkyElements:
    """The box of `FIXED_SUN` with `settings`' grid (side faces of uniform density: no sky is
    known in advance) and its elements' sub-cells."""
    from dataclasses import replace

    settings = replace(settings, side_rule="uniform")
    box = build_box(settings, FIXED_SUN, lambda d: np.ones((len(d), 3)))
    m = settings.subcells
    f = np.linspace(0.0, 1.0, m + 1)
    n = len(box.C)
    all_quads = np.zeros((n, m * m, 4, 3))
    corners = np.zeros((n, 4, 3))
    for index, vol in enumerate(box.volumes[:-1]):  # not layer 3 (the sun's)
        sel = np.nonzero(box.volume_index == index)[0]
        if not len(sel):
            continue
        xs, ys = vol.cell_edges()
        i, j = box.cell_i[sel], box.cell_j[sel]
        corners[sel] = np.stack([vol.point(xs[i], ys[j]), vol.point(xs[i + 1], ys[j]),
                                 vol.point(xs[i + 1], ys[j + 1]), vol.point(xs[i], ys[j + 1])], axis=1)
        sx = xs[i, None] + (xs[i + 1] - xs[i])[:, None] * f  # (e, m+1)
        sy = ys[j, None] + (ys[j + 1] - ys[j])[:, None] * f
        x0, x1 = sx[:, :-1, None], sx[:, 1:, None]
        y0, y1 = sy[:, None, :-1], sy[:, None, 1:]
        shape = (len(sel), m, m)
        x0, x1, y0, y1 = (np.broadcast_to(t, shape) for t in (x0, x1, y0, y1))
        q = np.stack([vol.point(x0, y0), vol.point(x1, y0), vol.point(x1, y1), vol.point(x0, y1)], axis=-2)
        all_quads[sel] = q.reshape(len(sel), m * m, 4, 3)
    polys, kept = clip_polygons_above(all_quads, UP)
    omega = np.where(kept, polygon_solid_angle(polys), 0.0)
    moment = np.where(kept[..., None], polygon_moment(polys), 0.0)
    norm = np.linalg.norm(moment, axis=-1)
    good = kept & (norm > 0)
    direction = np.where(good[..., None], moment / np.maximum(norm, 1e-300)[..., None], UP)
    omega = np.where(good, omega, 0.0)
    moment = np.where(good[..., None], moment, 0.0)
    return SkyElements(box, corners, polys, omega, moment, direction, omega.sum(axis=1) > 0)


#: (receiver, element) pairs whose sub-cells are clipped at once (bounds 8-vertex arrays).
PAIRS_PER_CHUNK = 4096


def cosine_weights(elements: SkyElements, normals, radiance=None) -> np.ndarray:
    """(p, n) W_i(n) = integral of max(0, n . d) over each element's sky part (sr), exactly;
    computed once per distinct normal. A zero normal (no receiver plane) gets the element's
    solid angle.

    An element wholly in front of the receiver's plane (its planar quad's four corners are)
    gives ``n . M`` from its sub-cells' moments, one wholly behind gives 0, and only those that
    the plane cuts have their sub-cells clipped to the front half-space
    (`spherical.clip_polygons_above`): a few per cent of the pairs.

    radiance: None, or (n, s) one sky's radiance toward each sub-cell (W m^-2 sr^-1): then
    each sub-cell's weight is multiplied by it, so that the result is eq. 1's C_i cos(phi_i)
    of that sky at sub-cell resolution (W/m^2), for a fixed sky such as the CIE overcast one.
    """
    normals = np.asarray(normals, float)
    distinct, which = distinct_rows(normals)
    shape = elements.omega.shape
    scale = np.ones(shape) if radiance is None else np.asarray(radiance, float).reshape(shape)
    weighted_moment = (elements.moment * scale[..., None]).sum(axis=1)  # (n, 3)
    out = np.maximum(distinct @ weighted_moment.T, 0.0)  # right for elements wholly in front
    side = np.einsum("pk,eck->pec", distinct, elements.corners)
    front, behind = (side >= 0).all(axis=2), (side <= 0).all(axis=2)
    out[behind & ~front] = 0.0
    cut_p, cut_e = np.nonzero(~front & ~behind & elements.sky[None, :])
    for s in range(0, len(cut_p), PAIRS_PER_CHUNK):
        p, e = cut_p[s:s + PAIRS_PER_CHUNK], cut_e[s:s + PAIRS_PER_CHUNK]
        nrm = np.broadcast_to(distinct[p][:, None, :], (len(p), shape[1], 3))
        clipped, kept = clip_polygons_above(elements.polygons[e], nrm)
        w = np.einsum("psk,psk->ps", polygon_moment(clipped), nrm)
        w = np.where(kept & (elements.omega[e] > 0), np.maximum(w, 0.0), 0.0)
        out[p, e] = (w * scale[e]).sum(axis=1)
    zero = ~distinct.any(axis=1)
    if zero.any():
        out[zero] = (elements.omega * scale).sum(axis=1)
    return out[which]
