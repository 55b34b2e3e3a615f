"""The multi-layer receiving parallelepiped and its contribution coefficients (paper §2.1,
§3, Fig. 1).

Frame of the box (world vectors): ``w = s`` toward the sun; ``v`` the upward direction in
the sun's vertical plane, ``(-sin(alt) sin(az), -sin(alt) cos(az), cos(alt))``; ``u = v x w``.
Built from the altitude and azimuth angles rather than by normalising a cross product, the
frame has no singularity at the zenith, and it keeps the box symmetric about the sun's
vertical plane, as the sky is.

Box: centred at the calculation point, half extents ``(a, a, 1)`` along ``(u, v, w)``, ``a`` =
`half_width` (a cube for a = 1). Volumes ("view volumes" of the paper):

- five layer-1 faces other than the top (``+u, -u, +v, -v, bottom``), each a uniform grid
  in its plane, with a density set once per sun position by `side_rule` (below);
- the top, ``N1 x N1``, whose central ``Nc x Nc`` elements are replaced by
- layer 2, ``N2 x N2`` finer elements over that core;
- layer 3, ``N3 x N3`` elements whose inscribed circle has the sun's angular radius; only
  elements with their centre inside it carry the sun (their count gives the visible fraction).

Side-face density, `side_rule`:
- ``"energy"`` (default): each face gets about as many elements as its share of sky energy
  would give at the top's mean energy per element, ``T = E_face / e_top`` with
  ``e_top = E_top / N1^2``, clamped so elements are at most 2x and at least 1/4 the top's mean
  solid angle. Computed once per sun position from a coarse probe of the sky (16 x 16 cells a
  face). Goal (§3): energy per element as even as possible, without starving the horizon,
  where buildings stand.
- ``"uniform"``: the top's mean solid angle per element everywhere.

Coefficients (§2.1 (1)): ``C_i = sum over m x m sub-cells of L(d_sub) dOmega_sub``, the sky
radiance toward each sub-cell's mean direction times its exact solid angle, with nothing but
the ground present. Elements straddling the horizon are clipped exactly to the upper
half-space (the ground occludes everything below it): only their part above the horizon
counts, with its exact solid angle and cosine moment; elements wholly below carry 0.
Alongside ``C_i`` each element carries its cosine moment per channel,
``G_i = sum L(d_sub) M_sub`` (W/m^2, a vector; ``M`` = integral of d over the sub-cell), so
that eq. 1's ``C_i cos(phi_i)`` is ``n . G_i``: exact for a uniform sky, and the radiance-weighted
mean direction otherwise. Units: C in W m^-2 (per channel), solid angles in sr.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lumiscape.errors import InputError, require_range
from lumiscape.box.spherical import clip_quads_above, polygon_moment, polygon_solid_angle, rectangle_solid_angle
from lumiscape.sky.atmosphere import SKY_TABLE_SIZE

SIDE_RULES = ("energy", "uniform")
#: A direction closer than this cosine to a receiver's plane counts as behind it: the sun's
#: beam (its facing test) and the coverage samples (the shader draws from half of it on,
#: `FRONT_COSINE`, so that float32 rounding never hides a counted sample).
SEEN_COSINE = 1e-6
UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class BoxSettings:
    """Element grid of the receiving parallelepiped. See the module docstring."""

    N1: int = 11
    Nc: int = 3
    N2: int = 9
    N3: int = 9
    half_width: float = 1.0
    side_rule: str = "energy"
    subcells: int = 4
    limb_darkening: bool = False
    #: rows (and columns) of the physical sky's radiance table (`sky.atmosphere.SkyRadianceTable`):
    #: 129 interpolates the model within 0.014% RMS (0.09% at most) on the default scene's sky
    #: (sun at 34 deg), 0.025% (0.2%) under a zenith sun; 65, the draft preset's, within 0.058%
    #: (0.38%) and 0.1% (0.9%), in a quarter of the time
    sky_table: int = SKY_TABLE_SIZE

    def __post_init__(self):
        require_range("render.N1", self.N1, 1, 101, integer=True, odd=True)
        require_range("render.Nc", self.Nc, 1, 99, integer=True, odd=True)
        require_range("render.N2", self.N2, 1, 101, integer=True, odd=True)
        require_range("render.N3", self.N3, 1, 101, integer=True, odd=True)
        if self.Nc >= self.N1:
            raise InputError(f"render.Nc = {self.Nc}: must be smaller than render.N1 = {self.N1}")
        require_range("render.box_half_width", self.half_width, 0.2, 5.0)
        require_range("render.subcells", self.subcells, 1, 16, integer=True)
        require_range("render.sky_table", self.sky_table, 9, 513, integer=True)
        if self.side_rule not in SIDE_RULES:
            raise InputError(f"render.side_rule = {self.side_rule!r}: expected one of {', '.join(SIDE_RULES)}")


def box_frame(altitude_deg, azimuth_deg):
    """(u, v, w) world unit vectors of the box for a sun at altitude and azimuth (degrees)."""
    alt, az = np.radians(altitude_deg), np.radians(azimuth_deg)
    w = np.array([np.cos(alt) * np.sin(az), np.cos(alt) * np.cos(az), np.sin(alt)])
    v = np.array([-np.sin(alt) * np.sin(az), -np.sin(alt) * np.cos(az), np.cos(alt)])
    u = np.cross(v, w)
    return u, v, w


@dataclass
class Volume:
    """One view volume: a rectangular window in a plane at `distance` along `axis` from the eye.

    axis, e_i, e_j: world unit vectors (outward normal and in-plane axes); half_i, half_j:
    half extents of the window in its plane (box units); n_i, n_j: element grid.
    layer: 1 (faces), 2 (near the sun) or 3 (the sun).
    """

    name: str
    axis: np.ndarray
    e_i: np.ndarray
    e_j: np.ndarray
    half_i: float
    half_j: float
    distance: float
    n_i: int
    n_j: int
    layer: int

    def projection(self) -> np.ndarray:
        """3x3 world -> homogeneous window coords: (x, y, w) with x/w, y/w in [-1, 1] inside."""
        return np.stack([self.e_i * (self.distance / self.half_i),
                         self.e_j * (self.distance / self.half_j), self.axis])

    def cell_edges(self):
        """(xs (n_i + 1,), ys (n_j + 1,)) the element grid's edges in the window (box units);
        made once per volume and read-only (every stage from the coefficients to the culling
        asks for them; a volume is not changed once made: `dataclasses.replace` makes another)."""
        edges = self.__dict__.get("_cell_edges")
        if edges is None:
            edges = (np.linspace(-self.half_i, self.half_i, self.n_i + 1),
                     np.linspace(-self.half_j, self.half_j, self.n_j + 1))
            for e in edges:
                e.flags.writeable = False
            self.__dict__["_cell_edges"] = edges
        return edges

    def point(self, x, y):
        """World vectors (from the eye) of window coordinates x, y (broadcast)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return (self.distance * self.axis + x[..., None] * self.e_i + y[..., None] * self.e_j)


