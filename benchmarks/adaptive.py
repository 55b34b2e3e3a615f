"""Cost that follows detail: adaptive calculation points against every pixel computed
(issue: adaptive calculation points).

For each image size, the default scene's view is rendered with the adaptive points of a
preset (default: the `default` preset) and timed. Its error is taken against the same view with
every visible pixel a calculation point (the paper's way): a whole per-pixel render up to
--full-max pixels (and its time beside the adaptive one's); above that, the per-pixel passes at
--sample random visible pixels of the same G-buffer (the same points, normals and materials as a
whole per-pixel render would use at those pixels). A point's result depends on its batch only
through the rasteriser's sub-pixel snapping at its tiles' place in the framebuffer: measured,
1,200 points drawn in batches of 300 instead of 1,200 (every polygon drawn, no candidate lists)
gave 9 that differ, by at most 2.5% (one coverage sample of a bright element turning over).

Errors, on the pixels whose reference total irradiance is at least 1% of the unoccluded
horizontal global irradiance (darker ones carry no meaningful relative error; their absolute
error is printed): RMS and 99th percentile of the relative error of E_sky and of E_sky + E_sun,
and the 99th percentile and largest difference in 8-bit levels of the displayed image. The time
exponent is the slope of log time against log pixels between the smallest and the largest size.

    python benchmarks/adaptive.py [--sizes 320x240,640x480,1920x1080] [--quality default] [--set render.KEY=VALUE]
"""
import time

import numpy as np

from _common import ROOT, image_parser, markdown, save
from lumiscape.culling.candidates import CandidateSelector, CullingIndex
from lumiscape.gpu import create_context
from lumiscape.output import display_image
from lumiscape.render.effects import plan_effects
from lumiscape.render.interpolation import FLOOR_SHARE, RULES
from lumiscape.render.options import QUALITY_PRESETS, options_from_config
from lumiscape.render.pipeline import moment_illumination, render
from lumiscape.render.points import light_points
from lumiscape.render.shading import reflect, surface_radiance
from lumiscape.render.timings import Timings
from lumiscape.render.visible import extract_visible_surfaces
from lumiscape.scene.camera import Camera
from lumiscape.scene.loader import load_scene, parse_override

DARK_SHARE = 0.01
#: the refinement's counts (`interpolation.adaptive_skylight`): where the skylight points went
PHASES = ("sky_points_first", "contact_points", "sky_points_at_edges", "sky_points_refined",
          "sky_points_between_lattice")
#: and the refinement's other counts (not points)
OTHERS = ("edge_cells", "sky_point_calls")


def sampled_reference(gl, scene, camera, box_settings, options, sample, seed=7):
    """Per-pixel lighting and radiance at `sample` random visible pixels: (flat pixel indices,
    E_sky (m,), E_total (m,), radiance (m, 3)), as a per-pixel render computes them."""
    illum = moment_illumination(scene, box_settings)
    vis = extract_visible_surfaces(gl, scene, camera)
    pick = np.sort(np.random.default_rng(seed).choice(len(vis.pixels), min(sample, len(vis.pixels)), replace=False))
    mats = scene.triangle_material[vis.primitive.ravel()[vis.pixels]][pick]
    ks = np.array([m.specular for m in scene.materials])[mats]
    shin = np.array([m.shininess for m in scene.materials])[mats]
    mirror = reflect(-vis.rays[pick], vis.normals[pick])
    index = CullingIndex(scene, illum.box, options)
    candidates = CandidateSelector(scene, illum.box, options, vis.points[pick], vis.normals[pick],
                                   vis.primitive.ravel()[vis.pixels][pick], index=index)
    plan = plan_effects(scene, illum, options.forced_effects, bool((ks > 0).any()))
    lit = light_points(gl, scene, illum, vis.points[pick], vis.normals[pick], options, Timings(),
                       mirror=mirror if plan.runs("specular") else None,
                       shininess=np.where(ks > 0, shin, np.nan), candidates=candidates, plan=plan)
    radiance = surface_radiance(vis.albedo[pick], ks, shin, vis.normals[pick], mirror, lit.E_sky, lit.E_sun,
                                illum.sun.direction, lit.sky_spec)
    return vis.pixels[pick], lit.E_sky.sum(1), (lit.E_sky + lit.E_sun).sum(1), radiance, illum.horizontal_global()


