"""What textures cost (issue: real models): the default scene rendered plain and with every
surface textured, side by side in one run, alternating, several repeats; and the same for
the site scene (scenes/site.toml, its own textures) against its textures removed.

"Textured default scene": every material gets one 1024 x 1024 brick texture (the site's
writer's), and texture coordinates are the world x and y over 4 m (a planar projection), so
that the visible-surface pass samples a mipmapped texture at every pixel. Target: the render
time grows by at most 5%.

    python benchmarks/textures.py [--width 320 --height 240] [--repeats 3] [--gl egl]
"""
import copy
import statistics
import sys

import numpy as np

from _common import ROOT, image_parser, markdown, save

sys.path.insert(0, str(ROOT / "tests"))
from lumiscape.scene.camera import Camera  # noqa: E402
from lumiscape.gpu import create_context  # noqa: E402
from lumiscape.scene.models import TextureImage  # noqa: E402
from lumiscape.render.options import options_from_config  # noqa: E402
from lumiscape.render.pipeline import render  # noqa: E402
from lumiscape.scene.loader import load_scene  # noqa: E402
from model_files import brick_pixels  # noqa: E402


def textured_copy(scene):
    out = copy.copy(scene)
    out.materials = [copy.copy(m) for m in scene.materials]
    out.textures = [TextureImage("brick", np.concatenate([np.tile(brick_pixels(128), (8, 8, 1)),
                                                          np.full((1024, 1024, 1), 255, np.uint8)], axis=2))]
    out.uv = scene.vertices[:, :2] / 4.0
    for m in out.materials:
        m.texture = 0
    return out


def plain_copy(scene):
    out = copy.copy(scene)
    out.materials = [copy.copy(m) for m in scene.materials]
    for m in out.materials:
        m.texture = -1
    out.textures = []
    return out


def main():
    ap = image_parser(320, 240)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    gl = create_context(args.gl)
    rows, data = [], {}
    for label, path, make in (("default scene", "default.toml", textured_copy),
                              ("site scene", "site.toml", None)):
        scene = load_scene(ROOT / "scenes" / path)
        box, options = options_from_config(scene.section("render"))
        cam = Camera.from_config(scene.section("camera"), args.width, args.height)
        pair = {"textured": make(scene) if make else scene, "plain": plain_copy(scene)}
        times = {k: [] for k in pair}
        visible = {k: [] for k in pair}
        for _ in range(args.repeats):
            for name, s in pair.items():
                res = render(gl, s, cam, box, options)
                times[name].append(res.stats["timings"]["total"])
                visible[name].append(res.stats["timings"]["visible_surfaces"])
        t, p = statistics.median(times["textured"]), statistics.median(times["plain"])
        vt, vp = statistics.median(visible["textured"]), statistics.median(visible["plain"])
        data[label] = {"textured_s": times["textured"], "plain_s": times["plain"],
                       "visible_textured_s": visible["textured"], "visible_plain_s": visible["plain"]}
        # Textures change only the visible-surface pass (the illuminance work is the same, and
        # tests/scene/test_models.py checks that its numbers are): its extra time over the plain total
        # is the cost of textures, free of the noise of the long occlusion passes.
        rows.append([label, f"{len(pair['textured'].textures)}", f"{p:.2f}", f"{t:.2f}", f"{100 * (t / p - 1):+.1f}%",
                     f"{vp:.3f}", f"{vt:.3f}", f"{100 * (vt - vp) / p:+.2f}%"])
        print(rows[-1], flush=True)
    md = markdown(["scene", "textures", "plain (s)", "textured (s)", "total change (noisy)", "visible pass plain (s)",
                   "visible pass textured (s)", "texture cost / plain total"], rows)
    print(md)
    save(f"textures_{args.width}x{args.height}", md, data)


if __name__ == "__main__":
    main()
