"""GL occlusion passes against analytic cases and an independent numpy ray cast (paper §3)."""
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from helpers import ray_hits
from lumiscape.box.illuminance import sky_irradiance
from lumiscape.box.lighting import build_illumination
from lumiscape.box.parallelepiped import lift_offset
from lumiscape.gpu.occlusion import OcclusionRenderer
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.render.options import RenderOptions
from lumiscape.render.points import light_points
from lumiscape.render.timings import Timings
from lumiscape.scene.loader import build_scene
from lumiscape.sky.sun import SunPosition

pytestmark = pytest.mark.gl
UNIFORM = {"model": "uniform", "zenith_radiance": 1.0}


def make_scene(objects, tmp="/tmp/x.toml"):
    cfg = {"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"},
           "atmosphere": UNIFORM, "object": objects}
    return build_scene(cfg, Path(tmp))


def quad(x0, x1, y0, y1, z0, z1, axis):
    """Axis-aligned rectangle as an inline object: axis 'x' (x = x0), 'y' (y = y0) or 'z' (z = z0)."""
    if axis == "x":
        v = [[x0, y0, z0], [x0, y1, z0], [x0, y1, z1], [x0, y0, z1]]
    elif axis == "y":
        v = [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]]
    else:
        v = [[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0]]
    return {"vertices": v, "triangles": [[0, 1, 2], [0, 2, 3]]}


def illumination(sun, atmosphere=UNIFORM, **box):
    return build_illumination(sun, atmosphere, BoxSettings(**box), 35.0, 135.0, 6)


def test_unoccluded_point_gets_exact_box_sums(gl):
    scene = make_scene([quad(100, 101, 100, 101, 0, 0, "z")])  # far away, below the horizon
    illum = illumination(SunPosition(40.0, 180.0))
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0]])
    n = np.array([[0, 0, 1.0], [0, 0, 1.0]])
    lit = light_points(gl, scene, illum, pts, n, RenderOptions(), Timings())
    assert lit.E_sky.sum(1) == pytest.approx([np.pi, np.pi], rel=1e-12)
    unoccluded = sky_irradiance(illum.box, np.ones((1, len(illum.box.C))), n[:1])
    assert np.array_equal(lit.E_sky, np.repeat(unoccluded, 2, axis=0))


def cut_budget(box, k, blocked):
    """Error budget from the element grid: the weight of the coverage samples' cells (k x k per
    element) that an occluder's edge cuts (corners on both sides), from the box geometry alone.
    blocked(c): bool per corner direction c (..., 3) (below the horizon counts as blocked)."""
    weights = np.maximum(box.G[:, :, 2], 0).sum(1)
    budget = 0.0
    for e, vol in enumerate(box.volumes[:-1]):
        sel = np.nonzero(box.volume_index == e)[0]
        xs, ys = vol.cell_edges()
        for a in range(k):
            for b in range(k):
                corners = []
                for da in (0, 1):
                    for db in (0, 1):
                        x = xs[box.cell_i[sel]] + (a + da) / k * (xs[1] - xs[0])
                        y = ys[box.cell_j[sel]] + (b + db) / k * (ys[1] - ys[0])
                        corners.append(vol.point(x, y))
                c = np.stack(corners, 1)
                hidden = (c[..., 2] <= 0) | blocked(c)
                cut = hidden.any(1) != hidden.all(1)
                budget += weights[sel][cut].sum() / k ** 2
    return budget


@pytest.mark.parametrize("supersample", [1, 4])
def test_street_canyon(gl, supersample):
    """Floor centre of a long canyon, width w, walls h: E = pi L w / sqrt(w^2 + 4 h^2)."""
    w, h, L = 10.0, 10.0, 4000.0
    scene = make_scene([quad(-w / 2, 0, -L, L, 0, h, "x"), quad(w / 2, 0, -L, L, 0, h, "x")])
    sun = SunPosition(55.0, 200.0)
    illum = illumination(sun)
    p = np.array([[0.0, 0.0, 0.0]])
    n = np.array([[0.0, 0.0, 1.0]])
    lit = light_points(gl, scene, illum, p, n, RenderOptions(supersample=supersample), Timings())
    exact = np.pi * w / np.sqrt(w * w + 4 * h * h)
    budget = cut_budget(illum.box, supersample, lambda c: np.abs(c[..., 0]) * h > (w / 2) * c[..., 2])
    assert abs(lit.E_sky.sum() - exact) <= budget
    assert abs(lit.E_sky.sum() - exact) / exact < (0.05 if supersample == 1 else 0.01)


