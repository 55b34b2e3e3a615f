"""Every pixel shows the surface a ray would hit (issue: visible surfaces).

The GL G-buffer is compared, pixel by pixel, with an independent float64 ray cast of the
pixel-centre rays (`helpers.first_hits`, which shares no code with the GL pass and builds its
own rays from the camera's definition). A pixel fails when its point lies farther than the
first hit by more than 1e-5 of the distance plus 1 mm, nearer by as much (a surface that the
ray does not meet), or when one of the two finds geometry and the other none. The one
exemption: the ray passes within the rasteriser's snapping distance (GL_SUBPIXEL_BITS,
2^-8 px on llvmpipe) of an edge of the triangle that the other side found, where whether a
pixel centre is covered is decided by the rounding of the vertex positions, not by depth.
With the old near plane (1e-6 of the far distance, 24-bit depth) the default scene at
160 x 120 fails on about 1,970 pixels.
"""
from pathlib import Path

import numpy as np
import pytest

from helpers import edge_distance_px, first_hits
from lumiscape.scene.camera import Camera
from lumiscape.scene.loader import build_scene, load_scene
from lumiscape.render.visible import extract_visible_surfaces

pytestmark = pytest.mark.gl
ROOT = Path(__file__).resolve().parents[2]
SITE = {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"}
UNIFORM = {"model": "uniform", "zenith_radiance": 1.0, "direct_normal_Wm2": 800.0}


def quad(corners):
    return {"vertices": np.asarray(corners, float).tolist(), "triangles": [[0, 1, 2], [0, 2, 3]]}


def box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])])
    f = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3],
         [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]]
    return {"vertices": v.tolist(), "triangles": f}


def heightfield(extent, cells, height, offset=(0.0, 0.0, 0.0)):
    """A terrain mesh over [-extent, extent]^2 with heights `height(x, y)` (>= 0)."""
    s = np.linspace(-extent, extent, cells + 1)
    x, y = np.meshgrid(s, s, indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), height(x, y).ravel()], 1) + np.asarray(offset)
    i = np.arange(cells)[:, None] * (cells + 1) + np.arange(cells)[None, :]
    a, b, c, d = i.ravel(), i.ravel() + cells + 1, i.ravel() + cells + 2, i.ravel() + 1
    return {"vertices": v.tolist(), "triangles": np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).tolist()}


def bumps(x, y):
    # Mostly flat at z = 0 (so that the plane underneath is exactly its gap below), with hills.
    return np.maximum(0.0, 6.0 * np.sin(x / 37.0) * np.cos(y / 23.0) - 2.0)


def _plane(z, half, centre=(0.0, 0.0)):
    cx, cy = centre
    return quad([[cx - half, cy - half, z], [cx + half, cy - half, z], [cx + half, cy + half, z], [cx - half, cy + half, z]])


def _ground_under_terrain(gap):
    # The plane comes first: on a depth tie the triangle drawn first wins, so a coarse depth
    # buffer would show the plane.
    return ([_plane(-gap, 2000.0), heightfield(200.0, 40, bumps)],
            {"position": [-300.0, -40.0, 25.0], "look_at": [0.0, 0.0, 0.0]})


def _slabs():
    # Floor slabs 2 cm apart, each a little larger than the one above, seen at grazing angles;
    # the lowest first, so that a depth tie would show a lower one.
    objs = [quad([[-10 - k, -10 - k, 0.02 * (9 - k)], [10 + k, -10 - k, 0.02 * (9 - k)],
                  [10 + k, 10 + k, 0.02 * (9 - k)], [-10 - k, 10 + k, 0.02 * (9 - k)]]) for k in range(9, -1, -1)]
    return objs, {"position": [-30.0, -7.0, 1.5], "look_at": [0.0, 0.0, 0.1], "fov_deg": 10.0}


def _far_from_origin():
    o = np.array([1e6, 1e6, 0.0])
    objs = [_plane(0.0, 300.0, centre=o[:2]), box(o + [-10, -5, 0], o + [0, 5, 12]), box(o + [5, -20, 0], o + [9, -2, 30]),
            box(o + [-30, 10, 0], o + [-12, 13, 6]), heightfield(60.0, 12, bumps, offset=o + [0, 80, 0.0])]
    return objs, {"position": (o + [-70.0, -60.0, 20.0]).tolist(), "look_at": (o + [0.0, 0.0, 4.0]).tolist()}


def _wall_and_horizon():
    objs = [box([0.3, -50.0, 0.0], [0.5, 50.0, 3.0]), _plane(0.0, 20000.0),
            box([200.0, 300.0, 0.0], [220.0, 320.0, 15.0]), box([-900.0, 8000.0, 0.0], [-700.0, 8100.0, 40.0])]
    return objs, {"position": [0.0, 0.0, 1.6], "look_at": [0.2, 1.0, 1.55], "fov_deg": 80.0}


