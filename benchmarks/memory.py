"""Peak resident memory of renders at 27k, 250k and 1M polygons (issue: hard cases, scale).

Each render runs in its own process (generated landscape, proposed method, small image) and
reports its peak resident set size (ru_maxrss). Target: growth at most linear in the polygon
count, under 4 GiB at 1M.

    python benchmarks/memory.py [--counts 27403 250000 1000000] [--width 48 --height 36]
"""
import argparse
import json
import subprocess
import sys

from _common import ROOT, markdown, save

CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, {root!r})
from lumiscape.scene.camera import Camera
from lumiscape.gpu import create_context
from lumiscape.render.options import options_from_config
from lumiscape.render.pipeline import render
from lumiscape.scene.loader import load_scene
scene = load_scene({scene!r}, ["generate.polygons={n}"])
box, options = options_from_config({{**scene.section("render"), "supersample": 1, "point_stride": 1}})
cam = Camera.from_config(scene.section("camera"), {w}, {h})
t0 = time.perf_counter()
res = render(create_context(), scene, cam, box, options)
print(json.dumps({{"seconds": time.perf_counter() - t0, "peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--counts", type=int, nargs="*", default=[27403, 250000, 1000000])
    ap.add_argument("--width", type=int, default=48)
    ap.add_argument("--height", type=int, default=36)
    args = ap.parse_args()
    rows, data = [], {}
    for n in args.counts:
        code = CHILD.format(root=str(ROOT), scene=str(ROOT / "scenes" / "default.toml"), n=n, w=args.width, h=args.height)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        data[n] = r
        rows.append([f"{n:,}", f"{r['peak_rss_MiB']:.0f}", f"{r['peak_rss_MiB'] / n * 1e3:.2f}", f"{r['seconds']:.1f}"])
        print(rows[-1], flush=True)
    md = markdown(["polygons", "peak RSS (MiB)", "MiB per 1,000 polygons", "render (s)"], rows)
    print(md)
    save("memory", md, data)


if __name__ == "__main__":
    main()