@pytest.mark.parametrize("supersample", [1, 4])
def test_long_overhang(gl, supersample):
    """A horizontal point 3 m inside the edge of a long canopy (height 4 m, from x = -20 to 3):
    E = pi L (1 - F), F = (x2 / sqrt(x2^2 + h^2) - x1 / sqrt(x1^2 + h^2)) / 2."""
    h, x1, x2, L = 4.0, -20.0, 3.0, 4000.0
    scene = make_scene([quad(x1, x2, -L, L, h, h, "z")])
    illum = illumination(SunPosition(35.0, 160.0))
    lit = light_points(gl, scene, illum, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]),
                       RenderOptions(supersample=supersample), Timings())
    exact = np.pi * (1 - (x2 / np.hypot(x2, h) - x1 / np.hypot(x1, h)) / 2)

    def under_plate(c):  # the ray reaches height h inside x1..x2
        x = h * c[..., 0] / np.where(c[..., 2] > 0, c[..., 2], 1.0)
        return (c[..., 2] > 0) & (x > x1) & (x < x2)

    budget = cut_budget(illum.box, supersample, under_plate)
    assert abs(lit.E_sky.sum() - exact) <= budget
    # supersampling converges to each element's exact covered share, but eq. 1 weighs that share
    # by the element's whole cosine moment: with exact shares this case is still 1.5% high at
    # the default grid, so the bound at supersample 4 is that discretisation's, not coverage's
    assert abs(lit.E_sky.sum() - exact) / exact < (0.05 if supersample == 1 else 0.02)


def chord_hidden_fraction(d):
    d = np.clip(d, -1, 1)
    return (np.arccos(d) - d * np.sqrt(1 - d * d)) / np.pi


def test_penumbra_follows_chord_area(gl):
    """Ground points across the shadow edge of a long horizontal plate (y <= 0, edge along x at
    y = 0, height Hp) with the sun due south: seen from a point north of the edge, the plate
    covers every direction below the edge's elevation."""
    Hp = 20.0
    scene = make_scene([quad(-3000, 3000, -3000, 0, Hp, Hp, "z")])
    sun = SunPosition(40.0, 180.0, 1.0)  # due south: the edge's shadow runs along x
    N3 = 21
    illum = illumination(sun, {**UNIFORM, "direct_normal_Wm2": 900.0}, N3=N3)
    r = sun.angular_radius
    offsets = np.linspace(-1.5, 1.5, 41)  # in sun radii
    # place points so that the angular offset of the edge from the sun centre is known exactly
    pts, d_expected = [], []
    for t in offsets:
        ang = np.radians(40.0) + t * r  # elevation at which the edge is seen from the point
        pts.append([0.0, Hp / np.tan(ang), 0.0])
        d_expected.append(-t)  # signed offset of the edge from the disc centre, + on the visible side
    pts = np.array(pts)
    n = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    lit = light_points(gl, scene, illum, pts, n, RenderOptions(), Timings())
    hidden_expected = chord_hidden_fraction(np.array(d_expected))
    visible_expected = 1 - hidden_expected
    box = illum.box
    # quantisation budget: weights of layer-3 elements whose cell straddles the edge line
    vol = box.volumes[box.sun_volume]
    xs, ys_ = vol.cell_edges()
    cell = xs[1] - xs[0]
    budget = []
    for p in pts:
        edge_dir = np.array([1.0, 0, 0])
        to_edge = np.array([0.0, -p[1], Hp])
        ne = np.cross(edge_dir, to_edge)
        ne /= np.linalg.norm(ne)
        centres = vol.point(0.5 * (xs[box.sun_cell_i] + xs[box.sun_cell_i + 1]), 0.5 * (ys_[box.sun_cell_j] + ys_[box.sun_cell_j + 1]))
        centres /= np.linalg.norm(centres, axis=1, keepdims=True)
        straddle = np.abs(centres @ ne) < cell * np.sqrt(0.5) * 1.0001
        budget.append(box.sun_weight[straddle, 1].sum())
    err = np.abs(lit.sun_fraction - visible_expected)
    assert np.all(err <= np.array(budget) + 1e-6)
    assert err.max() < 0.06
    assert lit.sun_fraction[0] == pytest.approx(1.0, abs=1e-12) and lit.sun_fraction[-1] == 0.0


