"""What accuracy costs in time: the renderer against converged references (issue: accuracy).

Each setting renders the whole view (its time is the render's); its errors are read at sampled
pixels of the default scene (a random subset of the scene pixels, plus a third as many in
penumbra). The reference of a pixel is computed at the point that the pixel's centre ray hits
first in an independent ray cast (`lumiscape.reference.first_hits`), not at the point that the
GL pass found, so a wrong visible point counts as an error. Reference per point:
`lumiscape.reference` (Embree ray casting, stratified, to 0.1% standard error) over the same
corrected sky radiance and sun disc. For each setting: time of the
irradiance passes, RMS and max relative error of E_sky, E_sun (where the sun shines) and
E_total, RMS and max absolute error of the sun's visible fraction. Prints a table, writes Markdown/JSON and error-against-time on
log axes (PNG) with the Pareto front marked, and the largest (and 99th-percentile) 8-bit pixel
difference of each setting's PNG against a converged image (a setting finer than all swept ones,
whose own error against the references is printed beside it).

    python benchmarks/accuracy.py [--points 150] [--gl egl]
"""
import time

import numpy as np

from _common import RESULTS, ROOT, image_parser, markdown, save
from lumiscape.scene.camera import Camera
from lumiscape.gpu import create_context
from lumiscape.box.parallelepiped import lift_offset
from lumiscape.output import display_image
from lumiscape.render.options import QUALITY_PRESETS, options_from_config
from lumiscape.render.pipeline import moment_illumination, render
from lumiscape.render.points import light_points
from lumiscape.render.timings import Timings
from lumiscape.reference import RayCaster, facing_normals, first_hits, sky_reference, sun_reference
from lumiscape.scene.loader import load_scene
from lumiscape.render.visible import extract_visible_surfaces

SETTINGS = [
    ("adaptive, point_stride=8", {"point_stride": 8}), ("adaptive, point_stride=16", {"point_stride": 16}),
    ("adaptive, point_stride=8 loose", {"point_stride": 8, "interpolation": "loose"}),
    ("adaptive, point_stride=8, basis sky", {"point_stride": 8, "interpolation_basis": "sky"}),
    ("small_node_factor=16", {"small_node_factor": 16.0}), ("small_node_factor=32", {"small_node_factor": 32.0}),
    ("draft", QUALITY_PRESETS["draft"]),
    ("default", QUALITY_PRESETS["default"]),
    ("accurate", QUALITY_PRESETS["accurate"]),
    ("N1=7", {"N1": 7}), ("N1=15", {"N1": 15, "Nc": 5}), ("Nc=1", {"Nc": 1}), ("Nc=5", {"Nc": 5}),
    ("N2=5", {"N2": 5}), ("N2=1", {"N2": 1}),
    ("N3=5", {"N3": 5}), ("N3=15", {"N3": 15}), ("supersample=1", {"supersample": 1}),
    ("supersample=4", {"supersample": 4}), ("small_node=off", {"small_node": False}),
    ("side_rule=uniform", {"side_rule": "uniform"}), ("box_half_width=0.8", {"box_half_width": 0.8}),
    ("cplane_spacing=2m", {"cplane_spacing": 2.0}), ("conventional", {"method": "conventional"}),
]
#: The converged image the 8-bit differences are taken against: finer than every swept setting
#: (its own errors against the references are printed with the table).
CONVERGED = {"N1": 19, "Nc": 7, "N2": 13, "N3": 21, "supersample": 6}
#: interleaved rounds of the presets' timing (at 96 x 72 one render's time moves by a fifth)
ROUNDS = 5


