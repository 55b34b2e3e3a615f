"""lumiscape against a general-purpose path tracer and a plain ray caster at equal error
(issue: cost that follows detail, item 2).

The default scene's view, at each image size, with every material white and Lambertian
(reflectance 1, no specular term), under the same corrected sky and the same sun disc:

- lumiscape: `draft`, `default` and `accurate`, each one whole render (`render.pipeline.render`,
  sky table and culling index included);
- Mitsuba 3 (PyPI `mitsuba`), the `direct` integrator (one emitter and one BSDF sample a
  sample, MIS), the sky as an `envmap` (an equirectangular bitmap of lumiscape's corrected sky
  radiance, `--envmap-height` rows) and the sun as a one-sided `area` emitter on a `disk` of the
  sun's angular radius, 1e8 m away (parallax under 3e-6 rad, 0.06% of the disc's radius).
  Variant `llvm_ad_rgb` (needs LLVM's shared library, `libllvm19` from apt), else `scalar_rgb`,
  said in the output. Emitters are chosen in proportion to their share of the open horizontal
  irradiance (`sampling_weight`; Mitsuba's uniform choice measured 3 times the noise). Rays
  go through the pixel centres, as lumiscape computes them (`Integrator.sample` on those rays,
  spp doubling, times cumulative). Mitsuba's usual `perspective` sensor with a box filter is
  left out: its pixels average their footprint, which differs from the centre's value wherever
  a shadow edge crosses a pixel (35% RMS against these references at 160 x 120 at any spp).
  Times exclude Mitsuba's scene load (the envmap's bitmap made in numpy, its BVH and envmap
  warp; printed apart) and its kernels' first compilation (a warm-up launch). Each sample traces
  the pixel's primary ray again, as a path tracer does (a third of its rays);
- Embree (embreex, the references' ray caster): per pixel, stratified cosine-weighted sky
  samples and stratified samples over the sun disc from the pixel's first hit, vectorised over
  pixels; its time includes the primary rays. embreex casts one ray at a time on one thread,
  so this column uses one core where Mitsuba and lumiscape use two.

Every result is the broadband irradiance E_sky + E_sun at a pixel (a white Lambertian surface's
radiance times pi for the path tracer). The reference (`lumiscape.reference`, Embree,
stratified to 0.1% standard error for the sky and 0.1% of the disc for the sun) is computed at
the point where an independent float64 ray cast of the pixel's centre ray hits first, lifted
along the normal by lumiscape's offset (2e-6 of the scene radius: 0.57 mm on the default
scene), with the sun ray cast there; so Mitsuba's own offset (its rays start 4-14 mm off the
surface here) is scored as an error, and its penumbrae are also scored against references
taken at that offset, to show what the offset accounts for. The references' own noise (about
0.1% RMS) is part of every figure. It is taken at
`--points` random pixels that lumiscape sees correctly (its visible point is the ray cast's)
and that lie off edges (the eight neighbours hit the same object, with normals within 10
degrees and no step: each lies within 0.1 of its distance off the pixel's plane), among
those whose reference is at least 1% of the unoccluded horizontal global irradiance.

Prints, for each size and renderer, time against RMS and 99th-percentile relative error, and
the time each peer needs to reach lumiscape default's RMS and 99th percentile (log-log
interpolation along its curve) as a multiple of lumiscape default's time. Writes
results/peers.{md,json,png}; references are cached in results/peers_reference_WxH.npz
(`--reuse`).

    python benchmarks/peers.py [--sizes 160x120,320x240] [--points 1500] [--budget 240] [--reuse]
"""
import argparse
import time
from dataclasses import replace

import numpy as np

from _common import RESULTS, ROOT, markdown, save
from lumiscape.box.parallelepiped import lift_offset
from lumiscape.gpu import create_context
from lumiscape.render.options import QUALITY_PRESETS, options_from_config
from lumiscape.render.pipeline import moment_illumination, render
from lumiscape.render.visible import extract_visible_surfaces
from lumiscape.reference import RayCaster, facing_normals, first_hits, pinhole_rays, sky_reference, sun_reference
from lumiscape.scene.camera import Camera
from lumiscape.scene.loader import load_scene

