"""Illuminance maps for planners: receiver grids on the ground or a facade, written as CSV and
as a false-colour PNG with a legend in lux.

Grids (world frame, metres):
- ``ground:X0,Y0,X1,Y1,NX,NY[,Z]``: NX x NY points over the rectangle at height Z (default 0),
  normal up;
- ``facade:X0,Y0,X1,Y1,Z0,Z1,NU,NV``: NU x NV points on the vertical rectangle from (X0, Y0)
  to (X1, Y1) between heights Z0 and Z1, normal horizontal and to the right of the direction
  from the first corner to the second (swap them to turn it).
Points sit at cell centres. The colour scale is matplotlib's viridis (Smith & van der Walt
2015), linear from 0 to the largest value rounded up (lux for illuminance; hours, Wh/m^2
or a share of the sky for studies, with contour lines at chosen levels).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.errors import InputError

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
    """Viridis colours (..., 3) in [0, 1] for values in [0, vmax] (matplotlib's colour map)."""
    import matplotlib

    t = np.clip(np.asarray(values, float) / max(vmax, 1e-30), 0.0, 1.0)
    return np.asarray(matplotlib.colormaps["viridis"](t))[..., :3]


def nice_max(value):
    """The smallest of 1, 2, 2.5, 5 x 10^k at or above `value` (> 0)."""
    if value <= 0:
        return 1.0
    exp = 10.0 ** np.floor(np.log10(value))
    for m in (1, 2, 2.5, 5, 10):
        if m * exp >= value * (1 - 1e-12):
            return m * exp
    return 10 * exp


def _label(value, vmax):
    if vmax >= 10000:
        return f"{value / 1000:g}k"
    return f"{value:.0f}" if vmax >= 10 else f"{value:.3g}"


#: Colour of receivers inside solids (`receivers.inside_solids`): neither light nor shade.
INSIDE_GREY = np.array([0.62, 0.62, 0.62])


def map_image(values, shape, cell_px=None, unit="lx", vmax=None, contours=(), title=None, inside=None):
    """(rows, cols, 3) uint8 false-colour map of `values` (n,) on `shape` (rows, cols), drawn with
    matplotlib: cells of `cell_px` pixels (default: the map about 480 px a side), a colour bar in
    `unit` (0 to `vmax`, default the largest value rounded up), black contour lines labelled at
    the levels in `contours`, and an optional title above. `inside` (n,) bool: receivers inside
    solids, drawn grey, keyed "inside" under the map, and left out of the colour bar's range and
    of the contour lines."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    rows, cols = shape
    cell = cell_px or max(1, min(16, 480 // max(rows, cols)))
    values = np.asarray(values, float).reshape(rows, cols)
    inside = np.zeros((rows, cols), bool) if inside is None else np.asarray(inside, bool).reshape(rows, cols)
    shown = values[~inside]
    vmax = nice_max(float(shown.max()) if shown.size else 0.0) if vmax is None else float(vmax)
    data = np.ma.array(values, mask=inside)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=INSIDE_GREY)
    dpi, w, h = 100, cols * cell, rows * cell
    top, bottom, left, right = (28 if title else 10), 26, 10, 120
    height = max(h, 140)
    fig = Figure(figsize=((left + w + right) / dpi, (top + height + bottom) / dpi), dpi=dpi)
    fig_w, fig_h = left + w + right, top + height + bottom
    ax = fig.add_axes([left / fig_w, (bottom + height - h) / fig_h, w / fig_w, h / fig_h])
    image = ax.imshow(data, cmap=cmap, vmin=0.0, vmax=vmax, interpolation="nearest", extent=(0, cols, rows, 0),
                      aspect="auto")
    ax.set_axis_off()
    if contours and shown.size:
        levels = sorted(float(c) for c in contours)
        lines = ax.contour(np.arange(cols) + 0.5, np.arange(rows) + 0.5, data, levels=levels, colors="black",
                           linewidths=1.0)
        if lines.allsegs and any(len(seg) for seg in lines.allsegs):
            ax.clabel(lines, fmt=lambda v: f"{v:g}{'h' if unit == 'h' else ''}", fontsize=8, inline=True)
    bar = fig.add_axes([(left + w + 14) / fig_w, (bottom + 10) / fig_h, 14 / fig_w, (height - 20) / fig_h])
    colour_bar = fig.colorbar(image, cax=bar, ticks=np.linspace(0.0, vmax, 6))
    colour_bar.ax.set_yticklabels([_label(v, vmax) for v in np.linspace(0.0, vmax, 6)], fontsize=8)
    colour_bar.set_label(unit, fontsize=8)
    if title:
        fig.text(left / fig_w, 1 - 6 / fig_h, title, ha="left", va="top", fontsize=9)
    if inside.any():
        fig.legend(handles=[Patch(facecolor=INSIDE_GREY, label="inside")], loc="lower left", frameon=False,
                   fontsize=8, bbox_to_anchor=(left / fig_w, 0.0), handlelength=1.0)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.ascontiguousarray(np.asarray(canvas.buffer_rgba())[..., :3])


def write_map(path, values, shape, **kw):
    """Write the false-colour map as PNG (atomically); keywords as for `map_image`."""
    import OpenImageIO as oiio

    from lumiscape.output import write_image

    write_image(path, map_image(values, shape, **kw), ["R", "G", "B"], oiio.UINT8)
