"""The sky's remaining bias (issue: cost that follows detail, item 4): eq. 1 with each coverage
sample counted equally against each sample weighted by its own share of the element's light
(`render.sample_weights`), both against an independent ray-cast reference.

Receivers on the default scene, placed by geometry alone: a grid over the ground and roofs
(`studies.maps.surfaces_from_above`), and points 0.3 m in front of every wall of the
buildings' footprints at their foot. Each receiver's reference is `lumiscape.reference.sky_reference`
(Embree ray casting, stratified cosine-weighted samples to 0.1% standard error) over the same
corrected sky radiance, at the same lifted point. Receivers are grouped by how open they are
(the reference's E_sky over the open-sky value of their normal): open (at least 99%), partly
open (85-99%), and walls' feet and canyons (under 85%). Printed per group and setting: the mean
relative error (the bias), its standard error, RMS and the skylight passes' time (both settings
run side by side, three times, the fastest kept; a third setting with eq. 2's small-node boxes
off tells how much of what is left is theirs). Targets: |bias| at most 0.1% on open ground and 0.3%
at the foot of walls at the default grid.

    python benchmarks/sky_bias.py [--grid 24] [--reuse] [--gl egl]
"""
import argparse
import time

import numpy as np

from _common import RESULTS, ROOT, markdown, save


def receivers(scene, grid):
    """(points, normals, at a wall's foot (bool)) world metres: the ground/roof grid and the
    walls' feet, each on the surface found from above."""
    from lumiscape.studies.maps import building_footprints, surfaces_from_above

    lo, hi = scene.bounds
    half = 0.4 * float(min(hi[0] - lo[0], hi[1] - lo[1]))
    cx, cy = 0.5 * (lo[:2] + hi[:2])
    xs = np.linspace(cx - half, cx + half, grid)
    X, Y = np.meshgrid(xs, xs + 0.37)  # off the scene's round coordinates
    xy = [np.column_stack([X.ravel(), Y.ravel()])]
    feet = []
    for outline in building_footprints(scene, (cx - half, cx + half, cy - half, cy + half)):
        ring = np.asarray(outline, float)
        centre = ring.mean(axis=0)
        for a, b in zip(ring, np.roll(ring, -1, axis=0)):
            edge = b - a
            if np.linalg.norm(edge) < 2.0:
                continue
            out = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
            mid = 0.5 * (a + b)
            if out @ (mid - centre) < 0:
                out = -out
            feet.append(mid + 0.3 * out)
    xy.append(np.asarray(feet).reshape(-1, 2))
    xy = np.concatenate(xy)
    z, nrm, hit = surfaces_from_above(scene.vertices, scene.triangles, xy)
    at_foot = np.r_[np.zeros(grid * grid, bool), np.ones(len(xy) - grid * grid, bool)]
    keep = hit & (nrm[:, 2] > 0.95)  # flat ground and roofs
    return np.column_stack([xy, z])[keep], nrm[keep], at_foot[keep]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", type=int, default=24, help="grid points per side over the ground (default 24)")
    ap.add_argument("--gl", default=None)
    ap.add_argument("--reuse", action="store_true", help="reuse the references of an earlier run at the same receivers")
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
    pts, nrm, at_foot = receivers(scene, args.grid)
    caster = RayCaster(scene.vertices[scene.triangles])
    lift = lift_offset(scene.radius)
    gl = create_context(args.gl)
    rows, data = [], {"receivers": int(len(pts)), "walls_feet": int(at_foot.sum())}
    reference, t_ref = None, 0.0
    for preset in ("default", "accurate"):
        box, options = options_from_config(QUALITY_PRESETS[preset])
        illum = moment_illumination(scene, box)
        if reference is None:  # once: the presets' skies differ only in their scale (`sky_scale`)
            t0 = time.perf_counter()
            cached = RESULTS / "sky_bias_reference.npz"
            if args.reuse and cached.exists() and np.array_equal(np.load(cached)["points"], pts):
                reference = (1.0, np.load(cached)["E_sky"])
            else:
                reference = (illum.sky_scale, np.array([
                    sky_reference(caster, illum.sky_radiance, p + lift * n, n, rel_tol=1e-3, seed=k).value.sum()
                    for k, (p, n) in enumerate(zip(pts, nrm))]))
                RESULTS.mkdir(parents=True, exist_ok=True)
                np.savez(cached, points=pts, E_sky=reference[1] / illum.sky_scale)
                reference = (1.0, reference[1] / illum.sky_scale)
            t_ref = time.perf_counter() - t0
        ref = reference[1] * illum.sky_scale / reference[0]
        openness = ref / open_sky_irradiance(illum.box, nrm).sum(axis=1)
        groups = {"open (>= 99%)": openness >= 0.99, "partly open (85-99%)": (openness >= 0.85) & (openness < 0.99),
                  "walls' feet and canyons (< 85%)": openness < 0.85}
        results, seconds = {}, {}
        settings = {"equal samples (before)": {"sample_weights": False}, "per-sample weights": {},
                    "per-sample weights, small nodes drawn as they are": {"small_node": False}}
        for rnd in range(3):  # side by side, three times: the fastest run of each counts
            for label, change in (settings.items() if rnd % 2 == 0 else reversed(settings.items())):
                opts = replace(options, **change)
                t0 = time.perf_counter()
                cand = CandidateSelector(scene, illum.box, opts, pts, nrm, None)
                lit = light_points(gl, scene, illum, pts, nrm, opts, Timings(), candidates=cand, passes=("skylight",))
                dt = time.perf_counter() - t0
                seconds[label] = min(seconds.get(label, np.inf), dt)
                results[label] = lit.E_sky.sum(axis=1)
        for label in settings:
            rel = results[label] / ref - 1.0
            for name, sel in groups.items():
                if not sel.any():
                    continue
                r = rel[sel]
                rows.append([preset, label, name, int(sel.sum()), f"{100 * r.mean():+.3f}%",
                             f"{100 * r.std(ddof=1) / np.sqrt(max(len(r), 2)):.3f}%" if len(r) > 1 else "-",
                             f"{100 * np.sqrt(np.mean(r ** 2)):.3f}%", f"{seconds[label]:.2f}"])
                data[f"{preset}/{label}/{name}"] = {
                    "n": int(sel.sum()), "bias": float(r.mean()), "rms": float(np.sqrt(np.mean(r ** 2))),
                    "seconds": seconds[label]}
        print(f"{preset}: references for {len(pts)} receivers in {t_ref:.1f} s ({caster.backend}); "
              f"{int(at_foot.sum())} at walls' feet", flush=True)
    gl.release()
    md = markdown(["preset", "eq. 1 samples", "receivers", "n", "bias (mean rel. error)", "its std. error", "RMS",
                   "skylight passes (s)"], rows)
    print(md)
    save("sky_bias", md, data)


if __name__ == "__main__":
    main()
