"""Command line : ``lumiscape render | irradiance | season | study | sun | sky | info``.

Exit status: 0 on success, 2 for bad input (one line on standard error), 1 for an internal
failure (one line; set LUMISCAPE_DEBUG=1 for the traceback).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

from lumiscape.errors import InputError
from lumiscape.gpu.context import BACKENDS

PROG = "lumiscape"
CLI_SITE_NAMES = ("--lat", "--lon", "--elevation")


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse takes "-1e6" for an option (its pattern knows only -1 and -1.5): accept
        # every float, so that `--elevation -1e6` works without "=".
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message):  # one line, exit 2 (argparse prints usage over several lines)
        raise InputError(f"{self.prog}: {message}")


def _common(p, scene=True):
    if scene:
        p.add_argument("scene", help="scene file (TOML)")
        p.add_argument("--method", choices=("proposed", "conventional"),
                       help="occlusion method (default: the scene's render.method, else proposed)")
        p.add_argument("--gl", choices=BACKENDS, help="GL backend (default: $LUMISCAPE_GL, else egl)")
        p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                       help="override a scene-file value (repeatable)")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.add_argument("--quality", choices=("draft", "default", "accurate"),
                       help="element-grid preset (benchmarks/accuracy.py): replaces the scene's values; --set still overrides it")


def build_parser():
    from lumiscape import __version__

    parser = _Parser(prog=PROG, description="Headless OpenGL renderer of outdoor scenes under a physical sun and clear sky.")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    r = sub.add_parser("render", help="render a scene to an image (PNG or EXR)")
    _common(r)
    r.add_argument("-o", "--output", required=True, help="OUT.png or OUT.exr")
    r.add_argument("--width", type=int, help="image width in pixels (default: the scene's camera.width, else 640)")
    r.add_argument("--height", type=int, help="image height in pixels (default: the scene's camera.height, else 480)")
    r.add_argument("--stats", help="write Table 1 timings and counts to this JSON file")
    r.add_argument("--date", help="a shadow study: render one frame per step of a time window on this date (YYYY-MM-DD)")
    r.add_argument("--from", dest="start", help="with --date: first time of day HH:MM (default 09:00)")
    r.add_argument("--to", dest="end", help="with --date: last time of day HH:MM (default 15:00)")
    r.add_argument("--step", help="with --date: time step (default 1h)")
    r.add_argument("--solar-time", action="store_true", help="with --date: --from and --to are true solar time")
    r.add_argument("--animation", help="with --date: also an animated OUT.gif (or .mp4, with imageio-ffmpeg) of the frames")
    r.add_argument("--shadow-plan", help="with --date: also a PNG plan of every step's shadow in its own colour")
    r.add_argument("--plan-grid", help="with --shadow-plan: ground:X0,Y0,X1,Y1,NX,NY (default: the scene's extent, 200 x 200)")
    i = sub.add_parser("irradiance", help="sky and sun irradiance at points from a CSV")
    _common(i)
    _receiver_args(i)
    i.add_argument("--map", help="with --grid: also write a false-colour PNG of the illuminance in lux")
    i.add_argument("-o", "--output", help="output CSV (default: standard output)")
    i.add_argument("--stats", help="write timings and counts to this JSON file")
    for name, helptext in (("sun", "sun position"), ("sky", "sky and sun energies with the seasonal correction")):
        s = sub.add_parser(name, help=helptext)
        s.add_argument("--lat", type=float, required=True, help="latitude, degrees north (-90 to 90)")
        s.add_argument("--lon", type=float, required=True, help="longitude, degrees east (-180 to 360)")
        s.add_argument("--time", required=True, help="ISO 8601 local time with a UTC offset, or give --timezone")
        s.add_argument("--timezone", help="IANA time zone of --time, e.g. Asia/Tokyo")
        s.add_argument("--elevation", type=float, default=0.0, help="site elevation, metres above sea level (default 0)")
        s.add_argument("--json", action="store_true", help="print JSON instead of text")
        if name == "sky":
            s.add_argument("--P", type=float, help="atmospheric transmittance (default: Linke climatology)")
    se = sub.add_parser("season", help="the same view at the same sun altitude on several dates (Figs. 6-7)")
    _common(se)
    se.add_argument("--dates", nargs="+", required=True, help="dates YYYY-MM-DD to compare with the scene's own")
    se.add_argument("-o", "--output", required=True, help="output folder for the images, sheet.png and colours.csv")
    se.add_argument("--width", type=int, help="image width in pixels (default: the scene's)")
    se.add_argument("--height", type=int, help="image height in pixels (default: the scene's)")
    se.add_argument("--afternoon", action="store_true", help="match the altitude in the afternoon (default: morning)")
    st = sub.add_parser("study", help="shadow-hours, daily irradiation and sky factor over a time window (Dask)")
    _common(st)
    _receiver_args(st)
    st.add_argument("--date", help="YYYY-MM-DD (default: the scene's date)")
    st.add_argument("--from", dest="start", default="00:00", help="first time of day HH:MM (default 00:00)")
    st.add_argument("--to", dest="end", default="24:00", help="last time of day HH:MM (default 24:00)")
    st.add_argument("--step", default="10min", help="time step: 10min, 600s, 0.5h (default 10min)")
    st.add_argument("--solar-time", action="store_true", help="--from and --to are true solar time, not clock time")
    st.add_argument("--max-steps", type=int, default=None,
                    help="most time steps to run (default 1441, one a minute over a day); each is a full set of passes")
    st.add_argument("-o", "--output", required=True, help="output CSV, one row per receiver")
    st.add_argument("--maps", help="with --grid: folder for false-colour PNG maps")
    st.add_argument("--contours", default="2,3,4,5", help="hour values for contour lines on the hour maps (default 2,3,4,5)")
    st.add_argument("--workers", type=int, help="local Dask worker processes (default: one per core; 0: no Dask)")
    st.add_argument("--scheduler", help="address of an existing Dask scheduler (tcp://HOST:PORT) instead of a local cluster")
    st.add_argument("--retries", type=int, default=2, help="retries of a failed step (default 2)")
    st.add_argument("--cache", help="folder for finished steps, to resume from (default: OUTPUT.steps beside the CSV)")
    st.add_argument("--no-resume", action="store_true", help="compute every step again, ignoring the cache")
    st.add_argument("--stats", help="write timings and counts to this JSON file")
    st.add_argument("--weather", help="EPW or TMY3 file: an annual study of its hours (all-weather skies, BRE 209 "
                                      "metrics) instead of one day; default: the scene's site.weather")
    st.add_argument("--hourly", help="with a weather file: also write each hour's E_sky, E_sun and sun fraction "
                                     "per receiver to this .npz (columns of float32)")
    st.add_argument("--key-days", type=int, default=None,
                    help="with a weather file: days between the sun path's key days (default 8)")
    info = sub.add_parser("info", help="GL backend, renderer and limits")
    info.add_argument("--gl", choices=BACKENDS, help="GL backend to start (default: $LUMISCAPE_GL, else egl)")
    return parser


def _load(args):
    from lumiscape.render.options import options_from_config
    from lumiscape.scene.loader import blame_source, load_scene

    from lumiscape.render.options import QUALITY_PRESETS

    preset = QUALITY_PRESETS[args.quality] if args.quality else None
    from lumiscape.sky.settings import check_atmosphere

    scene = load_scene(args.scene, args.overrides, preset)
    with blame_source(scene.path, args.overrides):
        check_atmosphere(scene)
        box, options = options_from_config(scene.section("render"), args.method)
    return scene, box, options


def _check_writable(path, formats):
    from lumiscape.output import check_output_path

    return None if path is None else check_output_path(path, formats)


def _write_json(path, data):
    from lumiscape.output import atomic_path

    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(data, indent=2, default=float) + "\n")


def cmd_render(args):
    from lumiscape.scene.camera import Camera
    from lumiscape.gpu import create_context
    from lumiscape.output import image_attributes, write_render
    from lumiscape.render.pipeline import path_cameras, render
    from lumiscape.scene.loader import blame_source

    out = _check_writable(args.output, (".png", ".exr"))
    _check_writable(args.stats, (".json",))
    window_flags = {"--from": args.start, "--to": args.end, "--step": args.step, "--animation": args.animation,
                    "--shadow-plan": args.shadow_plan, "--plan-grid": args.plan_grid,
                    "--solar-time": args.solar_time or None}
    if args.date is None:
        for flag, value in window_flags.items():
            if value is not None:
                raise InputError(f"{flag}: only with --date (a shadow study over a time window)")
    _check_writable(args.animation, (".gif", ".mp4"))
    if args.animation and args.animation.lower().endswith(".mp4"):
        import importlib.util

        if importlib.util.find_spec("imageio_ffmpeg") is None:  # said before any frame is rendered
            raise InputError(f"--animation {args.animation}: MP4 needs imageio-ffmpeg "
                             "(pip install 'lumiscape[video]'); or give a .gif")
    _check_writable(args.shadow_plan, (".png",))
    if args.plan_grid is not None and args.shadow_plan is None:
        raise InputError("--plan-grid: only with --shadow-plan")
    scene, box, options = _load(args)
    with blame_source(scene.path, args.overrides):
        cameras = path_cameras(scene, args.width, args.height)
        camera = None if cameras else Camera.from_config(scene.section("camera"), args.width, args.height)
    if args.date is not None:
        if cameras:
            raise InputError("--date: a shadow study keeps the camera fixed; the scene has a camera path")
        return _render_window(args, out, scene, box, options, camera)
    if cameras:
        return _render_frames(args, out, scene, box, options, cameras)
    gl = create_context(args.gl)
    result = render(gl, scene, camera, box, options, quiet=args.quiet)
    t0 = time.perf_counter()
    write_render(out, result.radiance, result.layers(), result.white_radiance, options.exposure,
                 image_attributes(result.provenance, camera, scene.time))
    timings = result.stats["timings"]
    timings["other"] += time.perf_counter() - t0
    timings["total"] += time.perf_counter() - t0
    if args.stats:
        _write_json(args.stats, result.stats)
    if not args.quiet:
        print(f"wrote {out} ({camera.width}x{camera.height}, {scene.n_polygons} polygons, "
              f"{options.method}, {timings['total']:.1f} s)", file=sys.stderr)
    gl.release()
    return 0


def _render_window(args, out, scene, box, options, camera):
    """A shadow study: one frame per step of a time window with the camera fixed (OUT_0000.png
    ...), the frames on one exposure, and with --animation and --shadow-plan the GIF/MP4 and
    the plan."""
    import datetime as dt

    from lumiscape.gpu import create_context
    from lumiscape.output import display_image, image_attributes, write_render
    from lumiscape.render.pipeline import moment_illumination, render
    from lumiscape.studies.study import StudyWindow, parse_clock, parse_step

    try:
        date = dt.date.fromisoformat(args.date)
    except ValueError:
        raise InputError(f"--date {args.date!r}: expected YYYY-MM-DD") from None
    step = parse_step(args.step or "1h")
    start, end = parse_clock(args.start or "09:00", "--from"), parse_clock(args.end or "15:00", "--to")
    window = StudyWindow.build(date, start, end, step, scene.time.tzinfo, scene.latitude, scene.longitude,
                               args.solar_time, max_steps=97)
    plan_grid = None
    if args.shadow_plan:
        from lumiscape.studies.maps import parse_grid

        if args.plan_grid:
            plan_grid = parse_grid(args.plan_grid)
        else:
            lo, hi = scene.vertices.min(0), scene.vertices.max(0)
            plan_grid = parse_grid(f"ground:{lo[0]},{lo[1]},{hi[0]},{hi[1]},200,200")
        if plan_grid.kind != "ground":
            raise InputError(f"--plan-grid {args.plan_grid}: expected ground:X0,Y0,X1,Y1,NX,NY")
    gl = create_context(args.gl)
    results = []
    for when in window.times:
        results.append(render(gl, scene, camera, box, options, quiet=args.quiet,
                              illumination=moment_illumination(scene, box, when)))
        if not args.quiet:
            print(f"rendered {when.isoformat()} ({results[-1].stats['timings']['total']:.1f} s)", file=sys.stderr)
    white = max(r.white_radiance for r in results)  # one exposure for every frame: the light changes, not the camera
    frames = []
    for k, (when, result) in enumerate(zip(window.times, results)):
        path = out.with_name(f"{out.stem}_{k:04d}{out.suffix}")
        write_render(path, result.radiance, result.layers(), white, options.exposure,
                     image_attributes(result.provenance, camera, when))
        frames.append(display_image(result.radiance, white, options.exposure))
    labels = [t.strftime("%H:%M") for t in window.times]  # one date: the time of day tells the frames apart
    if args.animation:
        from lumiscape.studies.shadows import write_animation

        write_animation(args.animation, frames, labels)
    if plan_grid is not None:
        from lumiscape.output import write_image
        from lumiscape.studies.maps import building_footprints
        from lumiscape.studies.shadows import plan_points, shadow_fractions, shadow_plan_image
        import OpenImageIO as oiio

        points, normals = plan_points(scene, plan_grid)
        fractions = shadow_fractions(gl, scene, box, options, window.times, points, normals)
        image = shadow_plan_image(fractions, plan_grid, window.times, building_footprints(scene, plan_grid.extent),
                                  title=f"shadows on {date.isoformat()} ({clock_name_of(scene)})")
        write_image(args.shadow_plan, image, ["R", "G", "B"], oiio.UINT8)
    if args.stats:
        _write_json(args.stats, {"frames": [{"time": t.isoformat(), "timings": r.stats["timings"]}
                                            for t, r in zip(window.times, results)], "method": options.method})
    if not args.quiet:
        print(f"wrote {len(results)} frames {out.stem}_0000{out.suffix} ..."
              + (f", {args.animation}" if args.animation else "") + (f", {args.shadow_plan}" if args.shadow_plan else ""),
              file=sys.stderr)
    gl.release()
    return 0


def clock_name_of(scene):
    """The scene's clock in a few words (its zone, or its fixed UTC offset)."""
    from lumiscape.scene.site import clock_name

    return clock_name(scene.time.tzinfo).split(" (")[0]