def _railings():
    objs = [box([-8.0, 1.0, 0.0], [8.0, 1.3, 4.0]), _plane(0.0, 200.0)]
    objs += [box([x, -0.01, 0.0], [x + 0.02, 0.01, 1.1]) for x in np.arange(-6.0, 6.0, 0.12)]
    objs += [box([-6.0, -0.015, h], [6.0, 0.015, h + 0.03]) for h in (0.5, 1.1)]
    return objs, {"position": [2.0, -10.0, 1.7], "look_at": [0.0, 0.5, 0.9]}


HARD_CASES = {
    "ground_5cm_under_terrain": lambda: _ground_under_terrain(0.05),
    "ground_1cm_under_terrain": lambda: _ground_under_terrain(0.01),
    "stacked_slabs_2cm": _slabs,
    "model_1e6m_from_origin": _far_from_origin,
    "wall_0.3m_horizon_20km": _wall_and_horizon,
    "thin_railings": _railings,
}


def hard_case(name, width=160, height=120):
    objects, camera = HARD_CASES[name]()
    scene = build_scene({"site": SITE, "atmosphere": UNIFORM, "object": objects}, Path(f"/tmp/{name}.toml"))
    return scene, Camera.from_config({**camera, "width": width, "height": height})


def visible_violations(gl, scene, cam, vis=None):
    """(pixels that fail, pixels exempted at edges, scene pixels) of the comparison above."""
    vis = vis or extract_visible_surfaces(gl, scene, cam)
    t, tri, rays = first_hits(cam.position, cam.look_at, cam.up, cam.fov_deg, cam.width, cam.height,
                              scene.vertices, scene.triangles)
    t, tri, rays = t.ravel(), tri.ravel(), rays.reshape(-1, 3)
    gl_t = np.full(len(t), np.inf)
    gl_t[vis.pixels] = np.linalg.norm(vis.points - cam.position, axis=1)
    gl_tri = vis.primitive.ravel()
    both = np.isfinite(t) & np.isfinite(gl_t)
    slack = 1e-5 * np.where(np.isfinite(t), t, 0.0) + 1e-3
    farther = (np.isfinite(t) & ~np.isfinite(gl_t)) | (both & (gl_t - np.where(both, t, 0.0) > slack))
    nearer = (np.isfinite(gl_t) & ~np.isfinite(t)) | (both & (np.where(both, t, 0.0) - gl_t > slack))
    snap = 2.0 ** -gl.subpixel_bits()
    exempt = np.zeros(len(t), bool)
    for wrong, other in ((farther, tri), (nearer, gl_tri)):
        idx = np.nonzero(wrong)[0]
        if len(idx):
            d = edge_distance_px(rays[idx], other[idx], scene.vertices, scene.triangles, cam.position, cam.fov_deg, cam.height)
            exempt[idx[d <= snap]] = True
    bad = (farther | nearer) & ~exempt
    return int(bad.sum()), int(exempt.sum()), int(np.isfinite(t).sum())


def test_default_scene_every_pixel_the_first_hit(gl):
    scene = load_scene(ROOT / "scenes" / "default.toml", ["camera.width=160", "camera.height=120"])
    cam = Camera.from_config(scene.section("camera"))
    bad, exempt, seen = visible_violations(gl, scene, cam)
    assert seen > 11000
    assert bad == 0, f"{bad} of {seen} pixels show a point that the pixel's ray does not hit first"
    assert exempt <= 5


@pytest.mark.parametrize("name", sorted(HARD_CASES))
def test_hard_cases_every_pixel_the_first_hit(gl, name):
    scene, cam = hard_case(name)
    bad, exempt, seen = visible_violations(gl, scene, cam)
    assert seen > 0.2 * cam.width * cam.height
    assert bad == 0, f"{name}: {bad} of {seen} pixels show a point that the pixel's ray does not hit first"
    assert exempt <= 0.002 * seen + 2


def test_old_near_plane_would_fail(gl, monkeypatch):
    """The check can fail: the old set-up, a near plane at 1e-6 of the far distance over 24-bit
    fixed-point depth, over the ground 5 cm under the terrain. With float depth the same near
    plane changes nothing (float's precision is relative): the depth format was the fault."""
    import lumiscape.render.visible as visible

    scene, cam = hard_case("ground_5cm_under_terrain")
    rel = scene.vertices - cam.position
    far = np.linalg.norm(np.abs(rel).max(axis=0))
    monkeypatch.setattr(visible, "NEAR_FRACTION", 1e-6 * far / visible.nearest_triangle_distance(rel, scene.triangles))
    bad, _, _ = visible_violations(gl, scene, cam)
    assert bad == 0
    monkeypatch.setattr(gl, "float_depth_renderbuffer", lambda size: gl.ctx.depth_renderbuffer(size))
    bad, _, seen = visible_violations(gl, scene, cam)
    assert bad > 0.01 * seen


