"""Shadow studies as planning submissions show them (issue: annual studies, item 6): the
frames of a time window as an animation, and a shadow-range plan, the shadows of every step
drawn over a top view in one colour per time.

The plan's shadows are computed, not drawn from the images: a grid of points on the scene's
surfaces seen from above (`maps.surfaces_from_above`, 5 cm up their normals), and at each
step the sun's visible fraction there (the layer-3 passes of paper §3 (1)); a point is in
shadow where less than half of the disc is visible, and each step's shadow is outlined at
that level. Frame: world metres, x east, y north.
"""
from __future__ import annotations

import numpy as np

from lumiscape.errors import InputError

#: Height of the plan's points over the surfaces, metres (as a receiver on the ground).
PLAN_LIFT_M = 0.05


def plan_points(scene, grid):
    """(points (n, 3), normals (n, 3)) of a ground `maps.Grid` moved onto the scene's
    surfaces (the highest one under each point), `PLAN_LIFT_M` up their normals."""
    from lumiscape.studies.maps import surfaces_from_above

    z, normals, hit = surfaces_from_above(scene.vertices, scene.triangles, grid.points[:, :2])
    points = grid.points.copy()
    points[hit, 2] = z[hit]
    return points + PLAN_LIFT_M * normals, normals


def shadow_fractions(gl, scene, box_settings, options, times, points, normals) -> np.ndarray:
    """(steps, n) the sun's visible fraction at the plan's points at each time (aware
    datetimes); 0 with the sun down."""
    from lumiscape.render.points import sun_visible_fractions
    from lumiscape.render.timings import Timings
    from lumiscape.sky.sun import solar_positions
    from lumiscape.box.lighting import sun_only_illumination
    from lumiscape.culling.candidates import point_candidates

    out = np.zeros((len(times), len(points)))
    for k, sun in enumerate(solar_positions(scene.latitude, scene.longitude, times, scene.elevation)):
        if sun.altitude_deg <= 0:
            continue
        illum = sun_only_illumination(box_settings, sun.altitude_deg, sun.azimuth_deg, sun.distance_au)
        out[k] = sun_visible_fractions(gl, scene, illum, points, normals, options, Timings(),
                                       candidates=point_candidates(scene, illum.box, options, points, normals))
    return out


def shadow_plan_image(fractions, grid, times, footprints=(), title=None) -> np.ndarray:
    """(rows, cols, 3) uint8: the plan (north up, axes in metres, a north arrow and a scale
    bar) with each step's shadow (fraction < 0.5) filled lightly and outlined in its own
    colour, a legend of the times, and `footprints` over them."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from lumiscape.studies.maps import _scale_length

    if grid.extent is None:
        raise InputError("--shadow-plan: the plan grid must run west to east and south to north "
                         "(ground:X0,Y0,X1,Y1,NX,NY with X0 < X1 and Y0 < Y1)")
    x0, x1, y0, y1 = grid.extent
    rows, cols = grid.shape
    xs = x0 + (np.arange(cols) + 0.5) * (x1 - x0) / cols
    ys = y0 + (np.arange(rows) + 0.5) * (y1 - y0) / rows
    width = 560
    height = int(round(width * (y1 - y0) / (x1 - x0)))
    left, right, top, bottom = 60, 150, 28, 50
    fig_w, fig_h = left + width + right, top + height + bottom
    fig = Figure(figsize=(fig_w / 100, fig_h / 100), dpi=100)
    ax = fig.add_axes([left / fig_w, bottom / fig_h, width / fig_w, height / fig_h])
    ax.set_facecolor((0.93, 0.93, 0.90))
    import matplotlib

    colours = matplotlib.colormaps["plasma"](np.linspace(0.05, 0.9, max(len(times), 1)))
    handles = []
    for k, when in enumerate(times):
        shade = (fractions[k] < 0.5).reshape(rows, cols)[::-1].astype(float)  # rows run north to south
        if shade.any():
            ax.contourf(xs, ys, shade, levels=[0.5, 1.5], colors=[colours[k]], alpha=0.18)
            ax.contour(xs, ys, shade, levels=[0.5], colors=[colours[k]], linewidths=1.4)
        handles.append(Line2D([], [], color=colours[k], linewidth=2, label=when.strftime("%H:%M")))
    for outline in footprints:
        ring = np.vstack([outline, outline[:1]])
        ax.fill(ring[:, 0], ring[:, 1], color=(0.35, 0.35, 0.35), linewidth=0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x (m, east)", fontsize=8)
    ax.set_ylabel("y (m, north)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.annotate("N", xy=(0.94, 0.96), xytext=(0.94, 0.82), xycoords="axes fraction", ha="center", va="center",
                fontsize=9, fontweight="bold", arrowprops={"arrowstyle": "-|>", "color": "black", "linewidth": 1.5})
    length = _scale_length(x1 - x0)
    sx, sy = x0 + 0.05 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    ax.plot([sx, sx + length], [sy, sy], color="black", linewidth=2.0, solid_capstyle="butt")
    ax.text(sx + length / 2, sy + 0.015 * (y1 - y0), f"{length:g} m", ha="center", va="bottom", fontsize=7)
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=((left + width + 10) / fig_w, 1 - top / fig_h),
               frameon=False, fontsize=8, title="shadow at", title_fontsize=8)
    if title:
        fig.text(left / fig_w, 1 - 6 / fig_h, title, ha="left", va="top", fontsize=9)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.ascontiguousarray(np.asarray(canvas.buffer_rgba())[..., :3])


def write_animation(path, frames, labels, seconds_per_frame=0.8):
    """An animated GIF (or MP4, with imageio-ffmpeg) of 8-bit frames (list of (rows, cols, 3)),
    each with its label (a time) written in its corner; atomically."""
    from pathlib import Path

    import imageio.v3 as iio
    from PIL import Image, ImageDraw

    from lumiscape.output import atomic_path

    marked = []
    for frame, label in zip(frames, labels):
        image = Image.fromarray(np.asarray(frame, np.uint8))
        draw = ImageDraw.Draw(image)
        draw.rectangle([4, 4, 8 + 7 * len(label), 20], fill=(0, 0, 0))
        draw.text((7, 6), label, fill=(255, 255, 255))
        marked.append(np.asarray(image))
    suffix = Path(path).suffix.lower()
    if suffix == ".mp4":
        import importlib.util

        if importlib.util.find_spec("imageio_ffmpeg") is None:
            raise InputError(f"--animation {path}: MP4 needs imageio-ffmpeg (pip install 'lumiscape[video]'); "
                             "or give a .gif")
    with atomic_path(path) as tmp:
        if suffix == ".gif":
            iio.imwrite(tmp, np.stack(marked), extension=".gif", duration=int(1000 * seconds_per_frame), loop=0)
        else:
            iio.imwrite(tmp, np.stack(marked), extension=".mp4", fps=1.0 / seconds_per_frame)
