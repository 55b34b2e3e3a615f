"""Reproduce the paper's Table 1: the default 27,403-polygon scene, both methods, same image,
with the paper's 0/1 H_i (supersample 1).

Prints the paper's rows with our columns, our proposed/conventional ratios and the paper's
columns beside them, and writes Markdown and JSON to benchmarks/results/. Three proposed
columns: the paper's three reductions alone (§4); plus near-first coverage culling in the
skylight passes (exact; `occlusion.DrawRanges`); plus triangle culling on the device (exact;
`occlusion.OcclusionRenderer`), our default. A peer column casts
the same element-centre rays with Embree (embreex) for the same points, and checks its H_i
against the GL coverage except where an element is cut by an edge.

    python benchmarks/table1.py [--width 64 --height 48] [--small] [--repeat 3] [--gl egl|osmesa]
"""
import argparse
import time

import numpy as np

from _common import ROOT, markdown, save
from lumiscape.sky.atmosphere import optical_depth_table
from lumiscape.scene.camera import Camera
from lumiscape.gpu import create_context
from lumiscape.box.parallelepiped import lift_offset
from lumiscape.gpu.occlusion import OcclusionRenderer
from lumiscape.output import display_image
from lumiscape.render.options import options_from_config
from lumiscape.render.pipeline import render
from lumiscape.render.timings import TIMING_ROWS
from lumiscape.scene.loader import load_scene
from lumiscape.render.visible import extract_visible_surfaces

PAPER = {  # Table 1, seconds: (conventional, proposed)
    "sky_distribution": (3.9, 3.5), "visible_surfaces": (3.4, 4.8), "candidate_limitation": (None, 69.6),
    "occlusion_sky": (12821.6, 1172.4), "illuminance_sky": (14.1, 14.8), "occlusion_direct": (33726.2, 1019.5),
    "illuminance_direct": (224.4, 148.2), "other": (10.6, 6.6), "total": (46804.2, 2439.4)}


