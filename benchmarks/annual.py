"""Annual studies (issue: annual studies from a weather file): time and accuracy.

1. **Time** (`--receivers`, default 10,000): a full year of the Greensboro TMY3 file that
   ships with pvlib (8,760 hours, about 4,400 with the sun up) at a grid of receivers 5 cm
   above the surfaces (terrain, roofs) of the default scene (27,403 triangles), in this process (`--workers 0`) or on the local Dask
   cluster. Printed: the once-only sky occlusion, the sun-path work, the per-hour products,
   the sun positions and receiver-positions evaluated, and the peak resident memory.
   Target: 30 minutes on this machine (2 cores, llvmpipe).
2. **Accuracy** (`--check`): the daylight coefficients and the sun-path refinement against
   per-hour passes (a sun-oriented box and that hour's Perez sky, `render.points.light_points`)
   on a town of 2,000 polygons at 200 receivers on its surfaces (terrain, roofs): E_sky at 100 sampled sky hours (RMS and
   worst relative error), and each receiver's sun hours over the whole year against a
   layer-3 pass at every sun-up hour; where the two disagree, an Embree ray cast of the disc
   decides, and the sun hours are also given against those judged references. Targets: 1% RMS,
   0.1 h a year per receiver.

    python benchmarks/annual.py [--receivers 10000] [--check] [--key-days 8] [--gl egl]
"""
import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import ROOT, markdown, save


def ground_grid(n, half=200.0, z=0.05):
    side = int(round(np.sqrt(n)))
    xs = np.linspace(-half, half, side + 2)[1:-1]
    X, Y = np.meshgrid(xs, xs)
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], 1)
    return pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))


def on_surfaces(scene, points, lift=0.05):
    """Receivers where a vertical ray down through each (x, y) first meets the scene (terrain,
    a roof), `lift` metres off it along the surface's normal (turned up): (points, normals)."""
    from lumiscape.studies.maps import surfaces_from_above

    z, nrm, hit = surfaces_from_above(scene.vertices, scene.triangles, points[:, :2])
    out = np.asarray(points, float).copy()
    out[hit, 2] = z[hit]
    return out + lift * nrm, nrm


def load(scene_path, overrides=()):
    from lumiscape.render.options import options_from_config
    from lumiscape.scene.loader import load_scene

    scene = load_scene(scene_path, list(overrides))
    box, options = options_from_config(scene.section("render"))
    return scene, box, options


def timing(args):
    from lumiscape.sky.weather import pvlib_data_file, read_weather
    from lumiscape.studies.annual import AnnualStudy

    weather = read_weather(pvlib_data_file("723170TYA.CSV"))
    scene, box, options = load(ROOT / "scenes" / "default.toml")
    pts, nrm = on_surfaces(scene, ground_grid(args.receivers)[0])
    t0 = time.perf_counter()
    study = AnnualStudy(scene, box, options, pts, nrm, weather, gl_backend=args.gl, key_days=args.key_days)
    result = study.run(workers=args.workers, quiet=False)
    wall = time.perf_counter() - t0
    st = result.stats
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row = [f"{len(pts):,}", f"{st['hours']:,} ({st['sun_up_hours']:,} sun up)", f"{wall / 60:.1f}",
           f"{st['sky_occlusion_s']:.0f}", f"{st['sun_path_s']:.0f}", f"{st['hourly_products_s']:.0f}",
           f"{st['sun_positions_evaluated']:,}", f"{st['receiver_positions_per_hour']:.3f}", f"{peak:.0f}"]
    md = markdown(["receivers", "hours", "wall (min)", "sky occlusion (s)", "sun path (s)", "hourly products (s)",
                   "sun positions evaluated", "receiver-positions per receiver-hour", "peak RSS (MiB)"], [row])
    print(md)
    return md, {"wall_s": wall, "peak_rss_MiB": peak, "stats": {k: v for k, v in st.items() if k not in ("retried", "failed")},
                "receivers": len(pts), "workers": args.workers}


