"""Speed-up of each effect shortcut (SPEC §8) on a scene that allows it, against the same
render with the shortcut forced off, side by side in one run. Also checks that each pair gives
identical images (the shortcuts are exact).

    python benchmarks/effects.py [--width 64 --height 48] [--gl egl]
"""
import dataclasses

import numpy as np

from _common import ROOT, image_parser, markdown, save
from lumiscape.scene.camera import Camera
from lumiscape.gpu import create_context
from lumiscape.output import display_image
from lumiscape.render.options import options_from_config
from lumiscape.render.pipeline import render
from lumiscape.scene.loader import load_scene


def timed(gl, scene, cam, render_cfg):
    box, options = options_from_config(render_cfg)
    res = render(gl, scene, cam, box, options)
    return res.stats["timings"]["total"], res


def main():
    ap = image_parser(64, 48)
    args = ap.parse_args()
    gl = create_context(args.gl)
    default = ROOT / "scenes" / "default.toml"
    cases = []
    diffuse = load_scene(default)
    diffuse.materials = [dataclasses.replace(m, specular=0.0) for m in diffuse.materials]
    cases.append(("diffuse-only town", "specular", diffuse, {"effects": {"specular": True}}, {}))
    night = load_scene(default, ["site.time=2026-01-21T18:30:00+09:00"])
    cases.append(("town at dusk (sun down)", "direct_light", night, {"effects": {"direct_light": True}}, {}))
    sunny = load_scene(default, ["site.time=2026-06-21T12:00:00+09:00"])
    cases.append(("town at midsummer noon (mostly full sun)", "sun_classification", sunny,
                  {}, {"effects": {"sun_classification": True}}))
    sparse = load_scene(default, ["generate.polygons=3000", "generate.extent=1500"])
    cases.append(("sparse town on open ground", "candidate culling (most points have none)", sparse,
                  {"method": "conventional"}, {"small_node": False}))  # the exact reductions only
    cam = Camera.from_config(load_scene(default).section("camera"), args.width, args.height)
    rows, data = [], {}
    for name, effect, scene, off, on in cases:
        t_off, r_off = timed(gl, scene, cam, off)
        t_on, r_on = timed(gl, scene, cam, on)
        same = bool(np.allclose(r_off.radiance, r_on.radiance, rtol=0, atol=1e-9 * max(r_off.radiance.max(), 1e-30)))
        differ = int((~np.isclose(r_off.radiance, r_on.radiance, rtol=0, atol=1e-9 * max(r_off.radiance.max(), 1e-30))).any(axis=2).sum())
        png = [display_image(r.radiance, r_off.white_radiance).astype(int) for r in (r_off, r_on)]
        levels = int(np.abs(png[0] - png[1]).max())
        verdict = "yes" if same else f"NO: {differ} px, PNG max {levels} levels"
        rows.append([name, effect, f"{t_off:.2f}", f"{t_on:.2f}", f"{t_off / t_on:.2f}x", verdict])
        data[name] = {"effect": effect, "forced_off_s": t_off, "auto_s": t_on, "speedup": t_off / t_on, "identical": same,
                      "pixels_differing": differ, "png_max_levels": levels}
        print(rows[-1], flush=True)
    md = (f"{args.width}x{args.height}, {gl.info()['renderer']}\n\n"
          + markdown(["scene", "shortcut", "without it (s)", "with it (s)", "speed-up", "same image"], rows))
    print(md)
    save("effects", md, data)


if __name__ == "__main__":
    main()
