"""Irradiance at many receivers (issue: hardening, "under load"): `lumiscape irradiance` on a
ground grid over the whole default scene (400 m x 400 m at z = 0.05 m), run as a user runs it,
in its own process, with its peak resident memory (ru_maxrss of the child).

The grid runs at the scene's own quality (the `default` preset: its skylight at adaptive
points, `render.receivers.GridGeometry`). Its error is taken against every receiver computed:
--sample random receivers of each grid are run again through ``--points`` (no grid, so each is
a calculation point of its own, as with ``render.point_stride = 1``), and compared receiver by
receiver: RMS and 99th percentile of the relative error of E_sky and of E_sky + E_sun on the
receivers whose reference E_sky is at least 1% of the grid's largest (an open receiver's), and
whether the inside flags agree. Grids of at most --every-max receivers are also run whole with
every receiver computed, for the time beside the adaptive one's.

(The terrain of the default scene rises above z = 0.05 m over about a third of the area: those
receivers lie under it, and many of them inside it; they are counted like any others.)

Target: 1,000,000 receivers within 5 minutes on this machine (2 cores, llvmpipe) in under
2 GiB, with a progress bar. Smaller counts give the cost per receiver.

    python benchmarks/receivers.py [--counts 10000 100000 1000000] [--sample 2000] [--gl egl]
"""
import argparse
import csv
import math
import resource
import subprocess
import sys
import time

import numpy as np

from _common import RESULTS, ROOT, markdown, save

COLUMNS = ("E_sky", "E_sun", "E_total", "sun_fraction", "inside")


def run_irradiance(where, out, stats, gl, extra=()):
    """Run `lumiscape irradiance` in its own process: (wall s, peak RSS of the largest child so far
    in KiB, whether this run set it, its stats)."""
    import json

    cmd = [sys.executable, "-m", "lumiscape", "irradiance", str(ROOT / "scenes" / "default.toml"), *where,
           "-o", str(out), "--stats", str(stats), "--quiet", *extra]
    if gl:
        cmd += ["--gl", gl]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, peak, peak > before, json.loads(stats.read_text())


def read_columns(path, rows=None):
    """The result columns of an irradiance CSV (optionally only the given row numbers)."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    if rows is not None:
        data = data[rows]
    return {k: np.asarray(data[k], float) for k in ("x", "y", "z", "nx", "ny", "nz") + COLUMNS}


def errors(got, ref):
    """Relative errors of E_sky and E_total on the receivers whose reference E_sky is at least 1%
    of the largest: (RMS, p99) each, in percent; inside flags that differ; sun fractions that differ."""
    lit = ref["E_sky"] >= 0.01 * ref["E_sky"].max()
    out = {}
    for key in ("E_sky", "E_total"):
        rel = got[key][lit] / ref[key][lit] - 1.0
        out[key] = (100 * float(np.sqrt(np.mean(rel ** 2))), 100 * float(np.percentile(np.abs(rel), 99)))
    out["inside_differ"] = int((got["inside"] != ref["inside"]).sum())
    out["sun_fraction_differ"] = int((np.abs(got["sun_fraction"] - ref["sun_fraction"]) > 1e-6).sum())
    out["scored"] = int(lit.sum())
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--counts", type=int, nargs="*", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--sample", type=int, default=2000, help="receivers of each grid computed one by one as the reference")
    ap.add_argument("--every-max", type=int, default=10_000, help="grids up to this size are also run with every receiver computed")
    ap.add_argument("--gl", default=None)
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows, data = [], {}
    for n in args.counts:
        side = int(round(math.sqrt(n)))
        count = side * side
        grid = ["--grid", f"ground:-200,-200,200,200,{side},{side},0.05"]
        out, stats = RESULTS / f"receivers_{count}.csv", RESULTS / f"receivers_{count}.json"
        wall, peak, own_peak, s = run_irradiance(grid, out, stats, args.gl)
        t, c = s["timings"], s["counts"]
        entry = {"wall_s": wall, "peak_rss_MiB": peak / 1024, "peak_is_of_this_run": own_peak, "timings": t,
                 "counts": c}
        # the reference: a random sample of the same receivers, each computed on its own
        pick = np.sort(np.random.default_rng(count).choice(count, min(args.sample, count), replace=False))
        got = read_columns(out, pick)
        pts = RESULTS / f"receivers_{count}_sample.csv"
        with pts.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["x", "y", "z", "nx", "ny", "nz"])
            w.writerows(np.column_stack([got[k] for k in ("x", "y", "z", "nx", "ny", "nz")]).tolist())
        ref_out, ref_stats = RESULTS / f"receivers_{count}_sample_out.csv", RESULTS / f"receivers_{count}_sample.json"
        ref_wall, _, _, _ = run_irradiance(["--points", str(pts)], ref_out, ref_stats, args.gl)
        err = errors(got, read_columns(ref_out))
        entry.update({"errors": err, "reference_sample": len(pick), "reference_wall_s": ref_wall})
        every = ""
        if count <= args.every_max:
            e_out, e_stats = RESULTS / f"receivers_{count}_every.csv", RESULTS / f"receivers_{count}_every.json"
            e_wall, _, _, _ = run_irradiance(grid, e_out, e_stats, args.gl, ["--set", "render.point_stride=1"])
            entry["every_receiver_wall_s"] = e_wall
            every = f"{e_wall:.1f}"
            e_out.unlink()
        data[count] = entry
        rows.append([f"{count:,}", f"{wall:.1f}", every, f"{1e3 * wall / count:.2f}", f"{peak / 1024:.0f}",
                     f"{c.get('sky_points', count):,} ({100 * c.get('sky_points', count) / count:.0f}%)",
                     f"{t['occlusion_sky']:.1f}", f"{t['occlusion_direct']:.1f}",
                     f"{c.get('inside_receivers', 0):,}",
                     "%.2f%% / %.2f%%" % err["E_sky"], "%.2f%% / %.2f%%" % err["E_total"],
                     f"{err['inside_differ']} / {err['sun_fraction_differ']}"])
        print(rows[-1], flush=True)
        for f in (out, pts, ref_out):
            f.unlink()
    md = markdown(["receivers", "wall (s)", "every receiver computed (s)", "ms per receiver", "peak RSS (MiB)",
                   "skylight points", "skylight passes (s)", "sun passes (s)", "inside solids",
                   "E_sky RMS / p99", "E_total RMS / p99", "inside / sun fraction differ"], rows)
    md += (f"\n\nErrors against {args.sample:,} random receivers of each grid computed one by one"
           " (receivers whose E_sky is at least 1% of the grid's largest).")
    print(md)
    save("receivers", md, data)


if __name__ == "__main__":
    main()