def check(args):
    from lumiscape.box.lighting import build_illumination
    from lumiscape.culling.candidates import CandidateSelector
    from lumiscape.gpu import create_context
    from lumiscape.render.points import light_points
    from lumiscape.render.timings import Timings
    from lumiscape.sky.sun import SunPosition
    from lumiscape.sky.weather import pvlib_data_file, read_weather
    from lumiscape.studies.annual import AnnualStudy

    weather = read_weather(pvlib_data_file("723170TYA.CSV"))
    tmp = Path(tempfile.mkdtemp())
    scene_path = tmp / "town.toml"
    scene_path.write_text((ROOT / "scenes" / "default.toml").read_text().replace("polygons = 27403", "polygons = 2000"))
    scene, box, options = load(scene_path)
    lo, hi = scene.vertices.min(0), scene.vertices.max(0)
    half = 0.45 * float(min(hi[0] - lo[0], hi[1] - lo[1]))
    pts, nrm = on_surfaces(scene, ground_grid(200, half=half)[0])
    t0 = time.perf_counter()
    result = AnnualStudy(scene, box, options, pts, nrm, weather, gl_backend=args.gl, key_days=args.key_days,
                         keep_hourly=True).run(workers=0)
    t_dc = time.perf_counter() - t0
    st = result.stats
    gl = create_context(args.gl or "egl")
    from lumiscape.sky.weather import sun_positions

    alt, az, dist = sun_positions(weather)
    rng = np.random.default_rng(2026)
    sky_hours = np.nonzero(weather.dhi > 0)[0]
    sampled = np.sort(rng.choice(sky_hours, 100, replace=False))
    ref_sky = np.zeros((len(sampled), len(pts)))
    t0 = time.perf_counter()
    for k, h in enumerate(sampled):
        atmosphere = {"model": "perez", "horizontal_irradiance": float(weather.dhi[h]),
                      "direct_normal_Wm2": float(weather.dni[h])}
        illum = build_illumination(SunPosition(float(alt[h]), float(az[h]), float(dist[h])), atmosphere, box,
                                   weather.latitude, weather.longitude, int(weather.month[h]), correct=False)
        cand = CandidateSelector(scene, illum.box, options, pts, nrm, None)
        lit = light_points(gl, scene, illum, pts, nrm, options, Timings(), candidates=cand, passes=("skylight",))
        ref_sky[k] = lit.E_sky.sum(1)
    t_sky = time.perf_counter() - t0
    dc_sky = result.hourly["E_sky"][sampled].astype(float)
    open_ = ref_sky > 0.05 * weather.dhi[sampled][:, None]  # receivers in buildings see (almost) nothing
    rel = (dc_sky - ref_sky)[open_] / ref_sky[open_]
    # sun hours: a layer-3 pass at every sun-up hour
    from lumiscape.render.points import sun_visible_fractions
    from lumiscape.box.lighting import sun_only_illumination

    t0 = time.perf_counter()
    up = np.nonzero(alt > 0)[0]
    ref_f = np.zeros((len(weather), len(pts)), np.float32)
    for h in up:
        illum = sun_only_illumination(box, alt[h], az[h], dist[h])
        cand = CandidateSelector(scene, illum.box, options, pts, nrm, None)
        ref_f[h] = sun_visible_fractions(gl, scene, illum, pts, nrm, options, Timings(), candidates=cand)
    t_sun = time.perf_counter() - t0
    gl.release()
    ref_hours = ref_f.sum(0, dtype=np.float64)
    err_hours = result.metrics["sun_hours"] - ref_hours
    # where the study and the per-hour passes disagree, an independent ray cast decides
    # (`lumiscape.reference.sun_reference`, Embree, from the same lifted point): the passes are
    # not the truth either (eq. 2's
    # small-node boxes stand in for small distant nodes; the swept discs' proofs test polygons)
    from lumiscape.box.parallelepiped import lift_offset
    from lumiscape.reference import RayCaster, sun_reference

    study_f = result.hourly["sun_fraction"].astype(np.float64)
    hh, rr = np.nonzero(np.abs(study_f - ref_f) > 1e-6)
    caster = RayCaster(scene.vertices[scene.triangles])
    lift = lift_offset(scene.radius)

    def ray_cast(k, h, r):
        sun = SunPosition(float(alt[h]), float(az[h]), float(dist[h]))
        if nrm[r] @ sun.direction <= 0:
            return 0.0
        share = float(sun_reference(caster, sun.direction, sun.angular_radius, pts[r] + lift * nrm[r], rel_tol=2e-3,
                                    seed=k).value)
        # a disc that the horizon or the receiver's plane cuts: the ray cast has neither (rays
        # below them may pass the scene's edge or a small surface's), so only "all hidden" is sure
        margin = np.sin(sun.angular_radius)
        if (nrm[r] @ sun.direction <= margin or sun.direction[2] <= margin) and share > 0.0:
            return float(ref_f[h, r])
        return share

    cast = np.array([ray_cast(k, h, r) for k, (h, r) in enumerate(zip(hh, rr))])
    judged = ref_f.astype(np.float64).copy()
    judged[hh, rr] = cast
    err_judged = result.metrics["sun_hours"] - judged.sum(0)
    study_closer = np.abs(study_f[hh, rr] - cast) < np.abs(ref_f[hh, rr] - cast)
    rows = [["E_sky, 100 sampled hours x 200 receivers", f"{100 * np.sqrt(np.mean(rel ** 2)):.3f}% RMS",
             f"{100 * np.percentile(np.abs(rel), 99):.3f}% p99, {100 * np.abs(rel).max():.3f}% max",
             f"mean {100 * rel.mean():+.3f}%", "1% RMS"],
            ["sun hours a year per receiver", f"{np.abs(err_hours).max():.3f} h max",
             f"{np.sqrt(np.mean(err_hours ** 2)):.4f} h RMS", f"{np.sum(np.abs(err_hours) > 0.1)} receivers > 0.1 h",
             "0.1 h"],
            ["sun hours, the disagreements ray cast", f"{np.abs(err_judged).max():.3f} h max",
             f"{np.sqrt(np.mean(err_judged ** 2)):.4f} h RMS", f"{np.sum(np.abs(err_judged) > 0.1)} receivers > 0.1 h",
             "0.1 h"]]
    md = markdown(["quantity", "error", "spread", "", "target"], rows)
    md += (f"\n\nDaylight-coefficient study: {t_dc:.1f} s ({st['sun_positions_evaluated']} sun positions, "
           f"{st['receiver_positions_per_hour']:.3f} receiver-positions per receiver-hour, key days {args.key_days}); "
           f"per-hour references: skylight {t_sky:.1f} s for 100 hours, sun {t_sun:.1f} s for {len(up)} hours. "
           f"The study and the per-hour passes disagree at {len(hh)} of {len(up) * len(pts):,} receiver-hours; "
           f"there the ray cast is closer to the study at {int(study_closer.sum())}.")
    print(md)
    return md, {"rms_rel": float(np.sqrt(np.mean(rel ** 2))), "max_rel": float(np.abs(rel).max()), "mean_rel": float(rel.mean()),
                "sun_hours_max_err": float(np.abs(err_hours).max()), "sun_hours_rms_err": float(np.sqrt(np.mean(err_hours ** 2))),
                "sun_hours_max_err_judged": float(np.abs(err_judged).max()), "disagreements": int(len(hh)),
                "study_closer_to_ray_cast": int(study_closer.sum()),
                "dc_s": t_dc, "ref_sky_s": t_sky, "ref_sun_s": t_sun, "stats": {k: v for k, v in st.items() if k not in ("retried", "failed")}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--receivers", type=int, default=10_000)
    ap.add_argument("--key-days", type=int, default=8)
    ap.add_argument("--workers", type=int, default=0, help="0: in this process (default); else local Dask workers")
    ap.add_argument("--check", action="store_true", help="the accuracy check instead of the timing")
    ap.add_argument("--gl", default=None)
    args = ap.parse_args()
    md, data = check(args) if args.check else timing(args)
    save("annual_check" if args.check else "annual", md, data)


if __name__ == "__main__":
    main()