def resolved_detail(dense, tolerance, floor):
    """Share of the pairs of side-by-side pixels on one facet (same object, normals within
    0.26 deg, no depth jump) whose per-pixel E_sky differs by more than `tolerance` of the
    larger (or of `floor`, W/m^2): how much of the view's skylight changes faster than the
    rule lets it interpolate, at this resolution. Where that detail is resolved, the share
    halves with each doubling of the resolution; where it is not, it stays, and the points the
    rule needs grow with the pixels."""
    g = dense.geometry
    e, obj, depth = dense.E_sky, g["object_id"], g["Z"]
    n = np.stack([g["N.X"], g["N.Y"], g["N.Z"]], axis=-1)
    p = np.stack([g["P.X"], g["P.Y"], g["P.Z"]], axis=-1)
    a, b = (slice(None), slice(0, -1)), (slice(None), slice(1, None))
    pair = (obj[a] > 0) & (obj[a] == obj[b]) & (np.einsum("...k,...k", n[a], n[b]) > 0.99999)
    pair &= np.linalg.norm(p[a] - p[b], axis=-1) < 0.02 * depth[a]
    big = np.maximum(np.maximum(e[a], e[b]), floor)
    return float(np.mean(np.abs(e[a] - e[b])[pair] > tolerance * big[pair])) if pair.any() else float("nan")


def errors(adaptive, pixels, ref_sky, ref_total, ref_radiance, horizontal):
    """The error figures of `adaptive` (a RenderResult) at flat `pixels` (see module docstring)."""
    sky = adaptive.E_sky.ravel()[pixels]
    total = (adaptive.E_sky + adaptive.E_sun).ravel()[pixels]
    bright = ref_total >= DARK_SHARE * horizontal
    rel_total = (total - ref_total)[bright] / ref_total[bright]
    lit = bright & (ref_sky > 0)
    rel_sky = (sky - ref_sky)[lit] / ref_sky[lit]
    a = display_image(adaptive.radiance.reshape(-1, 3)[pixels][None], adaptive.white_radiance).astype(int)[0]
    b = display_image(ref_radiance[None], adaptive.white_radiance).astype(int)[0]
    levels = np.abs(a - b).max(axis=1)
    return {"pixels_compared": int(len(pixels)), "dark_pixels": int((~bright).sum()),
            "dark_abs_error_Wm2": float(np.abs(total - ref_total)[~bright].max()) if (~bright).any() else 0.0,
            "E_sky_rms": float(np.sqrt(np.mean(rel_sky ** 2))), "E_sky_p99": float(np.percentile(np.abs(rel_sky), 99)),
            "E_total_rms": float(np.sqrt(np.mean(rel_total ** 2))),
            "E_total_p99": float(np.percentile(np.abs(rel_total), 99)),
            "levels_p99": float(np.percentile(levels, 99)), "levels_max": int(levels.max())}


