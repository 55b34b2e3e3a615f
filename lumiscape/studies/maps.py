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
    extent: tuple | None = None  # ground grids: (west, east, south, north) metres, for the map's axes


def parse_grid(text: str) -> Grid:
    kind, _, rest = text.partition(":")
    try:
        values = [float(v) for v in rest.split(",")]
    except ValueError:
        raise InputError(f"--grid {text!r}: expected numbers after '{kind}:'") from None
    if not all(np.isfinite(values)):
        raise InputError(f"--grid {text!r}: values must be finite")
    from lumiscape.scene.loader import MAX_COORDINATE_M

    coordinates = values[:4] + values[6:7] if kind == "ground" else values[:6]
    if any(abs(v) > MAX_COORDINATE_M for v in coordinates):
        raise InputError(f"--grid {text!r}: coordinates must lie within {MAX_COORDINATE_M:.0e} m "
                         "(the scene's coordinate bound)")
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
        extent = (x0, x1, y0, y1) if x1 > x0 and y1 > y0 else None  # a mirrored grid gets no metric axes
        return Grid(pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)), (ny, nx), "ground", extent)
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


def building_footprints(scene, extent, min_height_m=2.0, min_wall_share=0.25, max_share=0.5, min_plan_m2=4.0):
    """Outlines (list of (k, 2) arrays, world x, y metres) of the scene's buildings seen from
    above: each object's convex hull in plan, for objects that look like buildings (at least
    `min_height_m` tall, with at least `min_wall_share` of their area in vertical walls, so
    that trees and cars are left out) and at least `min_plan_m2` in plan (not a pole), reach into
    `extent` (west, east, south, north) and span at most `max_share` of its width (terrain and
    ground sheets are not buildings)."""
    from scipy.spatial import ConvexHull, QhullError

    x0, x1, y0, y1 = extent
    corners = scene.vertices[scene.triangles]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    wall = np.abs(cross[:, 2]) < 0.05 * np.maximum(np.linalg.norm(cross, axis=1), 1e-300)
    out = []
    if not len(scene.triangles):
        return out
    order = np.argsort(scene.triangle_object, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(scene.triangle_object[order]) != 0])
    for mine in np.split(order, starts[1:]):  # each object's triangles
        v = scene.vertices[np.unique(scene.triangles[mine])]
        lo, hi = v.min(0), v.max(0)
        if (hi[2] - lo[2] < min_height_m or hi[0] < x0 or lo[0] > x1 or hi[1] < y0 or lo[1] > y1
                or max(hi[0] - lo[0], hi[1] - lo[1]) > max_share * max(x1 - x0, y1 - y0)
                or area[mine][wall[mine]].sum() < min_wall_share * area[mine].sum()):
            continue
        try:
            hull = ConvexHull(v[:, :2])
        except QhullError:  # a vertical sheet: a segment in plan
            continue
        if hull.volume >= min_plan_m2:  # (a 2-D hull's volume is its area)
            out.append(v[hull.vertices, :2])
    return out


def _scale_length(width_m):
    """A round length (1, 2 or 5 x 10^k) at most a fifth of `width_m` (a scale bar's length in
    metres; a legend's step)."""
    target = width_m / 5.0
    exp = 10.0 ** np.floor(np.log10(target))
    return max(m * exp for m in (1, 2, 5) if m * exp <= target * 1.0001) if target > 0 else 1.0


