"""The sky's remaining bias (issue: cost that follows detail, item 4): eq. 1 with each coverage
sample counted equally against each sample weighted by its own share of the element's light
(`render.sample_weights`), both against an independent ray-cast reference, over several
moments of the scene's day.

Receivers on the default scene, placed by geometry alone: a grid over the ground and roofs
(`studies.maps.surfaces_from_above`), and points before the walls of the buildings' footprints
at their foot (`--feet` a wall, at random places along it and 0.15-2 m from it). The reference is
`lumiscape.reference.SkyVisibility`: one Embree cast per receiver of a fixed stratified set of
directions (`--side`^2), from which every moment's corrected sky radiance gives its E_sky at
the same lifted point; `--check K` also compares it with the converged `sky_reference` at K
receivers (the scene's own moment).

Why several moments: a receiver's error at the default grid is mostly where its occluders'
edges fall among the 2 x 2 coverage samples of an element (about 5% RMS at walls' feet), a
pattern fixed by the sun-facing box's orientation; over the day the box turns with the sun, so
each receiver's errors at different hours are nearly independent draws of that pattern, while a
bias of the method stays. Each receiver's error is averaged over the moments first; the
standard error of a group's bias is that of those averages.

Receivers are grouped by how open they are (the reference's E_sky over the open-sky value of
their normal, averaged over the moments): open (at least 99%), partly open (85-99%), walls'
feet and canyons (5-85%), and nearly closed (under 5%: slots between buildings, whose error is
counted as a share of their open sky at each moment, since a relative error of a few W/m^2
means little). Printed per group and setting: the bias (the mean relative error), its standard
error, the reference's share of that error (from the cast's own error estimate, conservative
on average), RMS, the bias at each moment in order and the largest of their standard errors,
and the skylight passes' time summed over the moments (after an untimed warm-up; settings run
side by side, in turn). Targets: |bias| at most 0.1% on open ground and 0.3% at the foot of walls at the
default grid.

    python benchmarks/sky_bias.py [--grid 24] [--feet 3] [--hours 9,10.5,12,13.5,15]
        [--side 256] [--check 0] [--presets default,accurate] [--settings all|weights] [--reuse] [--gl egl]
"""
import argparse
import time

import numpy as np

from _common import RESULTS, ROOT, markdown, save


def receivers(scene, grid, feet, seed=11):
    """(points, normals, at a wall's foot (bool)) world metres: the ground/roof grid and the
    walls' feet, each on the surface found from above. `feet` points before each wall of at
    least 2 m, at random places along it and random distances from it, 0.15-2 m (log-uniform):
    at one fixed distance every receiver would see its wall's top at nearly the same elevation,
    the same place among the coverage samples at one moment, and their errors would not average."""
    from lumiscape.studies.maps import building_footprints, surfaces_from_above

    rng = np.random.default_rng(seed)
    lo, hi = scene.bounds
    half = 0.4 * float(min(hi[0] - lo[0], hi[1] - lo[1]))
    cx, cy = 0.5 * (lo[:2] + hi[:2])
    xs = np.linspace(cx - half, cx + half, grid)
    X, Y = np.meshgrid(xs, xs + 0.37)  # off the scene's round coordinates
    xy = [np.column_stack([X.ravel(), Y.ravel()])]
    wall_points = []
    for outline in building_footprints(scene, (cx - half, cx + half, cy - half, cy + half)):
        ring = np.asarray(outline, float)
        centre = ring.mean(axis=0)
        for a, b in zip(ring, np.roll(ring, -1, axis=0)):
            edge = b - a
            if np.linalg.norm(edge) < 2.0:
                continue
            out = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
            if out @ (0.5 * (a + b) - centre) < 0:
                out = -out
            along, off = rng.uniform(0.05, 0.95, feet), np.exp(rng.uniform(np.log(0.15), np.log(2.0), feet))
            wall_points.extend(a + t * edge + d * out for t, d in zip(along, off))
    xy.append(np.asarray(wall_points).reshape(-1, 2))
    xy = np.concatenate(xy)
    z, nrm, hit = surfaces_from_above(scene.vertices, scene.triangles, xy)
    at_foot = np.r_[np.zeros(grid * grid, bool), np.ones(len(xy) - grid * grid, bool)]
    keep = hit & (nrm[:, 2] > 0.95)  # flat ground and roofs
    return np.column_stack([xy, z])[keep], nrm[keep], at_foot[keep]


def moments(scene, hours):
    """The scene's day at local clock `hours`, in order."""
    import datetime as dt

    midnight = scene.time.replace(hour=0, minute=0, second=0, microsecond=0)
    return sorted(midnight + dt.timedelta(minutes=round(60 * float(h))) for h in hours)