def main():
    ap = image_parser()
    ap.add_argument("--sizes", default="320x240,640x480,1920x1080")
    ap.add_argument("--quality", default="default", choices=sorted(QUALITY_PRESETS))
    ap.add_argument("--full-max", type=int, default=640 * 480,
                    help="largest image (pixels) whose per-pixel reference is a whole render")
    ap.add_argument("--sample", type=int, default=20000, help="reference pixels above --full-max")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="render.KEY=VALUE",
                    help="a render setting on top of the preset (the per-pixel reference takes it too)")
    args = ap.parse_args()
    gl = create_context(args.gl)
    scene = load_scene(ROOT / "scenes" / "default.toml", args.overrides)
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    overrides = {key: value for section, key, value in map(parse_override, args.overrides) if section == "render"}
    cfg = {**scene.section("render"), **QUALITY_PRESETS[args.quality], **overrides}
    box_settings, adaptive_options = options_from_config(cfg)
    _, dense_options = options_from_config({**cfg, "point_stride": 1})
    print(f"{args.quality} preset: point_stride {adaptive_options.point_stride}, rule {adaptive_options.interpolation}; "
          f"GL {gl.info().get('GL_RENDERER', gl.backend)}")
    rows, data = [], {}
    for width, height in sizes:
        camera = Camera.from_config(scene.config["camera"], width, height)
        t0 = time.perf_counter()
        adaptive = render(gl, scene, camera, box_settings, adaptive_options)
        t_adaptive = time.perf_counter() - t0
        counts = adaptive.stats["counts"]
        if width * height <= args.full_max:
            t0 = time.perf_counter()
            dense = render(gl, scene, camera, box_settings, dense_options)
            t_dense = time.perf_counter() - t0
            visible = np.nonzero(dense.geometry["A"].ravel() > 0)[0]
            how = "every pixel"
            err = errors(adaptive, visible, dense.E_sky.ravel()[visible], (dense.E_sky + dense.E_sun).ravel()[visible],
                         dense.radiance.reshape(-1, 3)[visible], adaptive.illumination.horizontal_global())
            err["detail"] = resolved_detail(dense, RULES[adaptive_options.interpolation][1],
                                            FLOOR_SHARE * adaptive.illumination.box.horizontal_sky_irradiance().sum())
        else:
            t_dense = None
            t0 = time.perf_counter()
            pixels, ref_sky, ref_total, ref_radiance, horizontal = sampled_reference(
                gl, scene, camera, box_settings, dense_options, args.sample)
            how = f"{len(pixels):,} sampled pixels ({time.perf_counter() - t0:.0f} s)"
            err = errors(adaptive, pixels, ref_sky, ref_total, ref_radiance, horizontal)
        share = counts["sky_points"] / max(counts["points"], 1)
        data[f"{width}x{height}"] = {"seconds": t_adaptive, "per_pixel_seconds": t_dense, "reference": how,
                                     "points": counts["points"], "sky_points": counts["sky_points"],
                                     "sky_points_by_phase": {k: counts[k] for k in PHASES if k in counts},
                                     **{k: counts[k] for k in OTHERS if k in counts},
                                     "timings": adaptive.stats["timings"], **err}
        rows.append([f"{width} x {height}", f"{t_adaptive:.1f}", "" if t_dense is None else f"{t_dense:.1f}",
                     f"{counts['points']:,}", f"{counts['sky_points']:,} ({share:.0%})",
                     f"{err['E_sky_rms']:.2%} / {err['E_sky_p99']:.2%}", f"{err['E_total_rms']:.2%} / {err['E_total_p99']:.2%}",
                     f"{err['levels_p99']:.0f} / {err['levels_max']}",
                     f"{err['detail']:.1%}" if "detail" in err else "", how])
        print(" | ".join(rows[-1]), flush=True)
        print("  skylight points by phase: " + ", ".join(f"{k} {counts[k]:,}" for k in PHASES if k in counts)
              + "; " + ", ".join(f"{k} {counts[k]:,}" for k in OTHERS if k in counts), flush=True)
    (w0, h0), (w1, h1) = sizes[0], sizes[-1]
    t_small, t_large = data[f"{w0}x{h0}"]["seconds"], data[f"{w1}x{h1}"]["seconds"]
    exponent = float(np.log(t_large / t_small) / np.log(w1 * h1 / (w0 * h0))) if len(sizes) > 1 else float("nan")
    p_small, p_large = data[f"{w0}x{h0}"]["sky_points"], data[f"{w1}x{h1}"]["sky_points"]
    point_exponent = float(np.log(p_large / p_small) / np.log(w1 * h1 / (w0 * h0))) if len(sizes) > 1 else float("nan")
    table = markdown(["image", "adaptive s", "every pixel s", "visible points", "skylight points",
                      "E_sky RMS / p99", "E_total RMS / p99", "8-bit p99 / max", "pairs beyond the tolerance",
                      "reference"], rows)
    table += (f"\n\ntime exponent against pixels, {w0} x {h0} to {w1} x {h1}: {exponent:.2f}; skylight points' "
              f"exponent: {point_exponent:.2f}. 'Pairs beyond the tolerance': side-by-side pixels on one facet "
              "whose per-pixel E_sky differs by more than the rule's tolerance (whole per-pixel references only)")
    print(table)
    suffix = "".join(f"_{k}{v}" for k, v in sorted(overrides.items()))
    save(f"adaptive_{args.quality}{suffix}", table, {"quality": args.quality, "sizes": data, "time_exponent": exponent,
                                                     "sky_point_exponent": point_exponent,
                                                     "point_stride": adaptive_options.point_stride,
                                                     "rule": adaptive_options.interpolation, "overrides": overrides})


if __name__ == "__main__":
    main()