def map_image(values, shape, cell_px=None, unit="lx", vmax=None, contours=(), title=None, inside=None, extent=None,
              footprints=(), vmin=0.0):
    """(rows, cols, 3) uint8 false-colour map of `values` (n,) on `shape` (rows, cols), drawn with
    matplotlib: cells of `cell_px` pixels (default: the map about 480 px a side), a colour bar in
    `unit` (`vmin` to `vmax`, default the largest value rounded up; ``vmin="data"``: from the
    smallest value rounded down, so that the legend spans the data's own range), black contour
    lines labelled at the levels in `contours`, and an optional title above. `inside` (n,) bool:
    receivers inside solids, drawn grey, keyed "inside" under the map, and left out of the colour
    bar's range and of the contour lines. `extent` (west, east, south, north) metres of a ground
    grid: axes in metres, a north arrow and a scale bar, and `footprints` (outlines in plan, e.g.
    `building_footprints`) drawn over the map."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    rows, cols = shape
    cell = cell_px or max(1, min(16, 480 // max(rows, cols)))
    values = np.asarray(values, float).reshape(rows, cols)
    inside = np.zeros((rows, cols), bool) if inside is None else np.asarray(inside, bool).reshape(rows, cols)
    shown = values[~inside]
    if isinstance(vmin, str):  # the data's own range, in round steps
        low, high = (float(shown.min()), float(shown.max())) if shown.size else (0.0, 1.0)
        high = high if vmax is None else float(vmax)
        step = _scale_length(5.0 * max(high - low, 1e-9) / 5.0) if high > low else max(abs(high), 1.0) / 5.0
        vmin = np.floor(low / step + 1e-9) * step
        vmax = max(np.ceil(high / step - 1e-9) * step, vmin + step) if vmax is None else float(vmax)
        ticks = np.arange(vmin, vmax + step / 2, step)
    else:
        vmax = nice_max(float(shown.max()) if shown.size else 0.0) if vmax is None else float(vmax)
        ticks = np.linspace(float(vmin), vmax, 6)
    vmin = float(vmin)
    data = np.ma.array(values, mask=inside)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=INSIDE_GREY)
    dpi, w, h = 100, cols * cell, rows * cell
    if extent is not None:  # metric axes: room for their labels, and a square metre stays square
        x0, x1, y0, y1 = extent
        h = max(1, int(round(w * (y1 - y0) / (x1 - x0))))
    top, bottom, left, right = (28 if title else 10), (56 if extent is not None else 26), (60 if extent is not None else 10), 120
    height = max(h, 140)
    fig = Figure(figsize=((left + w + right) / dpi, (top + height + bottom) / dpi), dpi=dpi)
    fig_w, fig_h = left + w + right, top + height + bottom
    ax = fig.add_axes([left / fig_w, (bottom + height - h) / fig_h, w / fig_w, h / fig_h])
    box = (0, cols, rows, 0) if extent is None else (x0, x1, y0, y1)
    image = ax.imshow(data, cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest", extent=box, aspect="auto")
    if extent is None:
        ax.set_axis_off()
        xs, ys, grid_data = np.arange(cols) + 0.5, np.arange(rows) + 0.5, data
    else:
        xs = x0 + (np.arange(cols) + 0.5) * (x1 - x0) / cols
        ys = y0 + (np.arange(rows) + 0.5) * (y1 - y0) / rows
        grid_data = data[::-1]  # rows run north to south; contour wants y increasing
        ax.set_xlabel("x (m, east)", fontsize=8)
        ax.set_ylabel("y (m, north)", fontsize=8)
        ax.tick_params(labelsize=7)
        for outline in footprints:
            ring = np.vstack([outline, outline[:1]])
            ax.plot(ring[:, 0], ring[:, 1], color="white", linewidth=1.6)
            ax.plot(ring[:, 0], ring[:, 1], color="black", linewidth=0.7)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.annotate("N", xy=(0.93, 0.95), xytext=(0.93, 0.80), xycoords="axes fraction", ha="center", va="center",
                    fontsize=9, fontweight="bold", color="white",
                    arrowprops={"arrowstyle": "-|>", "color": "white", "linewidth": 1.5})
        length = _scale_length(x1 - x0)
        sx, sy = x0 + 0.05 * (x1 - x0), y0 + 0.05 * (y1 - y0)
        ax.plot([sx, sx + length], [sy, sy], color="white", linewidth=3.0, solid_capstyle="butt")
        ax.plot([sx, sx + length], [sy, sy], color="black", linewidth=1.0, solid_capstyle="butt")
        ax.text(sx + length / 2, sy + 0.02 * (y1 - y0), f"{length:g} m", ha="center", va="bottom", fontsize=7,
                color="white")
    if contours and shown.size:
        levels = sorted(float(c) for c in contours)
        lines = ax.contour(xs, ys, grid_data, levels=levels, colors="black", linewidths=1.0)
        if lines.allsegs and any(len(seg) for seg in lines.allsegs):
            suffix = {"h": " h", "%": "%"}.get(unit, "")
            ax.clabel(lines, fmt=lambda v: f"{v:g}{suffix}", fontsize=8, inline=True)
    bar = fig.add_axes([(left + w + 14) / fig_w, (bottom + 10) / fig_h, 14 / fig_w, (height - 20) / fig_h])
    colour_bar = fig.colorbar(image, cax=bar, ticks=ticks)
    colour_bar.ax.set_yticklabels([_label(v, vmax) for v in ticks], fontsize=8)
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


#: Receiver mesh files (read and written through trimesh).
MESH_FORMATS = (".ply", ".obj", ".stl", ".off", ".glb", ".gltf")
RESULT_MESH_FORMATS = (".ply", ".glb")


@dataclass
class ReceiverMesh:
    """Receivers at a mesh's vertices: vertices (n, 3) world metres, faces (f, 3), unit
    vertex normals (n, 3) (area-weighted means of the faces')."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    path: str


def read_receiver_mesh(path) -> ReceiverMesh:
    """A mesh of receivers (a facade, a roof, terrain) from any format trimesh reads; several
    parts are joined. An InputError names the file if it is missing, unreadable, has no faces
    or has vertices on no face (they have no normal)."""
    from pathlib import Path

    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"--mesh {path}: file not found")
    if path.suffix.lower() not in MESH_FORMATS:
        raise InputError(f"--mesh {path}: expected one of {', '.join(MESH_FORMATS)}")
    try:
        loaded = trimesh.load(str(path), process=False, force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh's loaders raise many kinds
        raise InputError(f"--mesh {path}: cannot be read ({type(exc).__name__}: {' '.join(str(exc).split())[:100]})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"--mesh {path}: no triangles")
    vertices, faces = np.asarray(loaded.vertices, float), np.asarray(loaded.faces, np.int64)
    if not np.isfinite(vertices).all():
        raise InputError(f"--mesh {path}: a vertex coordinate is not finite")
    used = np.zeros(len(vertices), bool)
    used[faces.ravel()] = True
    if not used.all():
        raise InputError(f"--mesh {path}: {int((~used).sum())} vertices are on no face (they have no normal)")
    corners = vertices[faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])  # area-weighted
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1)
    if (length == 0).any():
        raise InputError(f"--mesh {path}: {int((length == 0).sum())} vertices lie only on degenerate faces")
    return ReceiverMesh(vertices, faces, normals / length[:, None], str(path))