def sky_visibility(caster, origins, normals, side, reuse):
    """The reference's one cast (cached under benchmarks/results; with --reuse, taken from
    there when the geometry, receivers and directions are the same)."""
    import hashlib

    from lumiscape.reference import SkyVisibility

    sets, seed = 4, 0  # (with side, what makes the directions)
    key = hashlib.sha256(np.ascontiguousarray(caster.triangles).tobytes()).hexdigest()
    key += f"/side {side}, sets {sets}, seed {seed}, directions by reference._stratified"
    cached = RESULTS / "sky_bias_visibility.npz"
    if reuse and cached.exists():
        data = np.load(cached)
        if str(data["key"]) == key and np.array_equal(data["points"], origins) and np.array_equal(data["normals"], normals):
            return SkyVisibility(caster, origins, normals, side=side, sets=sets, seed=seed, visible=data["visible"]), 0.0
    t0 = time.perf_counter()
    vis = SkyVisibility(caster, origins, normals, side=side, sets=sets, seed=seed)
    RESULTS.mkdir(parents=True, exist_ok=True)
    np.savez(cached, key=key, points=origins, normals=normals, visible=vis.visible)
    return vis, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", type=int, default=24, help="grid points per side over the ground (default 24)")
    ap.add_argument("--feet", type=int, default=3, help="receivers along each wall's foot (default 3)")
    ap.add_argument("--hours", default="9,10.5,12,13.5,15", help="local clock hours of the scene's day")
    ap.add_argument("--side", type=int, default=256, help="the reference's directions: side^2 (default 256)")
    ap.add_argument("--check", type=int, default=0, help="compare the reference with sky_reference at this many receivers")
    ap.add_argument("--presets", default="default,accurate")
    ap.add_argument("--settings", choices=("all", "weights"), default="all",
                    help="all: equal samples, per-sample weights, and small nodes drawn as they are; weights: the default alone")
    ap.add_argument("--gl", default=None)
    ap.add_argument("--reuse", action="store_true", help="reuse the reference's cast of an earlier run at the same receivers")
    args = ap.parse_args()

    from dataclasses import replace

    from lumiscape.box.illuminance import open_sky_irradiance
    from lumiscape.box.parallelepiped import lift_offset
    from lumiscape.culling.candidates import CandidateSelector
    from lumiscape.gpu import create_context
    from lumiscape.reference import RayCaster, sky_reference
    from lumiscape.render.options import QUALITY_PRESETS, options_from_config
    from lumiscape.render.pipeline import moment_illumination
    from lumiscape.render.points import light_points
    from lumiscape.render.timings import Timings
    from lumiscape.scene.loader import load_scene

    scene = load_scene(ROOT / "scenes" / "default.toml")
    pts, nrm, at_foot = receivers(scene, args.grid, args.feet)
    caster = RayCaster(scene.vertices[scene.triangles])
    origins = pts + lift_offset(scene.radius) * nrm
    when = moments(scene, [float(h) for h in args.hours.split(",")])
    vis, t_ref = sky_visibility(caster, origins, nrm, args.side, args.reuse)
    print(f"reference: {len(pts)} receivers ({int(at_foot.sum())} at walls' feet) x {args.side ** 2} directions "
          f"cast in {t_ref:.1f} s ({caster.backend}); moments {', '.join(m.strftime('%H:%M') for m in when)}", flush=True)
    data = {"receivers": int(len(pts)), "walls_feet": int(at_foot.sum()), "directions": args.side ** 2,
            "moments": [m.isoformat() for m in when], "reference_seconds": t_ref}
    rows = []

    if args.check:
        box, _ = options_from_config(QUALITY_PRESETS["default"])
        illum = moment_illumination(scene, box)  # the scene's own moment
        pick = np.linspace(0, len(pts) - 1, args.check).astype(int)
        E, err = vis.irradiance(illum.sky_radiance)
        conv = np.array([sky_reference(caster, illum.sky_radiance, origins[k], nrm[k], rel_tol=1e-3, seed=k).value.sum()
                         for k in pick])
        open_sky = open_sky_irradiance(illum.box, nrm[pick]).sum(axis=1)
        lit = conv >= 0.05 * open_sky  # (nearly closed ones: the difference as a share of the open sky)
        diff = np.where(lit, E[pick].sum(axis=1) / conv - 1.0, (E[pick].sum(axis=1) - conv) / open_sky)
        data["check"] = {"n": int(len(pick)), "mean": float(diff.mean()), "std_error": float(diff.std(ddof=1) / np.sqrt(len(pick))),
                         "rms": float(np.sqrt(np.mean(diff ** 2))),
                         "sub_grid_error_rms": float(np.sqrt(np.mean((err[pick] / np.where(lit, conv, open_sky)) ** 2)))}
        print(f"check against sky_reference (0.1% each) at {len(pick)} receivers: mean {100 * diff.mean():+.3f}% "
              f"({100 * data['check']['std_error']:.3f}), RMS {100 * data['check']['rms']:.3f}%; the sub-grids' error "
              f"estimate {100 * data['check']['sub_grid_error_rms']:.3f}% RMS (relative; under 5% open, of the open sky)",
              flush=True)

    settings = {"equal samples (before)": {"sample_weights": False}, "per-sample weights": {},
                "per-sample weights, small nodes drawn as they are": {"small_node": False}}
    if args.settings == "weights":
        settings = {"per-sample weights": {}}
    gl = create_context(args.gl)
    for preset in args.presets.split(","):
        box_settings, options = options_from_config(QUALITY_PRESETS[preset])
        rel = {label: np.zeros((len(when), len(pts))) for label in settings}
        seconds = dict.fromkeys(settings, 0.0)
        open_share, ref_rel_err = np.zeros((len(when), len(pts))), np.zeros((len(when), len(pts)))
        warm = slice(0, 64)  # an untimed pass first: the first timed setting must not pay GL's start-up
        illum = moment_illumination(scene, box_settings, when[0])
        light_points(gl, scene, illum, pts[warm], nrm[warm], options, Timings(),
                     candidates=CandidateSelector(scene, illum.box, options, pts[warm], nrm[warm], None), passes=("skylight",))
        for m, moment in enumerate(when):
            illum = moment_illumination(scene, box_settings, moment)
            E, err = vis.irradiance(illum.sky_radiance)
            ref = E.sum(axis=1)
            open_share[m] = ref / open_sky_irradiance(illum.box, nrm).sum(axis=1)
            ref_rel_err[m] = err / np.maximum(ref, 1e-300)
            for label, change in (settings.items() if m % 2 == 0 else reversed(settings.items())):
                opts = replace(options, **change)
                t0 = time.perf_counter()
                cand = CandidateSelector(scene, illum.box, opts, pts, nrm, None)
                lit = light_points(gl, scene, illum, pts, nrm, opts, Timings(), candidates=cand, passes=("skylight",))
                seconds[label] += time.perf_counter() - t0
                rel[label][m] = lit.E_sky.sum(axis=1) / ref - 1.0
            print(f"{preset} {moment.strftime('%H:%M')}: sun at {illum.sun.altitude_deg:.1f} deg altitude, "
                  f"{illum.sun.azimuth_deg:.1f} deg azimuth", flush=True)
        openness = open_share.mean(axis=0)
        np.savez(RESULTS / f"sky_bias_{preset}.npz", points=pts, normals=nrm, at_foot=at_foot, openness=openness,
                 reference_rel_error=ref_rel_err, **{label: rel[label] for label in settings})
        groups = {"open (>= 99%)": openness >= 0.99, "partly open (85-99%)": (openness >= 0.85) & (openness < 0.99),
                  "walls' feet and canyons (5-85%)": (openness >= 0.05) & (openness < 0.85),
                  "nearly closed (< 5%), error in % of the open sky": openness < 0.05}
        for label in settings:
            for name, sel in groups.items():
                n = int(sel.sum())
                if n < 2:
                    continue
                # nearly closed receivers: a relative error of a few W/m^2 means little; their
                # error is counted as a share of their open sky instead
                scale = open_share[:, sel] if name.startswith("nearly") else 1.0  # (per moment)
                errors = rel[label][:, sel] * scale
                r = errors.mean(axis=0)  # each receiver's error over the moments first
                se = r.std(ddof=1) / np.sqrt(n)
                # (the sub-grids' error: conservative on average, see SkyVisibility)
                se_ref = np.sqrt(np.sum(np.mean(ref_rel_err[:, sel] * scale, axis=0) ** 2)) / n
                each = errors.mean(axis=1)
                each_se = errors.std(axis=1, ddof=1) / np.sqrt(n)
                rows.append([preset, label, name, n, f"{100 * r.mean():+.3f}%", f"{100 * se:.3f}%", f"{100 * se_ref:.3f}%",
                             f"{100 * np.sqrt(np.mean(errors ** 2)):.2f}%",
                             " ".join(f"{100 * b:+.2f}" for b in each), f"{100 * each_se.max():.3f}%",
                             f"{seconds[label]:.1f}"])
                data[f"{preset}/{label}/{name}"] = {
                    "n": n, "bias": float(r.mean()), "std_error": float(se), "reference_std_error": float(se_ref),
                    "rms": float(np.sqrt(np.mean(errors ** 2))), "bias_by_moment": each.tolist(), "std_error_by_moment": each_se.tolist(),
                    "seconds": seconds[label]}
    gl.release()
    md = markdown(["preset", "eq. 1 samples", "receivers", "n", "bias (mean rel. error)", "its std. error",
                   "reference's share (conservative)", "RMS", "bias at each moment, in order (%)",
                   "its std. error (largest)", "skylight passes (s)"], rows)
    print(md)
    save("sky_bias", md, data)


if __name__ == "__main__":
    main()