def _element_h(gl_or_backend, out=None):
    from lumiscape.gpu import create_context

    gl = create_context(gl_or_backend) if isinstance(gl_or_backend, str) else gl_or_backend
    rng = np.random.default_rng(7)
    tris = rng.uniform(-4, 4, (60, 3, 3)) + np.array([0, 0, 3.0])
    scene = make_scene([{"vertices": tris.reshape(-1, 3).tolist(), "triangles": np.arange(180).reshape(60, 3).tolist()}])
    illum = illumination(SunPosition(50.0, 130.0))
    box = illum.box
    eyes = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5], [2.0, 2.0, 3.0]])
    zeros = np.zeros_like(eyes)
    vols = sorted(set(range(len(box.volumes) - 1)))  # every element, above and below the horizon
    r = OcclusionRenderer(gl, box, scene.vertices - scene.origin, scene.triangles, vols, 1, near=1e-6, horizon=False)
    H, S, _ = r.render(eyes - scene.origin, zeros, np.ones((3, len(vols)), bool))
    r.release()
    return H, box, scene, eyes


def test_gl_coverage_matches_cpu_ray_cast(gl):
    H, box, scene, eyes = _element_h(gl)
    checked = 0
    for p, h in zip(eyes, H):
        hits_c = ray_hits(p, box.direction, scene.vertices, scene.triangles)
        # element corners: an element whose centre and four corners agree is not cut by an edge
        agree = np.ones(len(box.C), bool)
        for e, vol in enumerate(box.volumes[:-1]):
            sel = np.nonzero(box.volume_index == e)[0]
            xs, ys = vol.cell_edges()
            i, j = box.cell_i[sel], box.cell_j[sel]
            for a in (0, 1):
                for b in (0, 1):
                    c = vol.point(xs[i + a], ys[j + b])
                    agree[sel] &= ray_hits(p, c, scene.vertices, scene.triangles) == hits_c[sel]
        # also sample inside each element to catch thin slivers between corners
        assert np.array_equal(h[agree] < 0.5, hits_c[agree])
        checked += agree.sum()
    assert checked > 0.6 * H.size


def element_h_on(backend):
    """H of `_element_h` on a GL backend by name (for the cross-backend test)."""
    return _element_h(backend)[0]


def test_egl_and_osmesa_identical(gl, on_other_backend):
    H, *_ = _element_h(gl)
    assert np.array_equal(H, on_other_backend(element_h_on))


def test_lift_offset_scales():
    assert lift_offset(1.0) == pytest.approx(2e-6)
    assert lift_offset(1e4) == pytest.approx(2e-2)
    assert lift_offset(1e-3) == pytest.approx(2e-9)