def test_near_plane_follows_the_nearest_geometry(gl):
    scene, cam = hard_case("wall_0.3m_horizon_20km", 32, 24)
    # The wall's face at x = 0.3 m is the nearest geometry (the ground is 1.6 m below); a narrow
    # view from the same place toward the tower 8 km away sees it and the ground beyond it.
    cam = Camera.from_config({"position": [0.0, 0.0, 1.6], "look_at": [-800.0, 8050.0, 20.0], "fov_deg": 2.0,
                              "width": 32, "height": 24})
    vis = extract_visible_surfaces(gl, scene, cam)
    assert vis.near_m == pytest.approx(0.5 * 0.3, rel=1e-9)
    assert (vis.points[:, 1] >= 8000.0).sum() > 50  # the tower 8 km away: no far plane


def _gbuffer(backend):
    from lumiscape.gpu import create_context

    gl = create_context(backend)
    out = []
    for name in ("ground_1cm_under_terrain", "model_1e6m_from_origin"):
        scene, cam = hard_case(name, 64, 48)
        vis = extract_visible_surfaces(gl, scene, cam)
        g = vis.gbuffer
        out.append(np.concatenate([vis.primitive.ravel().astype(float), g["position"].ravel(), g["normal"].ravel()]))
    return np.concatenate(out)


def test_gbuffer_bit_identical_across_backends(gl_backend, on_other_backend):
    assert np.array_equal(_gbuffer(gl_backend), on_other_backend(_gbuffer))


def _read(path):
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    spec = image.spec()
    pixels = image.read_image("float")
    image.close()
    attrs = {a.name: a.value for a in spec.extra_attribs}
    return {name: pixels[..., i] for i, name in enumerate(spec.channelnames)}, attrs


def test_exr_standard_layers_and_provenance(tmp_path):
    from lumiscape.cli import main

    args = ["render", str(ROOT / "scenes" / "default.toml"), "--width", "24", "--height", "18", "--quality", "draft", "--quiet"]
    assert main(args + ["-o", str(tmp_path / "a.exr")]) == 0
    assert main(args + ["-o", str(tmp_path / "b.exr")]) == 0
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()  # reproducible bytes
    ch, attrs = _read(tmp_path / "a.exr")
    assert {"R", "G", "B", "A", "Z", "P.X", "P.Y", "P.Z", "N.X", "N.Y", "N.Z", "object_id", "E_sky", "E_sun",
            "sun_fraction", "illuminance_lux"} <= set(ch)
    seen = ch["A"] == 1
    assert 0 < seen.sum() < seen.size and np.all((ch["A"] == 0) | seen)
    assert np.all(ch["object_id"][seen] >= 1) and np.all(ch["object_id"][~seen] == 0)
    n = np.stack([ch["N.X"], ch["N.Y"], ch["N.Z"]], -1)[seen]
    assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
    # The standard matrices (row vectors) take each pixel's P to its Z and to its pixel centre.
    p = np.stack([ch["P.X"], ch["P.Y"], ch["P.Z"], np.ones_like(ch["A"])], -1)[seen].astype(float)
    to_cam = np.array(attrs["worldToCamera"], float).reshape(4, 4)
    to_ndc = np.array(attrs["worldToNDC"], float).reshape(4, 4)
    cam_p = p @ to_cam
    assert np.allclose(cam_p[:, 2], ch["Z"][seen], rtol=1e-5)
    ndc = p @ to_ndc
    ndc = ndc[:, :2] / ndc[:, 3:]
    rows, cols = np.nonzero(seen)
    assert np.allclose(ndc[:, 0], (cols + 0.5) / 24, atol=2e-5) and np.allclose(ndc[:, 1], (rows + 0.5) / 18, atol=2e-5)
    assert attrs["lumiscape:time"] == "2026-01-21T12:00:00+09:00"
    assert attrs["DateTime"] == "2026:01:21 12:00:00"
    assert float(attrs["lumiscape:sun_altitude_deg"]) == pytest.approx(34.37, abs=0.01)
    assert attrs["lumiscape:P"].startswith("0.8000") and attrs["lumiscape:method"] == "proposed"
    assert "latitude 35.68" in attrs["lumiscape:site"] and attrs["lumiscape:version"]
    assert main(args + ["-o", str(tmp_path / "a.png")]) == 0
    png = (tmp_path / "a.png").read_bytes()
    assert b"tEXtlumiscape:time\x002026-01-21T12:00:00+09:00" in png and b"tEXtlumiscape:sun_altitude_deg" in png


