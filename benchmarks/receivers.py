"""Irradiance at many receivers (issue: hardening, "under load"): `lumiscape irradiance` on a
ground grid over the whole default scene (400 m x 400 m, 5 cm above the ground), run as a user
runs it, in its own process, with its peak resident memory (ru_maxrss of the child).

Target: 1,000,000 receivers within 5 minutes on this machine (2 cores, llvmpipe) in under
2 GiB, with a progress bar. Smaller counts give the cost per receiver.

    python benchmarks/receivers.py [--counts 10000 100000 1000000] [--gl egl]
"""
import argparse
import json
import math
import resource
import subprocess
import sys
import time

from _common import RESULTS, ROOT, markdown, save


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--counts", type=int, nargs="*", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--gl", default=None)
    args = ap.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows, data = [], {}
    for n in args.counts:
        side = int(round(math.sqrt(n)))
        out, stats = RESULTS / f"receivers_{side * side}.csv", RESULTS / f"receivers_{side * side}.json"
        cmd = [sys.executable, "-m", "lumiscape", "irradiance", str(ROOT / "scenes" / "default.toml"),
               "--grid", f"ground:-200,-200,200,200,{side},{side},0.05", "-o", str(out), "--stats", str(stats), "--quiet"]
        if args.gl:
            cmd += ["--gl", args.gl]
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # the largest child so far
        s = json.loads(stats.read_text())
        t = s["timings"]
        data[side * side] = {"wall_s": wall, "peak_rss_MiB": peak / 1024, "timings": t, "counts": s["counts"],
                             "peak_is_of_this_run": peak > before}
        rows.append([f"{side * side:,}", f"{wall:.1f}", f"{1e3 * wall / (side * side):.2f}", f"{peak / 1024:.0f}",
                     f"{t['candidate_limitation']:.1f}", f"{t['occlusion_sky']:.1f}", f"{t['occlusion_direct']:.1f}",
                     f"{s['counts'].get('inside_receivers', 0):,}"])
        print(rows[-1], flush=True)
        out.unlink()
    md = markdown(["receivers", "wall (s)", "ms per receiver", "peak RSS (MiB)", "candidate lists (s)",
                   "skylight passes (s)", "sun passes (s)", "inside solids"], rows)
    print(md)
    save("receivers", md, data)


if __name__ == "__main__":
    main()