def _face_volumes(frame, a, counts):
    u, v, w = frame
    spec = {  # name: (axis, e_i, e_j, half_i, half_j, distance)
        "top": (w, u, v, a, a, 1.0), "bottom": (-w, u, v, a, a, 1.0),
        "+u": (u, v, w, a, 1.0, a), "-u": (-u, v, w, a, 1.0, a),
        "+v": (v, u, w, a, 1.0, a), "-v": (-v, u, w, a, 1.0, a),
    }
    return [Volume(name, *spec[name], *counts[name], layer=1) for name in spec]


def _grid_counts(target, half_i, half_j):
    n_i = max(1, int(round(np.sqrt(target * half_i / half_j))))
    n_j = max(1, int(round(target / n_i)))
    return n_i, n_j


@dataclass
class ReceivingBox:
    """The box for one sun position with every element's geometry and coefficients.

    Element arrays (over sky elements of all layer-1 faces, the top's core excluded, and
    layer 2), in world frame:
      volume_index, cell_i, cell_j (int); direction (n, 3) unit centre direction;
      solid_angle (n,) sr, unclipped; C (n, 3) W/m^2; G (n, 3 channels, 3 xyz) W/m^2;
      subcell_G (n, m * m, 3 channels, 3 xyz) W/m^2 the cosine moment of each of an element's
      m x m sub-cells (``settings.subcells``): it weighs the element's coverage samples (eq. 1,
      the channels summed) and gives the front part of an element that a receiver's plane cuts
      (`cosine_weights`).
    Sun arrays (layer 3 elements inside the disc): sun_cell_i, sun_cell_j, sun_weight (k, 3),
    each channel summing to 1; sun_sample_direction (k, 3) their centres' unit directions.
    """

    settings: BoxSettings
    frame: tuple
    volumes: list
    volume_index: np.ndarray
    cell_i: np.ndarray
    cell_j: np.ndarray
    direction: np.ndarray
    solid_angle: np.ndarray
    C: np.ndarray
    G: np.ndarray
    sun_volume: int
    sun_cell_i: np.ndarray
    sun_cell_j: np.ndarray
    sun_weight: np.ndarray
    sun_radius_rad: float
    subcell_G: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    sun_sample_direction: np.ndarray | None = None

    @property
    def sky_mask(self) -> np.ndarray:
        """Elements that carry sky energy (drawn in the occlusion passes)."""
        return self.C.sum(axis=1) > 0.0

    def cosine_weights(self, normals) -> np.ndarray:
        """(p, n, 3) W/m^2: eq. 1's ``C_i cos(phi_i)`` of every element for receivers of unit
        normals (p, 3) (paper §2.1), before any occlusion: ``max(0, n . G_i)`` for an element
        wholly in front of the receiver's plane or wholly behind it; for one that the plane cuts,
        the sum of its sub-cells' ``max(0, n . g)`` (the light of its front part, to the
        sub-cell: ``n . G_i`` alone would subtract the part behind the plane, which gives no
        light; measured, tilted and vertical receivers were 0.1% too dark on open ground,
        benchmarks/sky_bias.py)."""
        normals = np.asarray(normals, dtype=np.float64)
        weights = np.maximum(np.einsum("pk,eck->pec", normals, self.G), 0.0)
        if self.subcell_G is None or not len(normals):
            return weights
        near_p, near_e, sub_cos = self._near_plane(normals)
        cut = (sub_cos < 0.0).any(axis=1) & (sub_cos > 0.0).any(axis=1)
        cut_p, cut_e = near_p[cut], near_e[cut]
        per = np.einsum("mk,msck->msc", normals[cut_p], self.subcell_G[cut_e])
        weights[cut_p, cut_e] = np.maximum(per, 0.0).sum(axis=1)
        return weights

    def front_elements(self, normals, slack=1e-5) -> np.ndarray:
        """(p, n) bool: elements with a sub-cell in front of each receiver's plane, or within
        `slack` (a cosine) of it: every element that `cosine_weights` may give light, with
        room for the rounding of a normal (the passes take float32 normals)."""
        normals = np.asarray(normals, dtype=np.float64)
        along = normals @ self.direction.T
        if self.subcell_G is None:
            return along > -slack
        out = along > 0.0
        near_p, near_e, sub_cos = self._near_plane(normals, slack)
        present = self._subcell_directions()[1][near_e].any(axis=2)  # (empty sub-cells aside)
        out[near_p, near_e] = ((sub_cos > -slack) & present).any(axis=1)
        return out

    def nearest_elements(self, k=24) -> np.ndarray:
        """(n, k) the k elements nearest each element by direction, itself first (every
        element sorted once per box): where eq. 1 borrows an element's H from a neighbour."""
        cached = getattr(self, "_nearest", None)
        if cached is None:
            closeness = self.direction @ self.direction.T
            self._nearest = cached = np.argsort(-closeness, axis=1, kind="stable")
        return cached[:, :k]

    def _near_plane(self, normals, slack=0.0):
        """(receiver, element) pairs whose element's sub-cells may lie on both sides of the
        receiver's plane, and the cosines of those sub-cells' directions to its normal (m, s):
        a plane farther from an element's direction than its sub-cells reach cuts none."""
        reach, unit = self._subcell_directions()
        near_p, near_e = np.nonzero(np.abs(normals @ self.direction.T) <= reach[None, :] + slack)
        return near_p, near_e, np.einsum("mk,msk->ms", normals[near_p], unit[near_e])

    def _subcell_directions(self):
        """(per element the sine of the largest angle between its direction and a sub-cell's
        moment, plus a margin (n,); the sub-cells' unit directions, the channels' moments
        summed, 0 for an empty sub-cell (n, s, 3)), once per box (and again if its moments
        are replaced, as the seasonal correction scales them)."""
        cached = getattr(self, "_subcell_reach", None)
        if cached is None or cached[0] is not self.subcell_G:
            moments = self.subcell_G.sum(axis=2)
            length = np.linalg.norm(moments, axis=2)
            unit = moments / np.maximum(length, 1e-300)[:, :, None]
            cos = np.where(length > 0.0, np.einsum("esk,ek->es", unit, self.direction), 1.0)
            reach = np.sqrt(np.clip(1.0 - cos.min(axis=1) ** 2, 0.0, 1.0)) + 1e-9
            reach = np.where(cos.min(axis=1) < 0.0, 1.0, reach)
            self._subcell_reach = cached = (self.subcell_G, reach, unit)
        return cached[1], cached[2]

    def horizontal_sky_irradiance(self) -> np.ndarray:
        """Eq. 6 per channel: sum_i C_i cos(phi_i) from the zenith, W/m^2 (unoccluded)."""
        return np.clip(self.G[:, :, 2], 0.0, None).sum(axis=0)

    @property
    def sky_volumes(self) -> list:
        """Indices of the volumes that hold at least one sky-carrying element."""
        return sorted(set(self.volume_index[self.sky_mask].tolist()))

    def volume_corners(self, index) -> np.ndarray:
        """(4, 3) world vectors from the box centre to the corners of a volume's window."""
        vol = self.volumes[index]
        hi, hj = vol.half_i, vol.half_j
        return vol.point(np.array([-hi, hi, hi, -hi]), np.array([-hj, -hj, hj, hj]))

    def volumes_in_front(self, normals, volumes) -> np.ndarray:
        """(p, len(volumes)) bool: some part of the volume's window lies in front of the plane
        through the box centre with normal n (the window is convex, so its corners decide).
        Zero normals mean "no receiver plane": everything is in front."""
        normals = np.asarray(normals, dtype=float)
        corners = np.stack([self.volume_corners(v) for v in volumes])  # (n, 4, 3)
        front = np.einsum("pk,nck->pnc", normals, corners).max(axis=2) > 0.0
        return front | (np.abs(normals).sum(axis=1) == 0)[:, None]