def _sky_view(caster, point, normal, radiance=None):
    """Ray-cast skylight (W/m^2, broadband) at `point` under `radiance` (uniform 1 if None)."""
    from lumiscape.reference import sky_reference

    radiance = radiance or (lambda d: np.ones((len(d), 1)))
    return float(sky_reference(caster, radiance, point, normal, rel_tol=0.05, start=64, max_samples=4096).value.sum())


@pytest.mark.parametrize("name", sorted(HARD_CASES))
def test_hard_cases_render_without_black_speckle(gl, name):
    """`render` on the hard cases: no pixel whose E_sky is below 1% of the open sky's (pi L)
    while the ray-cast visible point of its pixel sees more than 10% of it."""
    from lumiscape.box.parallelepiped import BoxSettings
    from lumiscape.render.options import RenderOptions
    from lumiscape.render.pipeline import render
    from lumiscape.reference import RayCaster

    scene, cam = hard_case(name, 48, 36)
    res = render(gl, scene, cam, BoxSettings(), RenderOptions())
    t, tri, rays = first_hits(cam.position, cam.look_at, cam.up, cam.fov_deg, cam.width, cam.height,
                              scene.vertices, scene.triangles)
    dark = np.argwhere(np.isfinite(t) & (res.E_sky < 0.01 * np.pi))
    caster = RayCaster(scene.vertices[scene.triangles], prefer_embree=False)
    speckle = 0
    for r, c in dark:
        a, b, d = scene.vertices[scene.triangles[tri[r, c]]]
        n = np.cross(b - a, d - a)
        n /= np.linalg.norm(n)
        n = -n if n @ rays[r, c] > 0 else n
        point = cam.position + t[r, c] * rays[r, c]
        speckle += _sky_view(caster, point + 1e-6 * (1 + np.abs(point).max()) * n, n) > 0.1 * np.pi
    assert speckle == 0, f"{name}: {speckle} of {len(dark)} dark pixels see more than 10% of the sky"


@pytest.mark.slow
def test_default_render_black_only_where_no_light_arrives(gl):
    """At 320 x 240, a pixel of the default render is black (0 in all 8-bit channels) only where
    an independent ray cast of the sky and the sun at its point, through the same material and
    tone map, also gives 0 (before the depth fix: about 7,300 black pixels, mostly points
    behind facades)."""
    from lumiscape.output import display_image
    from lumiscape.render.options import options_from_config
    from lumiscape.render.pipeline import render
    from lumiscape.reference import RayCaster, sky_reference, sun_reference

    scene = load_scene(ROOT / "scenes" / "default.toml")
    box, options = options_from_config(scene.section("render"))
    cam = Camera.from_config(scene.section("camera"))
    res = render(gl, scene, cam, box, options)
    img = display_image(res.radiance, res.white_radiance, options.exposure)
    black = np.argwhere((img.max(-1) == 0) & (res.geometry["A"] == 1))
    assert len(black) < 50
    caster = RayCaster(scene.vertices[scene.triangles], prefer_embree=False)
    illum, g = res.illumination, res.geometry
    diffuse = np.array([m.diffuse for m in scene.materials])
    wrong = []
    for r, c in black:
        p = np.array([g["P.X"][r, c], g["P.Y"][r, c], g["P.Z"][r, c]])
        n = np.array([g["N.X"][r, c], g["N.Y"][r, c], g["N.Z"][r, c]])
        lifted = p + 1e-6 * (1 + np.abs(p).max()) * n
        # One round of 8 x 256 stratified rays: enough to tell "no light" from one 8-bit level.
        sky = sky_reference(caster, illum.sky_radiance, lifted, n, start=256, max_samples=256).value
        sun = np.zeros(3)
        if illum.sun_up and n @ illum.sun.direction > 0:
            share = sun_reference(caster, illum.sun.direction, np.radians(illum.sun.angular_radius_deg), lifted,
                                  start=256, max_samples=256).value
            sun = illum.direct_normal * float(share) * float(n @ illum.sun.direction)
        rho = diffuse[scene.objects[int(g["object_id"][r, c]) - 1].material]
        predicted = display_image((rho * (sky + sun) / np.pi)[None, None], res.white_radiance, options.exposure)
        if predicted.max() > 1:
            wrong.append((int(r), int(c), predicted.ravel().tolist()))
    assert not wrong, f"black pixels that an independent ray cast lights: {wrong}"