def test_visible_surface_gbuffer_agrees_with_float64_points(gl):
    from lumiscape.scene.camera import Camera
    from lumiscape.render.visible import extract_visible_surfaces

    cfg = {"site": {"latitude": 35.68, "longitude": 139.77, "time": "2026-01-21T12:00:00+09:00"},
           "generate": {"polygons": 2000, "seed": 2}}
    scene = build_scene(cfg, Path("/tmp/g.toml"))
    cam = Camera.from_config({"position": [-60.0, -70.0, 30.0], "look_at": [0, 0, 0], "width": 40, "height": 30})
    vis = extract_visible_surfaces(gl, scene, cam)
    g = vis.gbuffer
    rows, cols = np.divmod(vis.pixels, cam.width)
    rel = vis.points - cam.position
    dist = np.linalg.norm(rel, axis=1)
    assert np.all(np.linalg.norm(g["position"][rows, cols] - rel, axis=1) < 1e-3 * dist + 1e-3)
    n_gl = g["normal"][rows, cols]
    assert np.allclose(np.abs(np.einsum("ij,ij->i", n_gl, vis.normals)), 1.0, atol=1e-5)
    tri = vis.primitive[rows, cols]
    assert np.array_equal(g["object"][rows, cols], scene.triangle_object[tri])
    assert np.array_equal(g["material"][rows, cols], scene.triangle_material[tri])