DARK_SHARE = 0.01     # pixels darker than this share of the open horizontal global are not scored
SUN_DISTANCE = 1e8    # m, the Mitsuba sun disc's distance from the scene frame's origin
MITSUBA_RAY_EPSILON = 8.940697e-05  # Mitsuba 3's RayEpsilon (float32): its rays start (1 + max|p|) x this off a surface
PRESETS = ("draft", "default", "accurate")
EDGE_NORMAL_COS = np.cos(np.radians(10.0))  # off edges: neighbours' normals within 10 degrees
EDGE_STEP = 0.1                              # and no step out of the pixel's plane beyond 6 degrees


def white_scene(path):
    """The scene with every material white Lambertian (reflectance 1, no specular, no texture)."""
    scene = load_scene(path)
    scene.materials = [replace(m, diffuse=np.ones(3), specular=0.0, texture=-1) for m in scene.materials]
    if scene.vertex_colour is not None:
        scene.vertex_colour = np.ones_like(scene.vertex_colour)
    return scene


# ----------------------------------------------------------------------------------------------
# the pixels scored and their references

def eligible_pixels(scene, cam, gl):
    """Flat pixel indices that lumiscape sees correctly and that lie off edges, with the ray
    cast's first-hit points (n, 3) world m, normals (n, 3) toward the camera and rays."""
    t_hit, tri, rays = first_hits(cam.position, cam.look_at, cam.up, cam.fov_deg, cam.width, cam.height,
                                  scene.vertices, scene.triangles)
    h, w = t_hit.shape
    seen = np.isfinite(t_hit)
    d = rays.reshape(-1, 3)
    points = cam.position + np.where(seen.ravel(), t_hit.ravel(), 0.0)[:, None] * d
    safe = np.where(tri.ravel() >= 0, tri.ravel(), 0)
    nrm = facing_normals(scene.vertices, scene.triangles, safe, d)
    obj = np.where(seen.ravel(), scene.triangle_object[safe], -1).reshape(h, w)
    P, N = points.reshape(h, w, 3), nrm.reshape(h, w, 3)
    off_edge = seen.copy()
    off_edge[0, :] = off_edge[-1, :] = off_edge[:, 0] = off_edge[:, -1] = False
    core = (slice(1, -1), slice(1, -1))
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            nb = (slice(1 + dy, h - 1 + dy), slice(1 + dx, w - 1 + dx))
            # the same object, a normal within EDGE_NORMAL_COS and no step: the neighbour's point
            # within EDGE_STEP of the distance between the two points off the pixel's plane
            # (a faceted terrain's facet joints are not edges)
            step = P[nb] - P[core]
            same = (obj[nb] == obj[core]) & (np.einsum("ijk,ijk->ij", N[nb], N[core]) > EDGE_NORMAL_COS)
            same &= np.abs(np.einsum("ijk,ijk->ij", step, N[core])) <= EDGE_STEP * np.linalg.norm(step, axis=-1)
            off_edge[core] &= same
    vis = extract_visible_surfaces(gl, scene, cam)
    gl_points = np.full((h * w, 3), np.nan)
    gl_points[vis.pixels] = vis.points  # world m
    right = np.linalg.norm(gl_points - points, axis=1) <= 1e-5 * np.where(seen.ravel(), t_hit.ravel(), 0) + 1e-3
    ok = np.nonzero(off_edge.ravel() & right)[0]
    return ok, points, nrm, rays, int(seen.sum()), int((off_edge.ravel() & ~right).sum())


def references(scene, illum, points, normals, seeds, offsets=None):
    """(E_total (n,) broadband W/m^2, the sun disc's visible share (n,)): sky to 0.1%, the
    sun's share to 0.001, at the points lifted along their normals by `offsets` (n,) m
    (default: lumiscape's `lift_offset`, 2e-6 of the scene radius); seeds (n,) one a point."""
    caster = RayCaster(scene.vertices[scene.triangles])
    lift = np.full(len(points), lift_offset(scene.radius)) if offsets is None else np.asarray(offsets, float)
    s = illum.sun.direction
    out, shares = np.zeros(len(points)), np.zeros(len(points))
    for k, (p, n) in enumerate(zip(points, normals)):
        q = p + lift[k] * n
        seed = int(seeds[k])
        sky = sky_reference(caster, illum.sky_radiance, q, n, rel_tol=1e-3, seed=seed).value.sum()
        sun = 0.0
        if n @ s > 0 and illum.sun_up:
            share = float(sun_reference(caster, s, illum.sun.angular_radius, q, rel_tol=1e-3, seed=seed).value)
            sun = share * illum.direct_normal.sum() * float(n @ s)
            shares[k] = share
        out[k] = sky + sun
    return out, shares