def write_result_mesh(path, mesh: ReceiverMesh, header, columns, colour_by, unit=""):
    """The receiver mesh with the results: every numeric column as a float32 vertex attribute
    (PLY properties, or glTF attributes with the underscore glTF asks of custom ones) and
    vertex colours in viridis over column `colour_by`'s range (atomically)."""
    import trimesh

    from lumiscape.output import atomic_path

    flat = [c for col in columns for c in (np.asarray(col).T if np.asarray(col).ndim == 2 else [np.asarray(col)])]
    named = {name: np.asarray(col, np.float32) for name, col in zip(header, flat)
             if name not in ("x", "y", "z", "nx", "ny", "nz")}  # positions and normals are the mesh's own
    if colour_by not in named:
        raise InputError(f"--colour-by {colour_by!r}: expected one of {', '.join(named)}")
    values = named[colour_by].astype(float)
    low, high = float(np.nanmin(values)), float(np.nanmax(values))
    rgb = colour((values - low) / (high - low) if high > low else np.zeros_like(values), 1.0)
    out = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    out.visual.vertex_colors = np.column_stack([np.round(255 * rgb).astype(np.uint8), np.full(len(rgb), 255, np.uint8)])
    for name, col in named.items():
        out.vertex_attributes[name] = col
    suffix = str(path).lower().rsplit(".", 1)[-1]
    with atomic_path(path) as tmp:
        out.export(str(tmp), file_type=suffix)


def surfaces_from_above(vertices, triangles, xy, chunk=4096):
    """(z (n,), normal (n, 3), hit (n,) bool): where a vertical ray down through each of the
    points `xy` (n, 2) (world metres) first meets the triangles (the highest surface above it:
    terrain, a roof), with that triangle's unit normal turned up. Exact 2-D point-in-triangle
    tests and barycentric heights (float64); each triangle meets only the points in its plan
    bounding box."""
    v = np.asarray(vertices, float)
    tri = np.asarray(triangles, np.int64)
    xy = np.asarray(xy, float)
    z = np.full(len(xy), -np.inf)
    best = np.full(len(xy), -1, np.int64)
    order = np.lexsort((xy[:, 1], xy[:, 0]))
    sx = xy[order, 0]
    for s in range(0, len(tri), chunk):
        c = v[tri[s:s + chunk]]
        lo, hi = c[:, :, :2].min(1), c[:, :, :2].max(1)
        first, last = np.searchsorted(sx, lo[:, 0], "left"), np.searchsorted(sx, hi[:, 0], "right")
        count = last - first
        owner = np.repeat(np.arange(len(c)), count)
        pts = order[np.repeat(first, count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)]
        p = xy[pts]
        keep = (p[:, 1] >= lo[owner, 1]) & (p[:, 1] <= hi[owner, 1])
        owner, pts, p = owner[keep], pts[keep], p[keep]
        a, b, d = c[owner, 0], c[owner, 1], c[owner, 2]
        det = (b[:, 0] - a[:, 0]) * (d[:, 1] - a[:, 1]) - (d[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
        ok = np.abs(det) > 1e-12  # a vertical triangle has no plan area: the others meet the ray
        with np.errstate(divide="ignore", invalid="ignore"):
            u = ((p[:, 0] - a[:, 0]) * (d[:, 1] - a[:, 1]) - (d[:, 0] - a[:, 0]) * (p[:, 1] - a[:, 1])) / det
            w = ((b[:, 0] - a[:, 0]) * (p[:, 1] - a[:, 1]) - (p[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
        ok &= (u >= 0) & (w >= 0) & (u + w <= 1)
        height = a[:, 2] + u * (b[:, 2] - a[:, 2]) + w * (d[:, 2] - a[:, 2])
        ok &= height > z[pts]
        # the highest hit per point within this chunk, then against the others
        sel = np.nonzero(ok)[0]
        if len(sel):
            rank = np.lexsort((height[sel], pts[sel]))
            sel = sel[rank]
            last_of = np.r_[pts[sel][1:] != pts[sel][:-1], True]
            sel = sel[last_of]
            higher = height[sel] > z[pts[sel]]
            z[pts[sel][higher]] = height[sel][higher]
            best[pts[sel][higher]] = s + owner[sel][higher]
    hit = best >= 0
    normal = np.tile([0.0, 0.0, 1.0], (len(xy), 1))
    if hit.any():
        c = v[tri[best[hit]]]
        n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        normal[hit] = n * np.where(n[:, 2:3] < 0, -1.0, 1.0)
    return z, normal, hit