def _grazing_soups(box, vols, supersample, rng, tilt):
    """Groups of triangles that test triangle culling's margins (eye at the origin), drawn one
    group at a time so that no group hides another's mistakes: 'centres', tiny triangles with an
    edge within +-0.03 px of a coverage-pixel centre, on either side, at depths 0.01-80 m;
    'around', random large ones about the eye (many cross the planes through it); 'horizon',
    flat ones within a millimetre of the eye's horizontal plane; 'receiver', small ones within a
    millimetre of the tilted receiver plane through the eye."""
    from lumiscape.gpu.occlusion import pixel_centre_points

    tris = []
    for _ in range(400):
        vol = box.volumes[vols[rng.integers(len(vols))]]
        grid = pixel_centre_points(vol, supersample)
        j, i = rng.integers(grid.shape[0]), rng.integers(grid.shape[1])
        pw = 2 * vol.half_i / (vol.n_i * supersample)  # pixel width in window units
        xs, ys = vol.cell_edges()
        x = xs[0] + (i + 0.5) * pw
        y = ys[0] + (j + 0.5) * (2 * vol.half_j / (vol.n_j * supersample))
        edge = x + rng.choice([-0.03, -0.02, -0.01, -0.002, 0.0, 0.002, 0.01, 0.02, 0.03]) * pw
        side = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.5) * pw
        h = rng.uniform(0.1, 1.5) * pw
        corners = [(edge, y - h), (edge, y + h), (edge + side, y)]
        if rng.random() < 0.5:  # a general edge direction, through the same point beside the centre
            a = rng.uniform(0, np.pi)
            d = np.array([np.cos(a), np.sin(a)]) * h
            m = np.array([edge, y])
            corners = [tuple(m - d), tuple(m + d), tuple(m + side * np.array([-np.sin(a), np.cos(a)]))]
        depth = np.exp(rng.uniform(np.log(0.01), np.log(80.0)))
        tris.append([vol.point(cx, cy) * depth for cx, cy in corners])
    # in the receiver plane: two in-plane axes, offsets of up to a millimetre off it
    u = np.cross(tilt, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(tilt, u)
    centre = rng.uniform(-5, 5, (200, 1, 2)) + rng.uniform(-0.3, 0.3, (200, 3, 2))
    receiver = centre[..., :1] * u + centre[..., 1:] * v + rng.uniform(-1e-3, 1e-3, (200, 3, 1)) * tilt
    return {"centres": np.array(tris), "around": rng.uniform(-6, 6, (150, 3, 3)),
            "horizon": rng.uniform(-3, 3, (150, 3, 3)) * np.array([1.0, 1.0, 3e-4]), "receiver": receiver}


@pytest.mark.parametrize("supersample, proxies", [(1, "none"), (3, "none"), (1, "half"), (3, "all")])
def test_triangle_culling_keeps_every_covering_triangle(gl, supersample, proxies):
    # Hard cases for triangle culling (occlusion.py): coverage with it equals coverage without
    # it, pixel for pixel (supersample 1: one pixel per element), while it drops most pairs.
    # With proxies, some or all triangles are small-node boxes' (their own coverage channel):
    # the proxy-only element count must agree too, and boxes' coverage is written as well.
    rng = np.random.default_rng(supersample)
    illum = illumination(SunPosition(35.0, 160.0))
    box = illum.box
    vols = list(box.sky_volumes) + [box.sun_volume]
    tilt = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    eyes = np.zeros((3, 3))
    normals = np.array([[0.0, 0.0, 1.0], tilt, [0.0, 0.0, 0.0]])  # the last: no receiver plane
    mask = np.ones((3, len(vols)), bool)
    written = {}
    for group, tris in _grazing_soups(box, vols, supersample, rng, tilt).items():
        # the real triangles first, then the proxies (every other one, or all)
        as_proxy = np.zeros(len(tris), bool) if proxies == "none" else (
            np.arange(len(tris)) % 2 == 1 if proxies == "half" else np.ones(len(tris), bool))
        tris = np.concatenate([tris[~as_proxy], tris[as_proxy]])
        verts = tris.reshape(-1, 3)
        faces = np.arange(len(verts)).reshape(-1, 3)
        n_real = 3 * int((~as_proxy).sum())

        def one_range_per_tile(point_ids, volumes):
            return (np.arange(len(point_ids)), np.zeros(len(point_ids), np.int64), np.full(len(point_ids), faces.size))

        for horizon in (True, False):
            results = []
            for cull, write in ((False, False), (True, False), (True, True)):
                r = OcclusionRenderer(gl, box, verts[:n_real], faces, vols, supersample, near=1e-6, horizon=horizon,
                                      index_pool=faces.ravel(), triangle_cull=cull, coverage_write=write,
                                      proxy_vertices=verts[n_real:] if n_real < len(verts) else None)
                H, S, stats = r.render(eyes, normals, mask, one_range_per_tile)
                r.release()
                results.append((H, S, asdict(stats)))
            (H0, S0, st0), (H1, S1, st1), (H2, S2, st2) = results
            assert np.array_equal(H0, H1) and np.array_equal(S0, S1), (group, horizon)
            # coverage written by the culling pass instead of drawn: the same, pixel for pixel
            assert np.array_equal(H0, H2) and np.array_equal(S0, S2), (group, horizon)
            assert st0["proxy_only_elements"] == st1["proxy_only_elements"] == st2["proxy_only_elements"]
            if proxies != "none":
                assert st0["proxy_only_elements"] > 0, (group, horizon)
            assert (H0 < 1).any() and (H0 == 1).any(), (group, horizon)  # some elements occluded, not all
            assert st0["triangle_culled_triangle_tiles"] == 0
            assert st1["triangle_culled_triangle_tiles"] > 0.3 * st0["triangle_tiles"], (group, horizon)
            assert st1["written_triangle_tiles"] == 0
            written[group] = written.get(group, 0) + st2["written_triangle_tiles"]
            for st in (st1, st2):
                assert (st["triangle_tiles"] + st["triangle_culled_triangle_tiles"] + st["written_triangle_tiles"]
                        == st0["triangle_tiles"])
    # the small triangles near centres, the horizon and the receiver plane were partly written
    assert all(written[group] > 0 for group in ("centres", "horizon", "receiver")), written


@pytest.mark.parametrize("supersample", [1, 2])
def test_written_coverage_respects_the_receiver_plane_at_its_brink(gl, supersample):
    # Coverage that the culling pass writes instead of drawing must be discarded where the
    # fragment shader would discard it. Each eye's receiver plane passes within 1e-5 to 1e-2 rad
    # of the ray through one pixel centre (either side), and small triangles cover that centre
    # at depths 0.05-50 m: the written result must equal the drawn one, element for element.
    from lumiscape.gpu.occlusion import pixel_centre_points

    rng = np.random.default_rng(7 + supersample)
    box = illumination(SunPosition(35.0, 160.0)).box
    vols = list(box.sky_volumes) + [box.sun_volume]
    normals, tris = [], []
    for angle in (-1e-2, -1e-3, -1e-4, -1e-5, 1e-5, 1e-4, 1e-3, 1e-2):
        for _ in range(4):
            vol = box.volumes[vols[rng.integers(len(vols))]]
            grid = pixel_centre_points(vol, supersample)
            d = grid[rng.integers(grid.shape[0]), rng.integers(grid.shape[1])]
            d = d / np.linalg.norm(d)
            up = rng.normal(size=3)
            up -= (up @ d) * d
            up /= np.linalg.norm(up)
            normals.append(np.cos(angle) * up + np.sin(angle) * d)  # n . d = sin(angle)
            side = np.cross(d, up)
            pw = 2 * vol.half_i / (vol.n_i * supersample) / vol.distance  # about a pixel, in radians
            for depth in (0.05, 0.5, 5.0, 50.0):
                a, b = rng.uniform(0.3, 1.2, 2) * pw
                tris.append(depth * np.array([d + a * side, d - b * side + a * up, d - a * side - b * up]))
    normals, verts = np.array(normals), np.array(tris).reshape(-1, 3)
    faces = np.arange(len(verts)).reshape(-1, 3)
    eyes = np.zeros((len(normals), 3))
    mask = np.ones((len(normals), len(vols)), bool)

    def one_range_per_tile(point_ids, volumes):
        return (np.arange(len(point_ids)), np.zeros(len(point_ids), np.int64), np.full(len(point_ids), faces.size))

    results = []
    for cull in (False, True):
        r = OcclusionRenderer(gl, box, verts, faces, vols, supersample, near=1e-6, horizon=False,
                              index_pool=faces.ravel(), triangle_cull=cull)
        H, S, stats = r.render(eyes, normals, mask, one_range_per_tile)
        r.release()
        results.append((H, S, asdict(stats)))
    (H0, S0, _), (H1, S1, st1) = results
    assert np.array_equal(H0, H1) and np.array_equal(S0, S1)
    assert (H0 < 1).any() and st1["written_triangle_tiles"] > 0


def test_culling_renderers_of_one_context_share_their_work_buffers_safely(gl):
    """Triangle culling's work buffers belong to the context's geometry (`DrawGeometry.scratch`):
    a renderer that draws after another one of the same context grew (and released) them
    must give what a renderer of its own gives, also when its own instance records grow first."""
    rng = np.random.default_rng(11)
    illum = illumination(SunPosition(35.0, 160.0))
    box = illum.box
    vols = list(box.sky_volumes)
    tris = rng.uniform(-6, 6, (400, 3, 3)) + np.array([0.0, 0.0, 3.0])
    verts = tris.reshape(-1, 3)
    faces = np.arange(len(verts)).reshape(-1, 3)

    def case(n):
        eyes = rng.uniform(-2, 2, (n, 3)) * np.array([1.0, 1.0, 0.2])
        return eyes, np.tile([0.0, 0.0, 1.0], (n, 1)), np.ones((n, len(vols)), bool)

    def one_range_per_tile(point_ids, volumes):
        return (np.arange(len(point_ids)), np.zeros(len(point_ids), np.int64), np.full(len(point_ids), faces.size))

    def renderer():
        return OcclusionRenderer(gl, box, verts, faces, vols, 2, near=1e-6, index_pool=faces.ravel(), triangle_cull=True)

    small, large = case(2), case(400)
    a, b = renderer(), renderer()  # (this geometry is new to the context: its buffers start small)
    assert a.geometry is b.geometry
    H_small = a.render(*small, one_range_per_tile)[0]
    kept_before = a.geometry.scratch_buffers["kept"]
    H_large_b = b.render(*large, one_range_per_tile)[0]  # grows the shared kept list
    assert a.geometry.scratch_buffers["kept"] is not kept_before
    H_large_a = a.render(*large, one_range_per_tile)[0]  # a's records grow before it draws
    a.release()
    b.release()
    alone = {}
    for name, c in (("small", small), ("large", large)):
        r = renderer()
        alone[name] = r.render(*c, one_range_per_tile)[0]
        r.release()
    assert np.array_equal(H_small, alone["small"])
    assert np.array_equal(H_large_b, alone["large"]) and np.array_equal(H_large_a, alone["large"])
    assert (alone["large"] < 1).any() and (alone["large"] == 1).any()