#: a pixel is in penumbra where the reference's visible share of the disc is strictly between these
PENUMBRA = (1e-3, 1 - 1e-3)
_penumbra = None  # (n,) bool of the scored pixels, set per size


def scores(values, ref):
    """RMS, 99th percentile and mean of the relative error; RMS apart in penumbra and elsewhere."""
    rel = (values - ref) / ref
    rms = lambda x: float(np.sqrt(np.mean(x ** 2))) if len(x) else float("nan")  # noqa: E731
    out = {"rms": rms(rel), "p99": float(np.percentile(np.abs(rel), 99)), "bias": float(rel.mean())}
    if _penumbra is not None:
        out["rms_penumbra"], out["rms_elsewhere"] = rms(rel[_penumbra]), rms(rel[~_penumbra])
    return out


# ----------------------------------------------------------------------------------------------
# Mitsuba 3

def mitsuba_module():
    import mitsuba as mi

    try:
        mi.set_variant("llvm_ad_rgb")
    except Exception as err:  # no LLVM shared library: the scalar variant, said in the output
        print(f"mitsuba: llvm_ad_rgb unavailable ({str(err).splitlines()[0]}); using scalar_rgb")
        mi.set_variant("scalar_rgb")
    return mi


def sky_envmap(illum, height):
    """(height, 2 height, 3) float32 sky radiance on Mitsuba's envmap grid (row i at
    theta = pi i / (height - 1) from its local +y, column j at phi = 2 pi (j + 0.5) / width),
    with local +y mapped to world +z by `ENVMAP_TO_WORLD`."""
    width = 2 * height
    theta = np.pi * np.arange(height) / (height - 1)
    phi = 2 * np.pi * (np.arange(width) + 0.5) / width
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    local = np.stack(np.broadcast_arrays(np.sin(phi)[None] * st, ct, -np.cos(phi)[None] * st), axis=-1)
    world = local @ ENVMAP_TO_WORLD[:3, :3].T
    rad = illum.sky_radiance(world.reshape(-1, 3)).reshape(height, width, 3)
    return np.ascontiguousarray(rad, dtype=np.float32)


#: Mitsuba's envmap frame (y up) to the world's (z up): local x -> world x, y -> z, z -> -y.
ENVMAP_TO_WORLD = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float)