def _element_coefficients(vol, xs, ys, radiance, m, subcells=False):
    """C (n, 3), G (n, 3, 3) of the grid cells of `vol` spanned by edges xs, ys (subdivided m x
    m); zeros where `radiance` is None (a box that only carries the sun's geometry). With
    `subcells`, also each sub-cell's moment per channel, (n, m * m, 3, 3) with sub-cell a * m + b
    at the a-th step along the cell's i and the b-th along its j."""
    nx, ny = len(xs) - 1, len(ys) - 1
    if radiance is None:
        zeros = (np.zeros((nx * ny, 3)), np.zeros((nx * ny, 3, 3)))
        return (*zeros, np.zeros((nx * ny, m * m, 3, 3))) if subcells else zeros
    fx = np.linspace(0, 1, m + 1)
    sx = xs[:-1, None] + (xs[1:] - xs[:-1])[:, None] * fx  # (nx, m+1)
    sy = ys[:-1, None] + (ys[1:] - ys[:-1])[:, None] * fx
    x0, x1 = sx[:, None, :-1, None], sx[:, None, 1:, None]
    y0, y1 = sy[None, :, None, :-1], sy[None, :, None, 1:]
    shape = (nx, ny, m, m)
    x0, x1, y0, y1 = (np.broadcast_to(t, shape) for t in (x0, x1, y0, y1))
    quads = np.stack([vol.point(x0, y0), vol.point(x1, y0), vol.point(x1, y1), vol.point(x0, y1)], axis=-2)
    polys, kept = clip_quads_above(quads.reshape(-1, 4, 3), UP)
    omega = np.where(kept, polygon_solid_angle(polys), 0.0)
    moment = np.where(kept[:, None], polygon_moment(polys), 0.0)
    norm = np.linalg.norm(moment, axis=1)
    kept &= norm > 0.0  # slivers that only touch the horizon carry nothing
    mean_dir = np.where(kept[:, None], moment / np.maximum(norm, 1e-300)[:, None], UP)
    omega = np.where(kept, omega, 0.0)
    rad = np.where(kept[:, None], radiance(mean_dir), 0.0)
    C = (rad * omega[:, None]).reshape(nx, ny, m * m, 3).sum(2)
    per_subcell = (rad[:, :, None] * moment[:, None, :]).reshape(nx, ny, m * m, 3, 3)
    G = per_subcell.sum(2)
    if subcells:
        return C.reshape(-1, 3), G.reshape(-1, 3, 3), per_subcell.reshape(nx * ny, m * m, 3, 3)
    return C.reshape(-1, 3), G.reshape(-1, 3, 3)