def _render_frames(args, out, scene, box, options, cameras):
    """A camera path: OUT_0000.png, OUT_0001.png, ... and per-frame stats."""
    from lumiscape.gpu import create_context
    from lumiscape.output import image_attributes, write_render
    from lumiscape.render.pipeline import render_path

    gl = create_context(args.gl)
    frames = []
    for k, result in render_path(gl, scene, cameras, box, options, quiet=args.quiet):
        path = out.with_name(f"{out.stem}_{k:04d}{out.suffix}")
        write_render(path, result.radiance, result.layers(), result.white_radiance, options.exposure,
                     image_attributes(result.provenance, result.camera, scene.time))
        frames.append({"frame": k, "file": str(path), "index_seconds": result.stats["index_seconds"],
                       "timings": result.stats["timings"], "counts": result.stats["counts"]})
        if not args.quiet:
            print(f"wrote {path} (index {result.stats['index_seconds']:.3f} s, total "
                  f"{result.stats['timings']['total']:.1f} s)", file=sys.stderr)
    if args.stats:
        _write_json(args.stats, {"frames": frames, "method": options.method, "gl": gl.info()})
    gl.release()
    return 0


def read_points_csv(path):
    """(points (n, 3), normals (n, 3) unit) from a CSV with header x,y,z,nx,ny,nz."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError(f"{path}: points file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None
    if not rows:
        raise InputError(f"{path}: empty (expected a header x,y,z,nx,ny,nz)")
    header = [h.strip() for h in rows[0]]
    need = ["x", "y", "z", "nx", "ny", "nz"]
    missing = [h for h in need if h not in header]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)} (header must have x,y,z,nx,ny,nz)")
    cols = [header.index(h) for h in need]
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            values = [float(row[c]) for c in cols]
        except (ValueError, IndexError):
            raise InputError(f"{path}: line {line}: expected numbers in x,y,z,nx,ny,nz") from None
        if not all(np.isfinite(values)):
            raise InputError(f"{path}: line {line}: NaN or Inf")
        normal = unit_vector(values[3:])
        if normal is None:
            raise InputError(f"{path}: line {line}: normal (nx, ny, nz) is zero")
        data.append(values[:3] + list(normal))
    if not data:
        raise InputError(f"{path}: no points")
    arr = np.array(data)
    return arr[:, :3], arr[:, 3:]


def unit_vector(v):
    """`v` (3,) scaled to unit length, or None for a zero vector; scaled by its largest
    component first, so that (0, 0, 1e308) or (1e-320, 0, 0) do not overflow or underflow."""
    v = np.asarray(v, float)
    big = np.abs(v).max()
    if big == 0 or not np.isfinite(big):
        return None
    v = v / big
    return v / np.linalg.norm(v)


def _receivers(args):
    """(points, normals, grid or None) from ``--grid``, ``--mesh`` (its vertices) or ``--points``."""
    if getattr(args, "mesh", None) is not None:
        from lumiscape.studies.maps import read_receiver_mesh

        args.receiver_mesh = read_receiver_mesh(args.mesh)
        return _within_bound(args.receiver_mesh.vertices, str(args.mesh)), args.receiver_mesh.normals, None
    if args.grid is not None:
        from lumiscape.studies.maps import parse_grid

        grid = parse_grid(args.grid)
        return grid.points, grid.normals, grid
    points, normals = read_points_csv(args.points)
    return _within_bound(points, str(args.points)), normals, None


def _within_bound(points, source):
    """`points` (n, 3), or an InputError naming the first receiver beyond the scene's coordinate
    bound (`loader.MAX_COORDINATE_M`), where float32 geometry and the passes lose all precision."""
    from lumiscape.scene.loader import MAX_COORDINATE_M

    far = np.nonzero(~(np.abs(points) <= MAX_COORDINATE_M).all(axis=1))[0]
    if len(far):
        k = int(far[0])
        raise InputError(f"{source}: receiver {k + 1} at ({', '.join(f'{v:g}' for v in points[k])}) m lies beyond "
                         f"the coordinate bound of {MAX_COORDINATE_M:.0e} m")
    return points


def _receiver_args(p):
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--points", help="CSV with header x,y,z,nx,ny,nz (world metres)")
    where.add_argument("--grid", help="ground:X0,Y0,X1,Y1,NX,NY[,Z] or facade:X0,Y0,X1,Y1,Z0,Z1,NU,NV")
    where.add_argument("--mesh", help="receivers at the vertices of a mesh (PLY, OBJ, STL, OFF, glTF), with its normals")
    p.add_argument("--mesh-out", help="with --mesh: the same mesh with the results as vertex attributes and "
                                      "colours (.ply or .glb)")
    p.add_argument("--colour-by", help="with --mesh-out: the column that colours the mesh (default "
                                       f"{_default_colour(p.prog)})")


def _default_colour(prog):
    """The column a result mesh is coloured by unless --colour-by says otherwise."""
    return "lux" if prog.endswith("irradiance") else "sun_hours"


def cmd_irradiance(args):
    from lumiscape.gpu import create_context
    from lumiscape.output import write_csv_chunks
    from lumiscape.render.pipeline import moment_illumination
    from lumiscape.render.timings import Timings
    from lumiscape.render.receivers import add_counts, light_receivers

    _check_writable(args.output, (".csv",) if args.output else None)
    _check_writable(args.stats, (".json",))
    _check_writable(args.map, (".png",))
    _check_mesh_out(args)
    if args.map and not args.grid:
        raise InputError("--map needs --grid (a map is drawn on a grid of receivers)")
    points, normals, grid = _receivers(args)  # before the scene: a bad --grid fails at once
    scene, box, options = _load(args)
    timings = Timings()
    t0 = time.perf_counter()
    with timings("sky_distribution"):
        illum = moment_illumination(scene, box)
    gl = create_context(args.gl)
    header = ["x", "y", "z", "nx", "ny", "nz", "E_sky", "E_sun", "sun_fraction", "E_total", "lux", "inside"]
    lux = np.zeros(len(points)) if args.map else None
    inside = np.zeros(len(points), bool) if args.map else None
    kept = [] if args.mesh_out else None  # the mesh needs every chunk's results
    counts = {}

    def rows():
        # chunk by chunk: only one chunk's candidate lists and results are held at a time
        for c in light_receivers(gl, scene, illum, points, normals, options, timings, quiet=args.quiet,
                                 grid_shape=grid.shape if grid is not None else None):
            add_counts(counts, {**c.counts, "inside_receivers": int(c.inside.sum())})
            if lux is not None:
                lux[c.rows], inside[c.rows] = c.lux, c.inside
            row = [points[c.rows], normals[c.rows], c.E_sky, c.E_sun, c.sun_fraction, c.E_sky + c.E_sun, c.lux, c.inside]
            if kept is not None:
                kept.append(row)
            yield row

    write_csv_chunks(args.output, header, rows(), stream=sys.stdout)
    if kept is not None:
        _write_mesh_out(args, header, [np.concatenate(parts) for parts in zip(*kept)])
    if args.map:
        from lumiscape.studies.maps import write_map

        write_map(args.map, lux, grid.shape, inside=inside)
    timings["total"] = time.perf_counter() - t0
    if args.stats:
        effects = counts.pop("effects", {})
        _write_json(args.stats, {"timings": dict(timings), "counts": counts, "effects": effects, "method": options.method})
    if not args.quiet:
        print(f"irradiance: {len(points):,} receivers ({counts.get('sky_points', 0):,} with their own skylight passes, "
              f"{counts.get('inside_receivers', 0):,} inside solids), {timings['total']:.1f} s"
              + (f"; wrote {args.output}" if args.output else ""), file=sys.stderr)
    gl.release()
    return 0


def cmd_sun(args):
    from lumiscape.scene.site import parse_time, validate_site
    from lumiscape.sky.sun import solar_position

    validate_site(args.lat, args.lon, args.elevation, CLI_SITE_NAMES)
    sun = solar_position(args.lat, args.lon, parse_time(args.time, args.timezone), args.elevation)
    data = {"altitude_deg": sun.altitude_deg, "azimuth_deg": sun.azimuth_deg, "distance_au": sun.distance_au,
            "angular_radius_deg": sun.angular_radius_deg, "direction": [float(x) for x in sun.direction]}
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(f"altitude {sun.altitude_deg:.3f} deg, azimuth {sun.azimuth_deg:.3f} deg (from north, clockwise), "
              f"distance {sun.distance_au:.5f} au, disc radius {sun.angular_radius_deg:.4f} deg")
    return 0


def sky_report(latitude, longitude, time_text, elevation=0.0, P=None, timezone=None):
    """The `lumiscape sky` numbers as a dict (the keys of its --json output)."""
    from lumiscape.box.lighting import build_illumination
    from lumiscape.box.parallelepiped import BoxSettings
    from lumiscape.sky.seasonal import EFFICACY_BEAM_LM_PER_W, EFFICACY_SKY_LM_PER_W
    from lumiscape.scene.site import parse_time
    from lumiscape.sky.sun import solar_position

    moment = parse_time(time_text, timezone)
    sun = solar_position(latitude, longitude, moment, elevation)
    atmosphere = {"model": "single-scattering"}
    if P is not None:
        atmosphere["P"] = P
    illum = build_illumination(sun, atmosphere, BoxSettings(), latitude, longitude, moment.month, elevation)
    corr = illum.correction
    model_dn = float(illum.model_direct_normal.sum()) if sun.above_horizon else 0.0
    model_sky = float(illum.model_sky_horizontal.sum())
    up = sun.above_horizon and corr is not None and corr.s_sun is not None
    dn = float(illum.direct_normal.sum()) if up else 0.0
    dh = dn * max(0.0, float(sun.direction[2]))
    sky_h = float(illum.box.horizontal_sky_irradiance().sum())
    return {
        "altitude_deg": sun.altitude_deg, "azimuth_deg": sun.azimuth_deg,
        "P": corr.P, "P_source": corr.P_source,
        "model": {"direct_normal_Wm2": model_dn, "sky_horizontal_Wm2": model_sky},
        "s_sun": corr.s_sun if up else None, "s_sky": corr.s_sky if up else None,
        "low_sun_guard": bool(corr.guarded),
        "corrected": {"direct_normal_Wm2": dn, "direct_horizontal_Wm2": dh, "sky_horizontal_Wm2": sky_h,
                      "global_horizontal_lux": EFFICACY_BEAM_LM_PER_W * dh + EFFICACY_SKY_LM_PER_W * sky_h},
    }


def cmd_sky(args):
    from lumiscape.scene.site import validate_site

    validate_site(args.lat, args.lon, args.elevation, CLI_SITE_NAMES)
    data = sky_report(args.lat, args.lon, args.time, args.elevation, args.P, args.timezone)
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        c = data["corrected"]
        fmt = lambda v: "null" if v is None else f"{v:.4f}"  # noqa: E731
        print(f"sun altitude {data['altitude_deg']:.3f} deg, azimuth {data['azimuth_deg']:.3f} deg\n"
              f"P = {data['P']:.3f} ({data['P_source']})\n"
              f"model: direct normal {data['model']['direct_normal_Wm2']:.2f} W/m2, "
              f"horizontal sky {data['model']['sky_horizontal_Wm2']:.2f} W/m2\n"
              f"s_sun = {fmt(data['s_sun'])}, s_sky = {fmt(data['s_sky'])}\n"
              f"corrected: direct normal {c['direct_normal_Wm2']:.1f} W/m2, direct horizontal "
              f"{c['direct_horizontal_Wm2']:.1f} W/m2, sky horizontal {c['sky_horizontal_Wm2']:.1f} W/m2, "
              f"global horizontal {c['global_horizontal_lux']:.0f} lx")
    return 0


def cmd_info(args):
    from lumiscape.gpu import create_context

    gl = create_context(args.gl)
    for k, v in gl.info().items():
        print(f"{k}: {v}")
    gl.release()
    return 0


def cmd_season(args):
    import datetime as dt

    from lumiscape.scene.camera import Camera
    from lumiscape.gpu import create_context
    from lumiscape.output import atomic_path, write_image, write_render
    from lumiscape.studies.seasons import colour_table, sample_points, season_frames, sheet

    folder = Path(args.output)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"output {folder}: exists and is not a folder")
    dates = []
    for text in args.dates:
        try:
            dates.append(dt.date.fromisoformat(text))
        except ValueError:
            raise InputError(f"--dates {text!r}: expected YYYY-MM-DD") from None
    scene, box, options = _load(args)
    camera = Camera.from_config(scene.section("camera"), args.width, args.height)
    gl = create_context(args.gl)
    frames = season_frames(gl, scene, camera, box, options, dates, morning=not args.afternoon, quiet=args.quiet)
    folder.mkdir(parents=True, exist_ok=True)
    _check_writable(folder / "sheet.png", (".png",))
    white = frames[0].result.white_radiance
    for fr in frames:
        write_render(folder / f"season_{fr.date.isoformat()}.png", fr.result.radiance, {}, white, options.exposure)
    picks = sample_points(frames[0].result)
    import OpenImageIO as oiio

    write_image(folder / "sheet.png", sheet(frames, picks, white), ["R", "G", "B"], oiio.UINT8)
    rows = colour_table(frames, picks, white)
    lines = ["point,date,time,P,r,g,b,blue_over_red,blue_excess,lux"] + [
        f"{r['point']},{r['date']},{r['time']},{r['P']},{r['r']},{r['g']},{r['b']},{r['blue_over_red']:.4f},"
        f"{r['blue_excess']},{r['lux']:.1f}"
        for r in rows]
    with atomic_path(folder / "colours.csv") as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    for fr in frames:
        print(f"{fr.date.isoformat()} {fr.time.strftime('%H:%M:%S%z')} altitude {fr.altitude_deg:.3f} deg, "
              f"azimuth {fr.azimuth_deg:.1f} deg, P {fr.P:.3f}")
    for r in rows:
        print(f"  {r['point']:<7} {r['date']}  rgb {r['r']:3d} {r['g']:3d} {r['b']:3d}  blue/red {r['blue_over_red']:.3f}"
              f"  b-r {r['blue_excess']:+4d}  {r['lux']:9.0f} lx")
    gl.release()
    return 0


def _study_cache(args, out):
    """The study's cache folder: --cache, else OUT.csv.steps beside the CSV."""
    cache = Path(args.cache) if args.cache else out.with_name(out.name + ".steps")
    if cache.exists() and not cache.is_dir():
        raise InputError(f"--cache {cache}: exists and is not a folder")
    return cache