def mitsuba_scene(mi, scene, illum, cam, envmap_height, workdir):
    """A Mitsuba scene of the white scene (scene frame), the sky envmap and the sun disc."""
    import trimesh

    origin = scene.origin
    ply = workdir / "peers_scene.ply"
    trimesh.Trimesh(scene.vertices - origin, scene.triangles, process=False).export(ply)
    s = np.asarray(illum.sun.direction, float)
    r = illum.sun.angular_radius
    solid = 2 * np.pi * (1 - np.cos(r))
    sun_radiance = (np.asarray(illum.direct_normal, float) / solid).tolist()
    # the unit disk (z = 0, normal +z) scaled to the sun's radius, its normal toward the scene
    # (built by hand: a look-at at 1e8 m loses its target to float32 rounding)
    a = np.cross(s, [0, 0, 1.0] if abs(s[2]) < 0.9 else [1.0, 0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(-s, a)
    radius = SUN_DISTANCE * np.tan(r)
    matrix = np.eye(4)
    matrix[:3, 0], matrix[:3, 1], matrix[:3, 2], matrix[:3, 3] = radius * a, radius * b, -s, s * SUN_DISTANCE
    T = mi.ScalarTransform4f
    disk = T(matrix.tolist())
    # emitters chosen in proportion to their share of the open horizontal irradiance (Mitsuba
    # picks them uniformly by default, which leaves a sample's sun or no sun a 50:50 draw)
    horizontal = illum.horizontal_global()
    sky_share = float(illum.box.horizontal_sky_irradiance().sum()) / horizontal if illum.sun_up else 1.0
    pos = (cam.position - origin).tolist()
    look = (cam.look_at - origin).tolist()
    scene_dict = {
        "type": "scene",
        "town": {"type": "ply", "filename": str(ply), "face_normals": True,
                 "bsdf": {"type": "twosided", "material": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}}},
        "sky": {"type": "envmap", "bitmap": mi.Bitmap(sky_envmap(illum, envmap_height)),
                "to_world": T(ENVMAP_TO_WORLD.tolist()), "sampling_weight": sky_share},
        "sensor": {"type": "perspective", "fov": cam.fov_deg, "fov_axis": "y",
                   "to_world": T().look_at(origin=pos, target=look, up=cam.up.tolist()),
                   "film": {"type": "hdrfilm", "width": cam.width, "height": cam.height, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 1}},
    }
    if illum.sun_up:
        scene_dict["sun"] = {"type": "disk", "to_world": disk,
                             "emitter": {"type": "area", "radiance": {"type": "rgb", "value": sun_radiance},
                                         "sampling_weight": 1.0 - sky_share}}
    return mi.load_dict(scene_dict)


def mitsuba_centres(mi, mscene, integrator, origin, directions, spp, seed, chunk=1 << 22):
    """E (n,) broadband W/m^2 from `spp` samples of each pixel-centre ray (scene frame): one
    wavefront of k samples a pixel per launch, built and summed on the device, so that a
    launch costs what `mi.render`'s does."""
    import drjit as dr

    n = len(directions)
    dirs = mi.Vector3f(*(np.ascontiguousarray(directions[:, i], dtype=np.float32) for i in range(3)))
    eye = mi.Point3f(*(float(v) for v in origin))
    total = dr.zeros(mi.Float, n)
    per = max(1, min(spp, chunk // max(n, 1)))
    done = 0
    while done < spp:
        k = min(per, spp - done)
        pixel = dr.arange(mi.UInt32, n * k) % dr.opaque(mi.UInt32, n)
        ray = mi.RayDifferential3f(eye, dr.gather(mi.Vector3f, dirs, pixel))
        sampler = mi.load_dict({"type": "independent", "sample_count": 1})
        sampler.seed((seed * 7919 + done) % (1 << 31), n * k)
        L, _, _ = integrator.sample(mscene, sampler, ray)
        dr.scatter_reduce(dr.ReduceOp.Add, total, L[0] + L[1] + L[2], pixel)
        dr.eval(total)
        done += k
    return np.pi * np.array(total, dtype=float) / spp


def mitsuba_curve(mi, mscene, cam, origin, pick, ref, budget, seed=1):
    """Pixel-centre rays: cumulative (seconds, scores) at spp 1, 2, 4, ... within `budget` s."""
    integrator = mi.load_dict({"type": "direct"})
    dirs = pinhole_rays(cam.position, cam.look_at, cam.up, cam.fov_deg, cam.width, cam.height).reshape(-1, 3)
    eye = cam.position - origin
    mitsuba_centres(mi, mscene, integrator, eye, dirs[:64], 1, seed=999)  # compile the kernels
    total = np.zeros(len(dirs))
    spp, seconds, rows = 0, 0.0, []
    step = 1
    while True:
        t = time.perf_counter()
        e = mitsuba_centres(mi, mscene, integrator, eye, dirs, step, seed=seed + spp)
        seconds += time.perf_counter() - t
        total += e * step
        spp += step
        rows.append({"spp": spp, "seconds": seconds, **scores(total[pick] / spp, ref)})
        print(f"  mitsuba pixel centres spp {spp}: {seconds:.2f} s, RMS {100 * rows[-1]['rms']:.3f}%, "
              f"p99 {100 * rows[-1]['p99']:.3f}%", flush=True)
        if seconds * 2 > budget:
            return rows, total / spp
        step = spp


# ----------------------------------------------------------------------------------------------
# Embree: per-pixel stratified Monte Carlo over the same sky and sun

def embree_render(scene, illum, cam, side, seed):
    """E (pixels,) broadband W/m^2: side^2 stratified cosine-weighted sky samples and side^2
    stratified samples of the sun disc at every pixel's first hit (Embree, float32)."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    origin = scene.origin
    tris = (scene.vertices - origin)[scene.triangles].astype(np.float32)
    es = rtcs.EmbreeScene()
    TriangleMesh(es, tris)
    dirs = pinhole_rays(cam.position, cam.look_at, cam.up, cam.fov_deg, cam.width, cam.height).reshape(-1, 3)
    eye = np.broadcast_to((cam.position - origin).astype(np.float32), dirs.shape)
    hit = es.run(np.ascontiguousarray(eye), dirs.astype(np.float32), output=1)
    prim, tfar = hit["primID"], hit["tfar"]
    seen = np.nonzero(prim >= 0)[0]
    E = np.zeros(len(dirs))
    a = tris[prim[seen]]
    n = np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]).astype(float)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    n = np.where((np.einsum("ij,ij->i", n, dirs[seen]) > 0)[:, None], -n, n)
    p = (cam.position - origin) + tfar[seen, None].astype(float) * dirs[seen] + lift_offset(scene.radius) * n
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    rng = np.random.default_rng(seed)
    k = side * side
    i, j = np.divmod(np.arange(k), side)
    s = np.asarray(illum.sun.direction, float)
    sa, sb = np.cross(s, [0, 0, 1.0] if abs(s[2]) < 0.9 else [1.0, 0, 0]), None
    sa /= np.linalg.norm(sa)
    sb = np.cross(s, sa)
    tan_r = np.tan(illum.sun.angular_radius)
    cos_s = n @ s
    sunlit = illum.sun_up & (cos_s > 0)
    for start in range(0, len(seen), max(1, (1 << 21) // k)):
        sl = slice(start, min(len(seen), start + max(1, (1 << 21) // k)))
        m = sl.stop - sl.start
        u1 = (i[None] + rng.random((m, k))) / side
        u2 = (j[None] + rng.random((m, k))) / side
        r, phi = np.sqrt(u1), 2 * np.pi * u2
        d = ((r * np.cos(phi))[..., None] * t1[sl, None] + (r * np.sin(phi))[..., None] * t2[sl, None]
             + np.sqrt(1 - u1)[..., None] * n[sl, None]).reshape(-1, 3)
        L = illum.sky_radiance(d).sum(axis=1)
        L[d[:, 2] <= 0] = 0.0
        o = np.repeat(p[sl], k, axis=0).astype(np.float32)
        vis = es.run(o, d.astype(np.float32), query="OCCLUDED") == -1
        E[seen[sl]] = np.pi * (L * vis).reshape(m, k).mean(axis=1)
        lit = np.nonzero(sunlit[sl])[0]
        if len(lit):
            rho = tan_r * np.sqrt((i[None] + rng.random((len(lit), k))) / side)
            ang = 2 * np.pi * (j[None] + rng.random((len(lit), k))) / side
            ds = s + (rho * np.cos(ang))[..., None] * sa + (rho * np.sin(ang))[..., None] * sb
            ds = (ds / np.linalg.norm(ds, axis=-1, keepdims=True)).reshape(-1, 3)
            o = np.repeat(p[sl][lit], k, axis=0).astype(np.float32)
            share = (es.run(o, ds.astype(np.float32), query="OCCLUDED") == -1).reshape(len(lit), k).mean(axis=1)
            E[seen[sl][lit]] += share * illum.direct_normal.sum() * cos_s[sl][lit]
    return E


def embree_curve(scene, illum, cam, pick, ref, budget, seed=3):
    rows = []
    for side in (2, 4, 8, 16, 32, 64):
        t = time.perf_counter()
        e = embree_render(scene, illum, cam, side, seed + side)
        seconds = time.perf_counter() - t
        rows.append({"spp": side * side, "seconds": seconds, **scores(e[pick], ref)})
        print(f"  embree {side * side} + {side * side} rays: {seconds:.2f} s, RMS {100 * rows[-1]['rms']:.3f}%, "
              f"p99 {100 * rows[-1]['p99']:.3f}%", flush=True)
        if seconds * 4 > budget:
            return rows
    return rows


# ----------------------------------------------------------------------------------------------

def time_to(rows, key, target):
    """Seconds along a (seconds, error) curve to reach `target` (log-log interpolation between
    the samples around it); None when the curve never gets there."""
    prev = None
    for r in rows:
        if r[key] <= target:
            if prev is None or prev[key] <= r[key]:
                return r["seconds"]
            f = np.log(prev[key] / target) / np.log(prev[key] / r[key])
            return float(np.exp(np.log(prev["seconds"]) + f * np.log(r["seconds"] / prev["seconds"])))
        prev = r
    return None


def main():
    global _penumbra
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="160x120,320x240")
    ap.add_argument("--points", type=int, default=1500, help="scored pixels per size")
    ap.add_argument("--budget", type=float, default=240.0, help="seconds a peer's curve may take at most")
    ap.add_argument("--envmap-height", type=int, default=2048)
    ap.add_argument("--reuse", action="store_true", help="reuse cached references")
    ap.add_argument("--gl", default=None)
    args = ap.parse_args()
    gl = create_context(args.gl)
    mi = mitsuba_module()
    path = ROOT / "scenes" / "default.toml"
    data, md_rows = {"variant": mi.variant(), "arguments": vars(args), "sizes": {}}, []
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        scene = white_scene(path)
        cam = Camera.from_config(scene.section("camera"), w, h)
        box0, _ = options_from_config({})
        illum = moment_illumination(scene, box0)
        ok, points, normals, rays, n_seen, wrong = eligible_pixels(scene, cam, gl)
        cache = RESULTS / f"peers_reference_{w}x{h}.npz"
        if args.reuse and cache.exists() and "sun_share" in np.load(cache):
            z = np.load(cache)
            pick, ref, share = z["pixels"], z["E_total"], z["sun_share"]
            print(f"{size}: {len(pick)} cached references ({cache.name})")
        else:
            rng = np.random.default_rng(11)
            pool = rng.permutation(ok)
            horizontal = illum.horizontal_global()
            pick, ref, share = [], [], []
            t = time.perf_counter()
            for chunk in np.array_split(pool, max(1, len(pool) // 100)):  # until enough bright ones
                e, sh = references(scene, illum, points[chunk], normals[chunk], seeds=chunk)
                bright = e >= DARK_SHARE * horizontal
                pick.extend(chunk[bright])
                ref.extend(e[bright])
                share.extend(sh[bright])
                if len(pick) >= args.points:
                    break
            pick, ref, share = (np.array(v[:args.points]) for v in (pick, ref, share))
            print(f"{size}: references at {len(pick)} pixels in {time.perf_counter() - t:.0f} s", flush=True)
            RESULTS.mkdir(parents=True, exist_ok=True)
            np.savez(cache, pixels=pick, E_total=ref, sun_share=share)
        _penumbra = (share > PENUMBRA[0]) & (share < PENUMBRA[1])
        print(f"{size}: {n_seen} scene pixels, {len(ok)} correctly seen and off edges "
              f"({wrong} off edges seen wrongly by the GL pass); scored: {len(pick)}", flush=True)
        entry = {"scene_pixels": n_seen, "eligible": int(len(ok)), "scored": int(len(pick)),
                 "penumbra": int(_penumbra.sum())}
        # lumiscape: a warm-up render, then each preset once (its time is the whole render)
        render(gl, scene, cam, *options_from_config(QUALITY_PRESETS["draft"]))
        entry["lumiscape"] = {}
        for preset in PRESETS:
            box, options = options_from_config(QUALITY_PRESETS[preset])
            t = time.perf_counter()
            res = render(gl, scene, cam, box, options)
            seconds = time.perf_counter() - t
            e = (res.E_sky + res.E_sun).ravel()[pick]
            entry["lumiscape"][preset] = {"seconds": seconds, **scores(e, ref)}
            print(f"  lumiscape {preset}: {seconds:.2f} s, RMS {100 * entry['lumiscape'][preset]['rms']:.3f}%, "
                  f"p99 {100 * entry['lumiscape'][preset]['p99']:.3f}%", flush=True)
        t = time.perf_counter()
        mscene = mitsuba_scene(mi, scene, illum, cam, args.envmap_height, RESULTS)
        entry["mitsuba_load_s"] = time.perf_counter() - t
        print(f"  mitsuba scene load {entry['mitsuba_load_s']:.1f} s ({mi.variant()})", flush=True)
        entry["mitsuba_centres"], last = mitsuba_curve(mi, mscene, cam, scene.origin, pick, ref, args.budget)
        # Mitsuba's penumbrae against references taken where its shadow rays start: its offset
        # along the normal, (1 + the largest coordinate's magnitude, scene frame) x RayEpsilon
        pen = np.nonzero(_penumbra)[0]
        if len(pen):
            local = points[pick[pen]] - scene.origin
            offset = (1.0 + np.abs(local).max(axis=1)) * MITSUBA_RAY_EPSILON
            at_offset, _ = references(scene, illum, points[pick[pen]], normals[pick[pen]], seeds=pick[pen], offsets=offset)
            rel = lambda r: float(np.sqrt(np.mean(((last[pick[pen]] - r) / r) ** 2)))  # noqa: E731
            entry["mitsuba_penumbra"] = {"pixels": int(len(pen)), "offset_m": [float(offset.min()), float(offset.max())],
                                         "rms_against_lifted": rel(ref[pen]), "rms_against_its_offset": rel(at_offset)}
            print(f"  mitsuba's {len(pen)} penumbra pixels, RMS against references at lumiscape's lift "
                  f"{100 * rel(ref[pen]):.2f}%, at Mitsuba's own offset ({1000 * offset.min():.1f}-{1000 * offset.max():.1f} mm) "
                  f"{100 * rel(at_offset):.2f}%", flush=True)
        entry["embree"] = embree_curve(scene, illum, cam, pick, ref, args.budget)
        base = entry["lumiscape"]["default"]
        entry["ratios"] = {}
        for peer in ("mitsuba_centres", "embree"):
            for key in ("rms", "p99"):
                t_peer = time_to(entry[peer], key, base[key])
                entry["ratios"][f"{peer}_{key}"] = None if t_peer is None else t_peer / base["seconds"]
        data["sizes"][size] = entry
        fmt = lambda r: "never (to %.0f s)" % entry[r[0]][-1]["seconds"] if r[1] is None else f"{r[1]:.2f}x"  # noqa: E731
        for peer in ("mitsuba_centres", "embree"):
            md_rows.append([size, peer.replace("_", " "), fmt((peer, entry["ratios"][f"{peer}_rms"])),
                            fmt((peer, entry["ratios"][f"{peer}_p99"]))])
        print(f"  time to lumiscape default's error, as a multiple of its {base['seconds']:.1f} s: "
              + ", ".join(f"{k} {'never' if v is None else f'{v:.2f}x'}" for k, v in entry["ratios"].items()), flush=True)
    curves = []
    for size, entry in data["sizes"].items():
        for name, rec in entry["lumiscape"].items():
            curves.append([size, f"lumiscape {name}", ""] + _cells(rec))
        for peer in ("mitsuba_centres", "embree"):
            for r in entry[peer]:
                curves.append([size, peer.replace("_", " "), str(r["spp"])] + _cells(r))
    table = (f"Mitsuba variant {data['variant']}; white Lambertian default scene; errors of E_sky + E_sun on "
             "correctly seen pixels off edges against ray-cast references\n\n"
             + markdown(["image", "renderer", "spp", "seconds", "RMS", "p99", "RMS in penumbra", "RMS elsewhere"], curves)
             + "\n\nTime each peer needs to reach lumiscape default's error, as a multiple of lumiscape default's time:\n\n"
             + markdown(["image", "peer", "at default's RMS", "at default's p99"], md_rows)
             + "".join(f"\n\n{size}: Mitsuba's RMS on its {e['mitsuba_penumbra']['pixels']} penumbra pixels, against "
                       f"references at lumiscape's lift {100 * e['mitsuba_penumbra']['rms_against_lifted']:.2f}%, at its own "
                       f"offset {100 * e['mitsuba_penumbra']['rms_against_its_offset']:.2f}%"
                       for size, e in data["sizes"].items() if "mitsuba_penumbra" in e))
    print(table)
    save("peers", table, data)
    plot(data)


def _cells(rec):
    return [f"{rec['seconds']:.2f}"] + ["-" if np.isnan(rec[k]) else f"{100 * rec[k]:.3f}%"
                                        for k in ("rms", "p99", "rms_penumbra", "rms_elsewhere")]


def plot(data):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = list(data["sizes"])
    fig, axes = plt.subplots(len(sizes), 2, figsize=(11, 4.2 * len(sizes)), squeeze=False)
    for row, size in enumerate(sizes):
        entry = data["sizes"][size]
        for col, key in enumerate(("rms", "p99")):
            ax = axes[row, col]
            for peer, style in (("mitsuba_centres", "o-"), ("embree", "^-")):
                rows = entry[peer]
                ax.plot([r["seconds"] for r in rows], [100 * r[key] for r in rows], style, label=peer.replace("_", " "))
            for name, rec in entry["lumiscape"].items():
                ax.plot(rec["seconds"], 100 * rec[key], "*", markersize=14, label=f"lumiscape {name}")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("seconds (2 CPU cores)")
            ax.set_ylabel(f"{'RMS' if key == 'rms' else '99th percentile'} relative error of E (%)")
            ax.set_title(f"{size}, {entry['scored']} pixels off edges")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "peers.png", dpi=110)
    print(f"[wrote {RESULTS / 'peers.png'}]")


if __name__ == "__main__":
    main()