def embree_peer(scene, illum, points, normals, gl, sample=300):
    """Time of an Embree cast of every point's sky and sun element-centre rays, and agreement of
    its H_i with the GL coverage on `sample` points (elements whose corners agree only)."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    box = illum.box
    origin = scene.origin
    tris = (scene.vertices[scene.triangles] - origin).astype(np.float32)
    es = rtcs.EmbreeScene()
    TriangleMesh(es, tris)
    lift = lift_offset(scene.radius)
    eyes = points + lift * normals - origin
    sky = box.sky_mask
    sun_vol = box.volumes[box.sun_volume]
    xs, ys = sun_vol.cell_edges()
    sun_dirs = sun_vol.point(0.5 * (xs[box.sun_cell_i] + xs[box.sun_cell_i + 1]), 0.5 * (ys[box.sun_cell_j] + ys[box.sun_cell_j + 1]))
    dirs = np.concatenate([box.direction[sky], sun_dirs / np.linalg.norm(sun_dirs, axis=1, keepdims=True)]).astype(np.float32)
    t0 = time.perf_counter()
    for s in range(0, len(eyes), 2000):
        e = eyes[s:s + 2000]
        o = np.repeat(e, len(dirs), axis=0).astype(np.float32)
        d = np.tile(dirs, (len(e), 1))
        es.run(o, d, query="OCCLUDED")
    seconds = time.perf_counter() - t0
    # agreement on a sample of points, every sky element
    rng = np.random.default_rng(0)
    pick = rng.choice(len(eyes), size=min(sample, len(eyes)), replace=False)
    r = OcclusionRenderer(gl, box, scene.vertices - origin, scene.triangles, box.sky_volumes, near=lift / 4, horizon=False)
    H, _, _ = r.render(eyes[pick], np.zeros((len(pick), 3)), np.ones((len(pick), len(box.sky_volumes)), bool))
    r.release()
    centre = box.direction[sky].astype(np.float32)
    agree = total = 0
    for k, p in enumerate(pick):
        o = np.repeat(eyes[p][None], len(centre), 0).astype(np.float32)
        hit = es.run(o, centre, query="OCCLUDED") != -1
        same = np.ones(len(centre), bool)
        for a in (0, 1):
            for b in (0, 1):
                cd = []
                for e in np.nonzero(sky)[0]:
                    vol = box.volumes[box.volume_index[e]]
                    ex, ey = vol.cell_edges()
                    cd.append(vol.point(ex[box.cell_i[e] + a], ey[box.cell_j[e] + b]))
                cd = np.array(cd, np.float32)
                same &= (es.run(o, cd, query="OCCLUDED") != -1) == hit
        gl_hit = H[k][sky] < 0.5
        agree += int((gl_hit[same] == hit[same]).sum())
        total += int(same.sum())
        if k >= 40:  # corner rays are slow to set up in Python; 40 points are plenty
            break
    return seconds, agree, total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=None)
    ap.add_argument("--height", type=int, default=None)
    ap.add_argument("--small", action="store_true", help="64 x 48: the conventional column finishes in about a minute")
    ap.add_argument("--gl", default=None)
    ap.add_argument("--no-embree", action="store_true")
    ap.add_argument("--supersample", type=int, default=1,
                    help="coverage supersampling of every column (1: the paper's 0/1 H_i; 2: lumiscape's default)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="render each column N times, interleaved, and keep each column's fastest total")
    args = ap.parse_args()
    w, h = (64, 48) if args.small or args.width is None else (args.width, args.height or args.width * 3 // 4)
    scene = load_scene(ROOT / "scenes" / "default.toml")
    camera = Camera.from_config(scene.section("camera"), w, h)
    gl = create_context(args.gl)
    stats = {}
    # one warm-up render, so that no column pays for first-call costs (imports, shader compiles)
    box, options = options_from_config({**scene.section("render"), "supersample": 1, "point_stride": 1}, "proposed")
    render(gl, scene, Camera.from_config(scene.section("camera"), 16, 12), box, options)
    columns = [("conventional", "conventional", {}, "ours conventional"),
               ("proposed_s4", "proposed", {"near_first": False, "triangle_cull": False}, "ours proposed, §4"),
               ("proposed_nf", "proposed", {"triangle_cull": False}, "+ near-first"),
               ("proposed", "proposed", {}, "+ triangle culling (default)")]
    pngs = {}
    for _ in range(max(args.repeat, 1)):
        for name, method, extra, _label in columns:
            optical_depth_table.cache_clear()  # each column builds its own tables: a fair first row
            box, options = options_from_config({**scene.section("render"), "supersample": args.supersample, "point_stride": 1, **extra}, method)
            result = render(gl, scene, camera, box, options)
            pngs[name] = display_image(result.radiance, result.white_radiance, options.exposure).astype(int)
            if name not in stats or result.stats["timings"]["total"] < stats[name]["timings"]["total"]:
                stats[name] = result.stats
    times = {name: stats[name]["timings"] for name, *_ in columns}
    c, p = times["conventional"], times["proposed"]
    pct = lambda a, b: "-" if b == 0 else f"{100 * a / b:.1f}%"  # noqa: E731
    rows = []
    for k in TIMING_ROWS:
        pc, pp = PAPER[k]
        row = [k, f"{c[k]:.3f}"]
        for name, *_ in columns[1:]:
            row += [f"{times[name][k]:.3f}", pct(times[name][k], c[k])]
        rows.append(row + ["-" if pc is None else f"{pc:,.1f}", f"{pp:,.1f}", "-" if pc is None else f"{100 * pp / pc:.1f}%"])
    counts = stats["proposed"]["counts"]
    data = {"image": [w, h], **stats, "paper": PAPER}
    header = ["row", columns[0][3] + " (s)"]
    for *_, label in columns[1:]:
        header += [label + " (s)", "ratio"]
    md = (f"Default scene, {scene.n_polygons} polygons, {w}x{h}, {counts['points']} points, supersample {args.supersample}, "
          f"{gl.info()['renderer']}\n\n"
          + markdown(header + ["paper conventional (s)", "paper proposed (s)", "paper ratio"], rows))
    cc = stats["conventional"]["counts"]
    md += "\n\nTriangle-tile pairs drawn, skylight: " + " / ".join(
        f"{label} {stats[name]['counts']['sky_triangle_tiles']:,}"
        + ("" if name == "conventional" else f" ({100 * stats[name]['counts']['sky_triangle_tiles'] / cc['sky_triangle_tiles']:.2f}%)")
        for name, _m, _e, label in columns)
    md += "; direct light: " + " / ".join(
        f"{label} {stats[name]['counts']['sun_triangle_tiles']:,}" for name, _m, _e, label in columns)
    tested = counts['sky_triangle_tiles'] + counts['sky_triangle_culled_triangle_tiles'] + counts['sky_written_triangle_tiles']
    md += (f". Triangle culling tested {tested:,} skylight pairs on the device, wrote the coverage of "
           f"{counts['sky_written_triangle_tiles']:,} itself and drew {counts['sky_triangle_tiles']:,}.")
    md += ("\n\nRun on worker threads while the device drew (so in no row; the rows are the main thread's "
           "wall time): " + " / ".join(
               f"{label} candidate lists {stats[name]['counts'].get('candidate_lists_overlapped_s', 0.0):.2f} s, "
               f"illuminance {stats[name]['counts'].get('illuminance_overlapped_s', 0.0):.2f} s"
               for name, _m, _e, label in columns) + ".")
    md += "\n\n8-bit PNG difference from the conventional image: " + "; ".join(
        f"{label} largest {int(np.abs(pngs[name] - pngs['conventional']).max())} levels, "
        f"{int((np.abs(pngs[name] - pngs['conventional']).max(-1) > 3).sum())} pixels over 3"
        for name, _m, _e, label in columns[1:]) + "."
    data["png_difference"] = {name: int(np.abs(pngs[name] - pngs["conventional"]).max()) for name, *_ in columns[1:]}
    targets = [("total", 5.0), ("occlusion_sky", 9.0), ("occlusion_direct", 3.0)]
    md += "\n\nTargets (proposed, default / conventional): " + "; ".join(
        f"{k} {100 * p[k] / c[k]:.1f}% (target <= {t:.0f}%: {'met' if 100 * p[k] / c[k] <= t else 'NOT met'})"
        for k, t in targets) + "."
    if not args.no_embree:
        vis = extract_visible_surfaces(gl, scene, camera)
        from lumiscape.render.pipeline import moment_illumination

        box, _ = options_from_config({**scene.section("render"), "supersample": 1, "point_stride": 1}, "proposed")
        illum = moment_illumination(scene, box)
        seconds, agree, total = embree_peer(scene, illum, vis.points, vis.normals, gl)
        occl = p["occlusion_sky"] + p["occlusion_direct"] + p["candidate_limitation"]
        md += (f"\n\nEmbree peer (embreex, element-centre rays of every sky and sun element, same points): "
               f"{seconds:.3f} s; proposed occlusion + candidate limitation {occl:.3f} s = {occl / seconds:.2f} x Embree. "
               f"H_i agreement with GL coverage on elements not cut by an edge: {agree}/{total} ({100 * agree / max(total, 1):.2f}%).")
        data["embree"] = {"seconds": seconds, "agree": agree, "checked": total}
    print(md)
    name = "table1" if (w, h) == (64, 48) else f"table1_{w}x{h}"
    save(name if args.supersample == 1 else f"{name}_supersample{args.supersample}", md, data)


if __name__ == "__main__":
    main()