def main():
    ap = image_parser(96, 72)
    ap.add_argument("--points", type=int, default=150)
    args = ap.parse_args()
    gl = create_context(args.gl)
    scene = load_scene(ROOT / "scenes" / "default.toml")
    cam = Camera.from_config(scene.section("camera"), args.width, args.height)
    vis = extract_visible_surfaces(gl, scene, cam)
    rng = np.random.default_rng(1)
    box0, options0 = options_from_config({})
    illum0 = moment_illumination(scene, box0)
    # random scene pixels, plus a third as many in penumbra (so the sun's error is measured); the
    # reference points are where an independent ray cast of each pixel's centre ray hits first
    t_hit, tri_hit, rays = first_hits(cam.position, cam.look_at, cam.up, cam.fov_deg, cam.width, cam.height,
                                      scene.vertices, scene.triangles)
    seen = np.nonzero(np.isfinite(t_hit.ravel()))[0]
    every = vis.points, vis.normals
    lit0 = light_points(gl, scene, illum0, *every, options_from_config({"method": "conventional"})[1], Timings())
    penumbra = np.intersect1d(vis.pixels[(lit0.sun_fraction > 0) & (lit0.sun_fraction < 1)], seen)
    pixels = np.concatenate([rng.choice(seen, size=min(args.points, len(seen)), replace=False),
                             rng.choice(penumbra, size=min(args.points // 3, len(penumbra)), replace=False)])
    d = rays.reshape(-1, 3)[pixels]
    pts = cam.position + t_hit.ravel()[pixels, None] * d
    nrm = facing_normals(scene.vertices, scene.triangles, tri_hit.ravel()[pixels], d)
    gl_points = np.full((cam.width * cam.height, 3), np.nan)
    gl_points[vis.pixels] = vis.points
    wrong_point = np.linalg.norm(gl_points[pixels] - pts, axis=1) > 1e-5 * t_hit.ravel()[pixels] + 1e-3
    print(f"{int(wrong_point.sum())} of {len(pixels)} sampled pixels: the GL point is not the ray-cast one", flush=True)
    caster = RayCaster(scene.vertices[scene.triangles])
    lift = lift_offset(scene.radius)
    t0 = time.perf_counter()
    ref_sky = np.array([sky_reference(caster, illum0.sky_radiance, p + lift * n, n, rel_tol=1e-3, seed=k).value.sum()
                        for k, (p, n) in enumerate(zip(pts, nrm))])
    s = illum0.sun.direction
    ref_sun = np.array([float(sun_reference(caster, s, illum0.sun.angular_radius, p + lift * n, rel_tol=2e-3, seed=k).value)
                        if n @ s > 0 else 0.0 for k, (p, n) in enumerate(zip(pts, nrm))])
    ref_e_sun = ref_sun * illum0.direct_normal.sum() * np.clip(nrm @ s, 0, None)
    ref_total = ref_sky + ref_e_sun
    print(f"references: {len(pts)} points, {time.perf_counter() - t0:.1f} s ({caster.backend})", flush=True)
    rows, data = [], {}
    rows_px, cols_px = np.divmod(pixels, cam.width)
    converged_png = None
    for name, cfg in [("converged", CONVERGED)] + SETTINGS:
        # time: a whole render of the view; errors: its pixels at the sampled points
        # (every pixel a calculation point unless the setting says otherwise: the grid's own error)
        box, options = options_from_config({"point_stride": 1, **cfg})
        t = time.perf_counter()
        result = render(gl, scene, cam, box, options)
        seconds = time.perf_counter() - t
        e_sky = result.E_sky[rows_px, cols_px]
        e_tot = e_sky + result.E_sun[rows_px, cols_px]
        frac = result.sun_fraction[rows_px, cols_px]
        e_sun = result.E_sun[rows_px, cols_px]
        ok = ref_sky > 1e-6 * ref_sky.max()
        lit = ref_e_sun > 1e-3 * ref_e_sun.max()  # the sun's relative error where it shines
        rel_sky = (e_sky[ok] - ref_sky[ok]) / ref_sky[ok]
        rel_sun = (e_sun[lit] - ref_e_sun[lit]) / ref_e_sun[lit]
        rel_tot = (e_tot[ok] - ref_total[ok]) / ref_total[ok]
        sun_err = frac - ref_sun
        png = display_image(result.radiance, result.white_radiance).astype(int)
        if converged_png is None:
            converged_png = png
        diff = np.abs(png - converged_png).max(axis=2)
        rms = lambda x: float(np.sqrt(np.mean(x ** 2)))  # noqa: E731
        rec = {"seconds": seconds, "rms_rel_E_sky": rms(rel_sky), "max_rel_E_sky": float(np.abs(rel_sky).max()),
               "rms_rel_E_sun": rms(rel_sun), "max_rel_E_sun": float(np.abs(rel_sun).max()),
               "rms_rel_E_total": rms(rel_tot), "max_rel_E_total": float(np.abs(rel_tot).max()),
               "rms_sun_fraction": rms(sun_err), "max_sun_fraction": float(np.abs(sun_err).max()),
               "max_8bit_diff": int(diff.max()), "p99_8bit_diff": float(np.percentile(diff, 99)), "settings": cfg}
        data[name] = rec
        pct = lambda v, d=2: f"{100 * v:.{d}f}%"  # noqa: E731
        rows.append([name, f"{seconds:.2f}", pct(rec["rms_rel_E_sky"]), pct(rec["max_rel_E_sky"], 1),
                     pct(rec["rms_rel_E_sun"]), pct(rec["max_rel_E_sun"], 1), pct(rec["rms_rel_E_total"]),
                     pct(rec["max_rel_E_total"], 1), f"{rec['rms_sun_fraction']:.4f}", f"{rec['max_sun_fraction']:.3f}",
                     str(rec["max_8bit_diff"]), f"{rec['p99_8bit_diff']:.0f}"])
        print(rows[-1], flush=True)
    # the presets' speed ratio, robust to a shared machine's noise: interleaved rounds, fastest each
    # (and the default preset with the skylight's own tolerance: what the sun's allowance buys)
    preset_configs = {**{k: QUALITY_PRESETS[k] for k in ("draft", "default", "accurate")},
                      "default, basis sky": {**QUALITY_PRESETS["default"], "interpolation_basis": "sky"}}
    preset_times = {k: [] for k in preset_configs}
    for _ in range(ROUNDS):
        for k in preset_times:
            box, options = options_from_config(preset_configs[k])
            t = time.perf_counter()
            render(gl, scene, cam, box, options)
            preset_times[k].append(time.perf_counter() - t)
    preset_best = {k: min(v) for k, v in preset_times.items()}
    # (each round's own ratio too: renders next to each other share the machine's load of the moment)
    round_ratios = np.array(preset_times["default"]) / np.array(preset_times["draft"])
    data["preset_seconds_best_of_rounds"] = preset_best
    data["preset_seconds_each_round"] = preset_times
    names = [n for n in data if n not in ("converged", "preset_seconds_best_of_rounds", "preset_seconds_each_round")]
    front = [a for a in names if not any(data[b]["seconds"] <= data[a]["seconds"] and data[b]["rms_rel_E_sky"] <= data[a]["rms_rel_E_sky"]
                                         and (data[b]["seconds"], data[b]["rms_rel_E_sky"]) != (data[a]["seconds"], data[a]["rms_rel_E_sky"])
                                         for b in names)]
    for r in rows:
        r.append("yes" if r[0] in front else "")
    conv = rows.pop(0)
    md = (f"Default scene, {len(pts)} sampled pixels ({args.width}x{args.height} view; {int(wrong_point.sum())} of them "
          f"with a GL point that is not the ray cast's), references to 0.1% ({caster.backend}) at the ray-cast points\n\n"
          + markdown(["setting", "time (s)", "RMS rel E_sky", "max rel E_sky", "RMS rel E_sun", "max rel E_sun",
                      "RMS rel E_total", "max rel E_total", "RMS sun fraction", "max sun fraction", "max 8-bit diff",
                      "99th pct 8-bit diff", "Pareto"], rows)
          + f"\n\n8-bit differences against the converged image ({CONVERGED}: {conv[1]} s, RMS rel E_sky {conv[2]}, "
            f"RMS sun fraction {conv[8]} against the references)."
          + f"\n\nPresets, fastest of {ROUNDS} interleaved renders each: "
          + ", ".join(f"{k} {v:.2f} s" for k, v in preset_best.items())
          + f"; draft is {preset_best['default'] / preset_best['draft']:.1f}x faster than default (target 4x; "
            f"{preset_best['default, basis sky'] / preset_best['draft']:.1f}x than default with the skylight's own tolerance); "
            f"round by round {', '.join(f'{r:.1f}' for r in round_ratios)}x (median {np.median(round_ratios):.1f}x).")
    print(md)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for n in names:
            d = data[n]
            ax.loglog(d["seconds"], max(d["rms_rel_E_sky"], 1e-5), "o" if n in front else ".", color="C1" if n in front else "C0")
            ax.annotate(n, (d["seconds"], max(d["rms_rel_E_sky"], 1e-5)), fontsize=7)
        fr = sorted(front, key=lambda n: data[n]["seconds"])
        ax.loglog([data[n]["seconds"] for n in fr], [max(data[n]["rms_rel_E_sky"], 1e-5) for n in fr], "-", color="C1")
        ax.set_xlabel("render time of the view (s)")
        ax.set_ylabel("RMS relative error of E_sky")
        ax.grid(True, which="both", alpha=0.3)
        RESULTS.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(RESULTS / "accuracy.png", dpi=120)
    except ImportError:
        pass
    save("accuracy", md, data)


if __name__ == "__main__":
    main()
