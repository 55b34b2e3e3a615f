"""Occlusion-pass throughput of the pipeline against a bare moderngl draw (issue: GL pipeline).

Runs the conventional method (every polygon in every tile) on the default scene at a small
image size and, in the same run, one bare instanced draw of the same triangles into the same
number of tiles with the same shader and framebuffer, read back once. Prints both
throughputs in triangle-tile pairs per second, their ratio, and every Table 1 row.

    python benchmarks/occlusion_throughput.py [--width 64 --height 48] [--gl egl|osmesa]
"""
import time

import numpy as np

from _common import ROOT, image_parser, markdown, save
from lumiscape.scene.camera import Camera
from lumiscape.gpu import create_context
from lumiscape.render.options import options_from_config
from lumiscape.render.pipeline import render
from lumiscape.render.timings import TIMING_ROWS
from lumiscape.scene.loader import load_scene
from lumiscape.render.visible import extract_visible_surfaces


def bare_draw(gl, scene, illum, points, normals):
    """The same tiles as the pipeline's skylight pass (same records, shader and framebuffer),
    drawn by one plain instanced draw of every triangle, read back once: no indirect commands,
    no coverage bookkeeping, no Python per batch."""
    from lumiscape.box.parallelepiped import lift_offset
    from lumiscape.gpu.occlusion import OcclusionRenderer

    box = illum.box
    lift = lift_offset(scene.radius)
    r = OcclusionRenderer(gl, box, scene.vertices - scene.origin, scene.triangles, box.sky_volumes, near=lift / 4)
    eyes = points + lift * normals - scene.origin
    mask = box.volumes_in_front(normals, box.sky_volumes)
    total, tiles = 0.0, 0
    for start in range(0, len(eyes), r.points_per_batch):
        sl = slice(start, start + r.points_per_batch)
        target = r._targets[0]
        _, _, records = r.instance_records(target, eyes[sl], normals[sl], mask[sl])
        r._upload(target, records, np.zeros((1, 5), "u4"))
        fbo = target.fbo
        t0 = time.perf_counter()
        fbo.use()
        fbo.clear()
        r.gl.enable_clip_distances(5)
        r.prog["near"].value = r.near
        target.vao.render(mode=gl.ctx.TRIANGLES, instances=len(records))
        fbo.read(viewport=(0, 0, r.fb_width, target.height), components=1, dtype="f1")
        total += time.perf_counter() - t0
        tiles += len(records)
    r.release()
    return total, tiles


def main():
    ap = image_parser(64, 48)
    args = ap.parse_args()
    scene = load_scene(ROOT / "scenes" / "default.toml")
    box, options = options_from_config({**scene.section("render"), "supersample": 1, "point_stride": 1}, "conventional")
    camera = Camera.from_config(scene.section("camera"), args.width, args.height)
    gl = create_context(args.gl)
    result = render(gl, scene, camera, box, options)
    t = result.stats["timings"]
    c = result.stats["counts"]
    pipeline_rate = c["sky_triangle_tiles"] / t["occlusion_sky"]
    vis = extract_visible_surfaces(gl, scene, camera)
    bare_s, bare_tiles = bare_draw(gl, scene, result.illumination, vis.points, vis.normals)
    assert bare_tiles == c["sky_tiles"], (bare_tiles, c["sky_tiles"])
    bare_rate = bare_tiles * scene.n_polygons / bare_s
    rows = [[k, f"{t[k]:.3f}"] for k in TIMING_ROWS]
    summary = [["pipeline (conventional skylight occlusion)", f"{pipeline_rate / 1e6:.1f}"],
               ["bare instanced draw, same triangles and tiles", f"{bare_rate / 1e6:.1f}"],
               ["ratio pipeline / bare", f"{pipeline_rate / bare_rate:.2f}"]]
    md = (f"Default scene, {scene.n_polygons} polygons, {args.width}x{args.height}, {c['points']} points, "
          f"{c['sky_tiles']} skylight tiles, {gl.info()['renderer']}\n\n"
          + markdown(["throughput", "M triangle-tiles/s"], summary) + "\n\n" + markdown(["Table 1 row", "seconds"], rows))
    print(md)
    save("occlusion_throughput", md, {"timings": t, "counts": c, "pipeline_rate": pipeline_rate,
                                      "bare_rate": bare_rate, "ratio": pipeline_rate / bare_rate, "gl": gl.info()})


if __name__ == "__main__":
    main()
