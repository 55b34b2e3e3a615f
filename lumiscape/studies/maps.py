"""Illuminance maps for planners: receiver grids on the ground or a facade, written as CSV and
as a false-colour PNG with a legend in lux.

Grids (world frame, metres):
- ``ground:X0,Y0,X1,Y1,NX,NY[,Z]``: NX x NY points over the rectangle at height Z (default 0),
  normal up;
- ``facade:X0,Y0,X1,Y1,Z0,Z1,NU,NV``: NU x NV points on the vertical rectangle from (X0, Y0)
  to (X1, Y1) between heights Z0 and Z1, normal horizontal and to the right of the direction
  from the first corner to the second (swap them to turn it).
Points sit at cell centres. The colour scale is viridis (Smith & van der Walt 2015, sampled at
9 stops), linear from 0 to the largest value rounded up (lux for illuminance; hours, Wh/m^2
or a share of the sky for studies, with contour lines at chosen levels).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.errors import InputError
from lumiscape.studies.glyphs import draw_text

VIRIDIS = np.array([[68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
                    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], float) / 255.0

@dataclass
class Grid:
    """Receiver points (n, 3), unit normals (n, 3), and the map's shape (rows, cols)."""

    points: np.ndarray
    normals: np.ndarray
    shape: tuple
    kind: str


def parse_grid(text: str) -> Grid:
    kind, _, rest = text.partition(":")
    try:
        values = [float(v) for v in rest.split(",")]
    except ValueError:
        raise InputError(f"--grid {text!r}: expected numbers after '{kind}:'") from None
    if not all(np.isfinite(values)):
        raise InputError(f"--grid {text!r}: values must be finite")
    if kind == "ground" and len(values) in (6, 7):
        x0, y0, x1, y1, nx, ny = values[:6]
        z = values[6] if len(values) == 7 else 0.0
        nx, ny = _count(nx, "NX", text), _count(ny, "NY", text)
        if x0 == x1 or y0 == y1:
            raise InputError(f"--grid {text!r}: the rectangle has no area")
        xs = x0 + (np.arange(nx) + 0.5) / nx * (x1 - x0)
        ys = y0 + (np.arange(ny) + 0.5) / ny * (y1 - y0)
        Y, X = np.meshgrid(ys[::-1], xs, indexing="ij")  # rows run north to south in the map
        pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1)
        return Grid(pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)), (ny, nx), "ground")
    if kind == "facade" and len(values) == 8:
        x0, y0, x1, y1, z0, z1, nu, nv = values
        nu, nv = _count(nu, "NU", text), _count(nv, "NV", text)
        d = np.array([x1 - x0, y1 - y0, 0.0])
        if np.linalg.norm(d) == 0 or z0 == z1:
            raise InputError(f"--grid {text!r}: the rectangle has no area")
        normal = np.array([d[1], -d[0], 0.0]) / np.linalg.norm(d)
        u = (np.arange(nu) + 0.5) / nu
        v = z0 + (np.arange(nv) + 0.5) / nv * (z1 - z0)
        V, U = np.meshgrid(v[::-1], u, indexing="ij")  # rows run top to bottom
        pts = np.stack([x0 + U.ravel() * d[0], y0 + U.ravel() * d[1], V.ravel()], 1)
        return Grid(pts, np.tile(normal, (len(pts), 1)), (nv, nu), "facade")
    raise InputError(f"--grid {text!r}: expected ground:X0,Y0,X1,Y1,NX,NY[,Z] or facade:X0,Y0,X1,Y1,Z0,Z1,NU,NV")


def _count(value, name, text):
    if value != int(value) or not 1 <= value <= 4096:
        raise InputError(f"--grid {text!r}: {name} = {value:g} must be an integer in [1, 4096]")
    return int(value)