def _run_study(args, study):
    """Run a day or annual study as the options say (--no-resume, --workers, --scheduler,
    --retries); None, with the error on stderr, when some of its tasks failed."""
    from lumiscape.studies.study import StudyFailed

    if args.no_resume:
        study.clear_cache()
    try:
        return study.run(workers=args.workers, scheduler=args.scheduler, retries=args.retries, quiet=args.quiet)
    except StudyFailed as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return None


def _check_mesh_out(args):
    if args.mesh_out is None:
        if args.colour_by is not None:
            raise InputError("--colour-by: only with --mesh-out")
        return
    if args.mesh is None:
        raise InputError("--mesh-out needs --mesh (the results go back onto the receivers' mesh)")
    _check_writable(args.mesh_out, (".ply", ".glb"))


def _write_mesh_out(args, header, columns):
    if args.mesh_out is not None:
        from lumiscape.studies.maps import write_result_mesh

        write_result_mesh(args.mesh_out, args.receiver_mesh, header, columns,
                          args.colour_by or _default_colour(args.command))


def cmd_study(args):
    import datetime as dt

    from lumiscape.output import write_csv
    from lumiscape.render.receivers import inside_solids
    from lumiscape.studies.study import MAX_STEPS, Study, StudyWindow, parse_clock, parse_step, scheduler_address
    from lumiscape.scene.site import clock_name

    out = _check_writable(args.output, (".csv",))
    _check_writable(args.stats, (".json",))
    _check_mesh_out(args)
    if args.maps and not args.grid:
        raise InputError("--maps needs --grid (a map is drawn on a grid of receivers)")
    if args.maps and Path(args.maps).exists() and not Path(args.maps).is_dir():
        raise InputError(f"--maps {args.maps}: exists and is not a folder")
    if args.retries < 0 or args.retries > 20:
        raise InputError(f"--retries {args.retries}: expected 0 to 20")
    if args.workers is not None and args.scheduler:
        raise InputError("--workers and --scheduler: give one (the scheduler's cluster has its own workers)")
    if args.scheduler is not None:
        scheduler_address(args.scheduler)  # a malformed address fails before any work
    if args.workers is not None and not 0 <= args.workers <= 512:
        raise InputError(f"--workers {args.workers}: expected 0 (no Dask) to 512")
    if args.max_steps is not None and not 1 <= args.max_steps <= 1_000_000:
        raise InputError(f"--max-steps {args.max_steps}: expected 1 to 1000000")
    try:
        contours = tuple(float(v) for v in args.contours.split(",") if v.strip())
    except ValueError:
        raise InputError(f"--contours {args.contours!r}: expected hour values like 2,3,4,5") from None
    if not all(np.isfinite(contours)) or any(c <= 0 for c in contours):
        raise InputError(f"--contours {args.contours!r}: hour values must be positive")
    scene, box, options = _load(args)
    weather = args.weather or scene.section("site").get("weather")
    if weather is not None:
        if args.weather is None:  # a scene's path is relative to the scene file
            weather = str(Path(args.scene).parent / weather)
        return _annual_study(args, out, scene, box, options, weather)
    for flag, given in (("--hourly", args.hourly), ("--key-days", args.key_days)):
        if given is not None:
            raise InputError(f"{flag}: only for an annual study (give --weather FILE)")
    step = parse_step(args.step)
    start, end = parse_clock(args.start, "--from"), parse_clock(args.end, "--to")
    points, normals, grid = _receivers(args)
    try:
        date = dt.date.fromisoformat(args.date) if args.date is not None else scene.time.date()
    except ValueError:
        raise InputError(f"--date {args.date!r}: expected YYYY-MM-DD") from None
    window = StudyWindow.build(date, start, end, step, scene.time.tzinfo, scene.latitude, scene.longitude,
                               args.solar_time, args.max_steps or MAX_STEPS)
    clock = clock_name(scene.time.tzinfo)
    if not args.quiet:
        print(f"study: times are {'true solar time, converted to ' if args.solar_time else ''}clock time "
              f"on {clock}", file=sys.stderr)
    cache = _study_cache(args, out)
    result = _run_study(args, Study(scene, box, options, points, normals, window, gl_backend=args.gl, cache_dir=cache))
    if result is None:
        return 1
    inside = inside_solids(scene, points, (result.sky_factor == 0) & (result.sun_hours == 0))
    header, columns = result.columns()
    write_csv(out, header + ["inside"], columns + [inside])
    _write_mesh_out(args, header + ["inside"], columns + [inside])
    if args.maps:
        from lumiscape.studies.maps import building_footprints, write_map

        folder = Path(args.maps)
        folder.mkdir(parents=True, exist_ok=True)
        day = date.isoformat()
        # every legend spans its map's own values (in round steps), as the annual maps' do
        plan = {"extent": grid.extent, "vmin": "data",
                "footprints": building_footprints(scene, grid.extent) if grid.extent is not None else ()}
        for name, values, unit, lines in (
                ("sun_hours", result.sun_hours, "h", contours),
                ("shade_hours", result.shade_hours, "h", contours),
                ("irradiation_total", result.H_total, "Wh/m²", ()),
                ("irradiation_direct", result.H_direct, "Wh/m²", ()),
                ("irradiation_sky", result.H_sky, "Wh/m²", ()),
                ("sky_factor", 100.0 * result.sky_factor, "%", ())):
            title = f"{name.replace('_', ' ')} {day}"
            write_map(folder / f"{name}.png", values, grid.shape, unit=unit, contours=lines, title=title,
                      inside=inside, **plan)
    st = result.stats
    print(f"study: {len(window.times)} time steps and the sky factor: {st['computed']} tasks computed, "
          f"{st['reused']} reused from {cache}, {len(st['retried'])} retried, {st['seconds']:.1f} s; wrote {out}"
          + (f" and maps in {args.maps}" if args.maps else ""), file=sys.stderr)
    if args.stats:
        _write_json(args.stats, {**st, "clock": clock, "inside_receivers": int(inside.sum()), "times": [t.isoformat() for t in window.times],
                                 "weights_h": window.weights_h.tolist(), "method": options.method})
    return 0


