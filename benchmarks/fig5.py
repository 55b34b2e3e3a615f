"""Reproduce the paper's Fig. 5: render time against polygon count, both methods, log-log.

Generated landscapes from about 1,000 to 250,000 polygons at a fixed image size; the
conventional method runs while its predicted time stays under --cap seconds. Prints the times
and the fitted exponent of each method (time ~ n^k), and writes a PNG plot, Markdown and JSON
to benchmarks/results/.

    python benchmarks/fig5.py [--width 48 --height 36] [--cap 120] [--gl egl]
"""
import numpy as np

from _common import RESULTS, ROOT, image_parser, markdown, save
from lumiscape.scene.camera import Camera
from lumiscape.gpu import create_context
from lumiscape.render.options import options_from_config
from lumiscape.render.pipeline import render
from lumiscape.scene.loader import load_scene

COUNTS = (1000, 3000, 10000, 27403, 100000, 250000)


def fit_exponent(n, t):
    n, t = np.log(np.asarray(n, float)), np.log(np.asarray(t, float))
    return float(np.polyfit(n, t, 1)[0]) if len(n) >= 2 else float("nan")


def main():
    ap = image_parser(48, 36)
    ap.add_argument("--cap", type=float, default=120.0, help="skip conventional runs predicted to exceed this (s)")
    ap.add_argument("--counts", type=int, nargs="*", default=list(COUNTS))
    args = ap.parse_args()
    gl = create_context(args.gl)
    # one warm-up render, so that the first point of the fit pays no first-call costs
    warm = load_scene(ROOT / "scenes" / "default.toml", ["generate.polygons=1000"])
    box, options = options_from_config({**warm.section("render"), "supersample": 1, "point_stride": 1}, "proposed")
    render(gl, warm, Camera.from_config(warm.section("camera"), 16, 12), box, options)
    times = {"conventional": {}, "proposed": {}}
    occlusion = {"conventional": {}, "proposed": {}}
    for n in args.counts:
        scene = load_scene(ROOT / "scenes" / "default.toml", [f"generate.polygons={n}"])
        camera = Camera.from_config(scene.section("camera"), args.width, args.height)
        for method in ("proposed", "conventional"):
            done = times[method]
            if method == "conventional" and done:
                last_n = max(done)
                if done[last_n] * (n / last_n) ** max(fit_exponent(list(done), list(done.values())), 1.0) > args.cap:
                    continue
            box, options = options_from_config({**scene.section("render"), "supersample": 1, "point_stride": 1}, method)
            st = render(gl, scene, camera, box, options).stats
            done[n] = st["timings"]["total"]
            occlusion[method][n] = st["timings"]["occlusion_sky"] + st["timings"]["occlusion_direct"]
            print(f"{n:>8} polygons  {method:<12} {done[n]:8.2f} s", flush=True)
    k = {m: fit_exponent(list(times[m]), list(times[m].values())) for m in times}
    rows = [[n, f"{times['conventional'].get(n, float('nan')):.2f}", f"{times['proposed'][n]:.2f}"] for n in args.counts]
    md = (f"Image {args.width}x{args.height}, {gl.info()['renderer']}\n\n"
          + markdown(["polygons", "conventional (s)", "proposed (s)"], rows)
          + f"\n\nFitted exponent (time ~ n^k): conventional k = {k['conventional']:.2f}, proposed k = {k['proposed']:.2f}"
          + " (the paper: about 2 and 1).")
    print(md)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4.2))
        for m, style in (("conventional", "o-"), ("proposed", "s-")):
            ns = sorted(times[m])
            ax.loglog(ns, [times[m][x] for x in ns], style, label=f"{m} (k = {k[m]:.2f})")
        ax.set_xlabel("polygons")
        ax.set_ylabel("render time (s)")
        ax.set_title(f"Fig. 5 reproduced ({args.width}x{args.height}, {gl.info()['renderer'].split(' (')[0]})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        RESULTS.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(RESULTS / "fig5.png", dpi=120)
        print(f"[wrote {RESULTS / 'fig5.png'}]")
    except ImportError:
        print("matplotlib not installed (pip install -e .[bench]): no plot")
    save("fig5", md, {"times": times, "occlusion": occlusion, "exponent": k})


if __name__ == "__main__":
    main()