def build_box(settings: BoxSettings, sun, radiance) -> ReceivingBox:
    """Build the receiving parallelepiped for `sun` (a `SunPosition`) and a sky radiance function.

    radiance(directions (n, 3)) -> (n, 3) W m^-2 sr^-1; 0 below the horizon; or None for a
    box whose coefficients C and G are zero (only its geometry is wanted: the sun's passes and
    their culling), which needs the "uniform" side rule.
    """
    if radiance is None and settings.side_rule != "uniform":
        raise ValueError("a box without a sky radiance needs side_rule 'uniform'")
    st = settings
    frame = box_frame(sun.altitude_deg, sun.azimuth_deg)
    u, v, w = frame
    a = st.half_width
    n1 = st.N1
    top = Volume("top", w, u, v, a, a, 1.0, n1, n1, 1)
    xs_top, _ = top.cell_edges()
    C_top, G_top, g_top = _element_coefficients(top, xs_top, xs_top, radiance, st.subcells, subcells=True)
    ci = np.repeat(np.arange(n1), n1)
    cj = np.tile(np.arange(n1), n1)
    lo, hi = (n1 - st.Nc) // 2, (n1 + st.Nc) // 2
    ring = ~((ci >= lo) & (ci < hi) & (cj >= lo) & (cj < hi))
    a2 = a * st.Nc / n1
    layer2 = Volume("layer2", w, u, v, a2, a2, 1.0, st.N2, st.N2, 2)
    e2x, e2y = layer2.cell_edges()
    C_l2, G_l2, g_l2 = _element_coefficients(layer2, e2x, e2y, radiance, st.subcells, subcells=True)

    omega_top = float(rectangle_solid_angle(-a, a, -a, a, 1.0))
    mean_omega = omega_top / n1 ** 2
    e_top = (C_top[ring].sum() + C_l2.sum()) / n1 ** 2
    probe = _face_volumes(frame, a, {k: (16, 16) for k in ("top", "bottom", "+u", "-u", "+v", "-v")})
    counts = {"top": (n1, n1)}
    for vol in probe[1:]:
        omega_face = float(rectangle_solid_angle(-vol.half_i, vol.half_i, -vol.half_j, vol.half_j, vol.distance))
        if st.side_rule == "uniform" or e_top <= 0:
            target = omega_face / mean_omega
        else:
            energy = _element_coefficients(vol, *vol.cell_edges(), radiance, 1)[0].sum()
            target = np.clip(energy / e_top, omega_face / (2.0 * mean_omega), 4.0 * omega_face / mean_omega)
        counts[vol.name] = _grid_counts(target, vol.half_i, vol.half_j)
    faces = _face_volumes(frame, a, counts)
    volumes = faces + [layer2]

    parts = {k: [] for k in ("vol", "ci", "cj", "C", "G", "g", "omega", "dir")}

    def add(index, vol, C, G, g, keep=None):
        ii = np.repeat(np.arange(vol.n_i), vol.n_j)
        jj = np.tile(np.arange(vol.n_j), vol.n_i)
        xs, ys = vol.cell_edges()
        omega = rectangle_solid_angle(xs[ii], xs[ii + 1], ys[jj], ys[jj + 1], vol.distance)
        centre = vol.point(0.5 * (xs[ii] + xs[ii + 1]), 0.5 * (ys[jj] + ys[jj + 1]))
        keep = np.ones(len(ii), bool) if keep is None else keep
        for key, val in (("vol", np.full(keep.sum(), index)), ("ci", ii[keep]), ("cj", jj[keep]),
                         ("C", C[keep]), ("G", G[keep]), ("g", g[keep]), ("omega", omega[keep]),
                         ("dir", centre[keep] / np.linalg.norm(centre[keep], axis=1, keepdims=True))):
            parts[key].append(val)

    add(0, faces[0], C_top, G_top, g_top, ring)
    for index, vol in enumerate(faces[1:], start=1):
        xs, ys = vol.cell_edges()
        C, G, g = _element_coefficients(vol, xs, ys, radiance, st.subcells, subcells=True)
        add(index, vol, C, G, g)
    add(len(faces), layer2, C_l2, G_l2, g_l2)

    # Layer 3: the sun. Inscribed circle of angular radius r_sun on the plane at distance 1.
    r_sun = float(sun.angular_radius)
    h3 = np.tan(r_sun)
    layer3 = Volume("layer3", w, u, v, h3, h3, 1.0, st.N3, st.N3, 3)
    volumes.append(layer3)
    xs, ys = layer3.cell_edges()
    cx, cy = 0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1])
    X, Y = np.meshgrid(cx, cy, indexing="ij")
    rho = np.hypot(X, Y) / h3
    inside = rho <= 1.0 + 1e-12
    si, sj = np.nonzero(inside)
    weight = np.ones((len(si), 3))
    if st.limb_darkening:
        weight = limb_darkening(np.sqrt(np.clip(1.0 - rho[inside] ** 2, 0.0, 1.0)))
    weight = weight / weight.sum(axis=0, keepdims=True)

    box = ReceivingBox(
        settings=st, frame=frame, volumes=volumes,
        volume_index=np.concatenate(parts["vol"]).astype(np.int32),
        cell_i=np.concatenate(parts["ci"]).astype(np.int32), cell_j=np.concatenate(parts["cj"]).astype(np.int32),
        direction=np.concatenate(parts["dir"]), solid_angle=np.concatenate(parts["omega"]),
        C=np.concatenate(parts["C"]), G=np.concatenate(parts["G"]), subcell_G=np.concatenate(parts["g"]),
        sun_volume=len(volumes) - 1, sun_cell_i=si.astype(np.int32), sun_cell_j=sj.astype(np.int32),
        sun_weight=weight, sun_radius_rad=r_sun,
    )
    centres = layer3.point(cx[si], cy[sj])
    box.sun_sample_direction = centres / np.linalg.norm(centres, axis=1, keepdims=True)
    box.info = {"counts": counts, "elements": int(len(box.C)), "sky_elements": int(box.sky_mask.sum()),
                "sun_elements": int(len(si))}
    return box


#: Quadratic limb-darkening coefficients (u, v) per channel at 680, 550, 440 nm, for the
#: quadratic law I(mu) / I(1) = 1 - u (1 - mu) - v (1 - mu^2) (the values this project fixed).
LIMB_DARKENING_UV = np.array([[0.775, -0.194], [0.914, -0.215], [0.975, -0.149]])


def limb_darkening(mu):
    """Relative disc radiance I(mu)/I(1) = 1 - u(1 - mu) - v(1 - mu^2), (k, 3) per channel."""
    mu = np.asarray(mu, dtype=float)[:, None]
    u, v = LIMB_DARKENING_UV[:, 0], LIMB_DARKENING_UV[:, 1]
    return 1.0 - u * (1.0 - mu) - v * (1.0 - mu * mu)


def lift_offset(scene_radius_m: float) -> float:
    """Offset (m) by which a calculation point is lifted off its surface.

    Scale-aware: 2e-6 of the scene radius (about 16 float32 ulps of the largest scene-frame
    coordinate, so the lifted eye is always resolvably off its own plane). Purely relative, so
    a scene scaled by any factor gives the same numbers.
    """
    return 2e-6 * float(scene_radius_m)