#: Distance (km) from the weather file's station beyond which an annual study says that its
#: sun follows the scene's site and its weather the station's.
STATION_NOTICE_KM = 50.0


def _annual_study(args, out, scene, box, options, weather_path):
    """`study` with a weather file: `studies.annual.AnnualStudy` over the file's year."""
    from lumiscape.errors import notice
    from lumiscape.output import atomic_path, write_csv
    from lumiscape.render.receivers import inside_solids
    from lumiscape.sky.weather import read_weather
    from lumiscape.studies.annual import KEY_DAYS, AnnualStudy

    for flag, default, value in (("--date", None, args.date), ("--from", "00:00", args.start), ("--to", "24:00", args.end),
                                 ("--step", "10min", args.step), ("--solar-time", False, args.solar_time),
                                 ("--max-steps", None, args.max_steps)):
        if value != default:
            raise InputError(f"{flag}: not used by an annual study (it runs every hour of the weather file)")
    hourly = _check_writable(args.hourly, (".npz",)) if args.hourly else None
    key_days = KEY_DAYS if args.key_days is None else args.key_days
    if not 1 <= key_days <= 64:
        raise InputError(f"--key-days {key_days}: expected 1 to 64")
    station = read_weather(weather_path)
    # the sun follows the scene's site (where its buildings stand), the sky the file's hours
    weather = station.with_site(scene.latitude, scene.longitude, scene.elevation)
    lat1, lat2 = np.radians(scene.latitude), np.radians(station.latitude)
    km = 6371.0 * np.arccos(np.clip(np.sin(lat1) * np.sin(lat2) + np.cos(lat1) * np.cos(lat2)
                                    * np.cos(np.radians(scene.longitude - station.longitude)), -1.0, 1.0))  # great circle
    if km > STATION_NOTICE_KM:
        notice(f"weather file {weather_path}: its station ({station.name}, {station.latitude:.3f}, "
               f"{station.longitude:.3f}) is {km:.0f} km from the scene's site; the sun follows the scene's site")
    points, normals, grid = _receivers(args)
    cache = _study_cache(args, out)
    result = _run_study(args, AnnualStudy(scene, box, options, points, normals, weather, gl_backend=args.gl,
                                          cache_dir=cache, key_days=key_days, keep_hourly=hourly is not None))
    if result is None:
        return 1
    m = result.metrics
    # no sky at all is the GL side of the rule (a year's sun may graze a receiver's own plane at
    # sunrise by a coverage sample); the ray cast decides
    inside = inside_solids(scene, points, m["sky_factor"] == 0)
    header, columns = result.columns()
    write_csv(out, header + ["inside"], columns + [inside])
    _write_mesh_out(args, header + ["inside"], columns + [inside])
    if hourly is not None:
        with atomic_path(hourly) as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **result.hourly, points=points, normals=normals)
    if args.maps:
        from lumiscape.studies.maps import building_footprints, write_map

        folder = Path(args.maps)
        folder.mkdir(parents=True, exist_ok=True)
        year = Path(weather_path).name
        plan = {"extent": grid.extent, "vmin": "data",
                "footprints": building_footprints(scene, grid.extent) if grid.extent is not None else ()}
        for name, label, unit, vmax, lines in (
                ("sun_hours", "direct sun hours a year", "h", None, ()),
                ("APSH_pct", "annual probable sunlight hours (BRE 209)", "%", 100.0, (25.0,)),
                ("WPSH_pct", "winter probable sunlight hours (BRE 209)", "%", 100.0, (5.0,)),
                ("VSC_pct", "vertical sky component", "%", None, (27.0,)),
                ("sky_factor", "sky factor", "", None, ()),
                ("H_total_kWhm2", "annual irradiation", "kWh/m²", None, ())):
            write_map(folder / f"{name}.png", m[name], grid.shape, unit=unit, vmax=vmax, contours=lines,
                      title=f"{label}, {year}", inside=inside, **plan)
    st = result.stats
    print(f"study: {st['hours']:,} hours of {weather_path} ({st['sun_up_hours']:,} with the sun up) at {len(points):,} "
          f"receivers: {st['computed']} tasks computed, {st['reused']} reused from {cache}, {st['seconds']:.1f} s "
          f"(sky occlusion {st['sky_occlusion_s']:.1f} s, sun path {st['sun_path_s']:.1f} s, hourly products "
          f"{st['hourly_products_s']:.1f} s); wrote {out}" + (f", {hourly}" if hourly else "")
          + (f" and maps in {args.maps}" if args.maps else ""), file=sys.stderr)
    if args.stats:
        _write_json(args.stats, {**{k: v for k, v in st.items()}, "weather": str(weather_path), "station": station.name,
                                 "inside_receivers": int(inside.sum()), "method": options.method})
    return 0


COMMANDS = {"study": cmd_study, "render": cmd_render, "season": cmd_season, "irradiance": cmd_irradiance, "sun": cmd_sun, "sky": cmd_sky, "info": cmd_info}


def main(argv=None) -> int:
    from lumiscape.output import OutputError, output_unit

    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not args.command:
            parser.print_help()
            return 2
        with output_unit():  # a run's outputs replace the old ones together, or not at all
            return COMMANDS[args.command](args)
    except OutputError as exc:
        print(f"{PROG}: error: {exc}; no output was replaced", file=sys.stderr)
        return 3
    except InputError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`| head`): stop quietly, as other tools do; stdout is
        # pointed at /dev/null so that the interpreter's own flush at exit does not fail again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # internal failure: one line unless debugging
        if os.environ.get("LUMISCAPE_DEBUG"):
            raise
        print(f"{PROG}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