def colour(values, vmax):
    """Viridis colours (..., 3) in [0, 1] for values in [0, vmax]."""
    t = np.clip(np.asarray(values, float) / max(vmax, 1e-30), 0.0, 1.0) * (len(VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(VIRIDIS) - 2)
    f = (t - i)[..., None]
    return VIRIDIS[i] * (1 - f) + VIRIDIS[i + 1] * f


def nice_max(value):
    """The smallest of 1, 2, 2.5, 5 x 10^k at or above `value` (> 0)."""
    if value <= 0:
        return 1.0
    exp = 10.0 ** np.floor(np.log10(value))
    for m in (1, 2, 2.5, 5, 10):
        if m * exp >= value * (1 - 1e-12):
            return m * exp
    return 10 * exp


def upsample(field, cell):
    """Bilinear interpolation of a (rows, cols) field given at cell centres onto a pixel grid
    of `cell` pixels per cell (edges held), so contour lines run smoothly between receivers."""
    rows, cols = field.shape

    def coords(n):
        return np.clip((np.arange(n * cell) + 0.5) / cell - 0.5, 0.0, n - 1)

    r, c = coords(rows), coords(cols)
    r0, c0 = np.minimum(r.astype(int), max(rows - 2, 0)), np.minimum(c.astype(int), max(cols - 2, 0))
    r1, c1 = np.minimum(r0 + 1, rows - 1), np.minimum(c0 + 1, cols - 1)
    fr, fc = (r - r0)[:, None], (c - c0)[None, :]
    top = field[r0][:, c0] * (1 - fc) + field[r0][:, c1] * fc
    bottom = field[r1][:, c0] * (1 - fc) + field[r1][:, c1] * fc
    return top * (1 - fr) + bottom * fr


def contour_mask(field, level):
    """(H, W) bool: pixels where `field` crosses `level` toward a right or lower neighbour."""
    above = field >= level
    edge = np.zeros_like(above)
    edge[:, :-1] |= above[:, :-1] != above[:, 1:]
    edge[:-1, :] |= above[:-1, :] != above[1:, :]
    return edge


def _label(value, vmax):
    if vmax >= 10000:
        return f"{value / 1000:g}k"
    return f"{value:.0f}" if vmax >= 10 else f"{value:.3g}"


#: Colour of receivers inside solids (`receivers.inside_solids`): neither light nor shade.
INSIDE_GREY = np.array([0.62, 0.62, 0.62])


def map_image(values, shape, cell_px=None, unit="lx", vmax=None, contours=(), title=None, inside=None):
    """(H, W, 3) uint8 false-colour map of `values` (n,) on `shape` (rows, cols), with a
    colour legend in `unit` (0 to `vmax`, default the largest value rounded up), black contour
    lines labelled at the levels in `contours`, and an optional title above. `inside` (n,)
    bool: receivers inside solids, drawn grey, left out of the legend's range and of the
    contour lines."""
    rows, cols = shape
    cell = cell_px or max(1, min(16, 480 // max(rows, cols)))
    values = np.asarray(values, float).reshape(rows, cols)
    inside = np.zeros((rows, cols), bool) if inside is None else np.asarray(inside, bool).reshape(rows, cols)
    shown = values[~inside]
    vmax = nice_max(float(shown.max()) if shown.size else 0.0) if vmax is None else float(vmax)
    # Inside cells take their neighbours' mean, so that no contour line runs around them.
    filled = values.copy()
    if inside.any() and shown.size:
        filled[inside] = float(shown.mean())
    smooth = upsample(filled, cell) if contours else None
    field = colour(np.repeat(np.repeat(values, cell, 0), cell, 1), vmax)
    grey = np.repeat(np.repeat(inside, cell, 0), cell, 1)
    field[grey] = INSIDE_GREY
    h, w = field.shape[:2]
    top = 24 if title else 10
    height = max(h, 140)
    legend_w = 110
    canvas = np.ones((height + top + 22, w + legend_w + 20, 3))
    canvas[top:top + h, 10:10 + w] = field
    ink = np.zeros(canvas.shape[:2])
    for level in contours:
        mask = contour_mask(smooth, level) & ~grey
        if not mask.any():
            continue
        ink[top:top + h, 10:10 + w][mask] = 1.0
        ys, xs = np.nonzero(mask)
        k = len(ys) // 2  # label the line near its middle pixel, kept inside the field
        lx, ly = min(int(xs[k]) + 12, 10 + w - 24), min(max(int(ys[k]) + top - 5, top), top + h - 12)
        text = f"{level:g}{'h' if unit == 'h' else ''}"
        canvas[ly - 1:ly + 11, lx - 1:lx + 8 * len(text) + 1] = 1.0
        draw_text(ink, lx, ly, text, 1.0)
    if title:
        draw_text(ink, 10, 6, title, 1.0)
    bar_h = height - 20
    bar = colour(np.linspace(vmax, 0, bar_h)[:, None].repeat(14, 1), vmax)
    bx = w + 20
    canvas[top + 10:top + 10 + bar_h, bx:bx + 14] = bar
    for k in range(6):
        value = vmax * (1 - k / 5)
        y = top + 10 + int(round(k / 5 * (bar_h - 1)))
        ink[y, bx + 14:bx + 20] = 1.0
        draw_text(ink, bx + 24, max(y - 5, 0), _label(value, vmax), 1.0)
    draw_text(ink, bx + 24, top + 10 + bar_h + 8, unit, 1.0)
    if inside.any():  # the grey swatch's key, under the field
        canvas[top + h + 6:top + h + 16, 10:20] = INSIDE_GREY
        draw_text(ink, 24, top + h + 6, "inside", 1.0)
    canvas[ink > 0] = 0.0
    return np.round(canvas * 255).astype(np.uint8)


def write_map(path, values, shape, **kw):
    """Write the false-colour map as PNG (atomically); keywords as for `map_image`."""
    import OpenImageIO as oiio

    from lumiscape.output import write_image

    write_image(path, map_image(values, shape, **kw), ["R", "G", "B"], oiio.UINT8)
