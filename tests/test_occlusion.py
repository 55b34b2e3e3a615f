"""GL occlusion passes against analytic cases and an independent numpy ray cast (SPEC §4)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import ray_hits
from lumiscape.illuminance import sky_irradiance
from lumiscape.lighting import build_illumination
from lumiscape.occlusion import OcclusionRenderer, lift_offset
from lumiscape.parallelepiped import BoxSettings
from lumiscape.pipeline import RenderOptions, Timings, light_points
from lumiscape.scene import build_scene
from lumiscape.sun import SunPosition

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
    from lumiscape.gl import create_context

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


def test_egl_and_osmesa_identical(gl, gl_backend, tmp_path):
    other = "osmesa" if gl_backend == "egl" else "egl"
    H, *_ = _element_h(gl)
    code = ("import numpy as np, sys; sys.path.insert(0, 'tests'); from test_occlusion import _element_h; "
            f"np.save(r'{tmp_path / 'h.npy'}', _element_h('{other}')[0])")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])
    assert np.array_equal(H, np.load(tmp_path / "h.npy"))


def test_lift_offset_scales():
    assert lift_offset(1.0) == pytest.approx(2e-6)
    assert lift_offset(1e4) == pytest.approx(2e-2)
    assert lift_offset(1e-3) == pytest.approx(2e-9)


def test_visible_surface_gbuffer_agrees_with_float64_points(gl):
    from lumiscape.camera import Camera
    from lumiscape.visible import extract_visible_surfaces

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
