"""Study throughput on Dask (issue 8): a winter-solstice 08:00-16:00 study on a ground grid
among the default scene's buildings, run side by side in one process tree:

- plain: every step in this process, no Dask, llvmpipe with its default threads;
- Dask, 1 worker, one rasteriser thread (LP_NUM_THREADS=1), the worker pinned to one core
  (llvmpipe's rasteriser thread runs beside the task's thread and would take the idle core);
- Dask, 2 workers, one rasteriser thread each, each pinned to its own core: the scaling per
  core (target >= 1.7x of 1 worker); and the same unpinned;
- Dask, 1 worker with all the cores' threads: what the Dask path costs when it brings nothing.

Each configuration computes every step afresh (no cache) and all must give identical numbers.

    python benchmarks/study.py                 # 20 x 20 grid, 30-minute steps (a few minutes)
    python benchmarks/study.py --full          # the issue's 100 x 100 grid, 10-minute steps (hours here)
    python benchmarks/study.py --grid 100 --step 2h --scaling-only   # that grid, 5 steps (15 min here)
"""
import argparse
import datetime as dt
import os
import time

import numpy as np

from _common import ROOT, markdown, save
from lumiscape.studies.maps import parse_grid
from lumiscape.render.options import options_from_config
from lumiscape.scene.loader import load_scene
from lumiscape.studies.study import Study, StudyWindow, local_cluster, parse_step, pin_worker_threads


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", type=int, default=20, help="receivers per side of the 100 m x 100 m grid")
    ap.add_argument("--step", default="30min")
    ap.add_argument("--full", action="store_true", help="100 x 100 receivers at 10-minute steps")
    ap.add_argument("--gl", default=None)
    ap.add_argument("--quality", default=None, choices=("draft", "default", "accurate"))
    ap.add_argument("--scaling-only", action="store_true", help="only the pinned 1- and 2-worker runs")
    args = ap.parse_args()
    if args.full:
        args.grid, args.step = 100, "10min"
    if "LP_NUM_THREADS" in os.environ:
        raise SystemExit("unset LP_NUM_THREADS: the benchmark sets it per configuration")
    from distributed import Client

    from lumiscape.render.options import QUALITY_PRESETS

    scene = load_scene(ROOT / "scenes" / "default.toml", None, QUALITY_PRESETS.get(args.quality))
    box, options = options_from_config(scene.section("render"))
    # the town's flat centre (z = 0 there), among the buildings: streets, yards and walls
    grid = parse_grid(f"ground:-50,-50,50,50,{args.grid},{args.grid},0.05")
    window = StudyWindow.build(dt.date(2026, 12, 21), 8.0, 16.0, parse_step(args.step), scene.time.tzinfo)
    tasks = len(window.times) + 1
    cores = os.cpu_count() or 1

    def study():
        return Study(scene, box, options, grid.points, grid.normals, window, gl_backend=args.gl)

    def on_cluster(n, threads, pin=False):
        cluster = local_cluster(n, threads)
        with Client(cluster) as client:
            client.wait_for_workers(n)
            if pin:  # worker k on core k: each worker's threads share one core
                for k, address in enumerate(sorted(client.nthreads())):
                    client.run(pin_worker_threads, [k % cores], workers=[address])
            t0 = time.perf_counter()
            r = study().run(client=client)
            seconds = time.perf_counter() - t0
        cluster.close()
        return seconds, r

    configs = [
        ("plain, one process (no Dask)", f"default ({cores})", lambda: _timed(lambda: study().run(workers=0))),
        ("Dask, 1 worker", "1, on one core", lambda: on_cluster(1, 1, pin=True)),
        ("Dask, 2 workers", "1 each, one core each", lambda: on_cluster(2, 1, pin=True)),
        ("Dask, 2 workers, unpinned", "1 each", lambda: on_cluster(2, 1)),
        (f"Dask, 1 worker, {cores} threads", str(cores), lambda: on_cluster(1, cores)),
    ]
    if args.scaling_only:
        configs = configs[1:3]
    rows, data, reference = [], {}, None
    for name, threads, run in configs:
        seconds, r = run()
        values = np.concatenate([r.sun_hours, r.shade_hours, r.H_total, r.sky_factor])
        reference = values if reference is None else reference
        same = bool(np.array_equal(values, reference))
        data[name] = {"seconds": seconds, "tasks_per_s": tasks / seconds, "identical": same,
                      "rasteriser_threads": threads}
        rows.append([name, threads, f"{seconds:.1f}", f"{tasks / seconds:.3f}", "yes" if same else "NO"])
        print(rows[-1], flush=True)
    one, two = data["Dask, 1 worker"], data["Dask, 2 workers"]
    plain = data.get("plain, one process (no Dask)")
    best_name = max((k for k in data if k.startswith("Dask")), key=lambda k: data[k]["tasks_per_s"])
    scaling = two["tasks_per_s"] / one["tasks_per_s"]
    versus_plain = data[best_name]["tasks_per_s"] / plain["tasks_per_s"] if plain else float("nan")
    summary = {"scaling_2_over_1_worker": scaling, "best_dask": best_name, "best_dask_over_plain": versus_plain,
               "receivers": len(grid.points), "steps": len(window.times), "step": args.step}
    data["summary"] = summary
    md = (f"Study of {len(grid.points)} receivers x {len(window.times)} steps ({args.step}, 2026-12-21 08:00-16:00) "
          f"+ the sky factor, {cores} cores\n\n"
          + markdown(["configuration", "rasteriser threads", "time (s)", "tasks/s", "same numbers"], rows)
          + f"\n\n2 workers / 1 worker (one thread each): {scaling:.2f}x (target >= 1.7x)\n"
          + (f"best Dask configuration ({best_name}) / plain process: {versus_plain:.2f}x" if plain else
             "plain process: not run (--scaling-only)"))
    print(md)
    save(f"study_{len(grid.points)}x{len(window.times)}", md, data)


def _timed(fn):
    t0 = time.perf_counter()
    r = fn()
    return time.perf_counter() - t0, r


if __name__ == "__main__":
    main()
