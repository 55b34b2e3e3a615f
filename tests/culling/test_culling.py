"""The proposed method's reductions (paper §4): exactness, conservativeness, the eq. 2 bound."""
from pathlib import Path

import numpy as np
import pytest

from lumiscape.scene.camera import Camera
from lumiscape.culling import candidates as culling
from lumiscape.culling.candidates import CandidateSelector
from lumiscape.culling.geometry import box_corners, boxes_meet_planes, small_node_bound
from lumiscape.culling.tree import SceneTree
from lumiscape.box.lighting import build_illumination
from lumiscape.output import display_image
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.render.options import RenderOptions
from lumiscape.render.pipeline import render
from lumiscape.render.points import light_points
from lumiscape.render.timings import Timings
from lumiscape.scene.loader import build_scene
from lumiscape.box.spherical import polygon_solid_angle
from lumiscape.sky.sun import SunPosition
from lumiscape.render.visible import extract_visible_surfaces

SITE = {"latitude": 35.68, "longitude": 139.77, "time": "2026-01-21T12:00:00+09:00"}
CAMERA = {"position": [-70.0, -90.0, 35.0], "look_at": [5.0, 5.0, 0.0], "fov_deg": 50.0}


@pytest.fixture(scope="module")
def town():
    cfg = {"site": SITE, "atmosphere": {"P": 0.8}, "generate": {"polygons": 2500, "seed": 3}}
    return build_scene(cfg, Path("/tmp/town.toml"))


def test_scene_tree_levels_and_boxes(town):
    tree = SceneTree(town, town.origin)
    assert tree.depth >= 4  # root > district > block > object (> patches)
    tri_v = town.vertices[town.triangles] - town.origin
    # every node's box holds all polygons below it (ranges are contiguous in depth-first order)
    for n in range(tree.n_nodes):
        tris = tree.tri_order[tree.range_start[n]:tree.range_start[n] + tree.range_count[n]]
        if len(tris):
            pts = tri_v[tris].reshape(-1, 3)
            assert np.all(pts >= tree.bb_lo[n] - 1e-9) and np.all(pts <= tree.bb_hi[n] + 1e-9)
    assert tree.range_count[0] == town.n_polygons
    assert sorted(tree.tri_order.tolist()) == list(range(town.n_polygons))


def _lighting(gl, scene, options, width=24, height=18):
    box = BoxSettings()
    sun = SunPosition(34.37, 182.2, 0.984)
    illum = build_illumination(sun, {"P": 0.8}, box, 35.68, 139.77, 1)
    cam = Camera.from_config({**CAMERA, "width": width, "height": height})
    vis = extract_visible_surfaces(gl, scene, cam)
    cand = None
    if options.method == "proposed":
        cand = CandidateSelector(scene, illum.box, options, vis.points, vis.normals, vis.primitive.ravel()[vis.pixels])
    lit = light_points(gl, scene, illum, vis.points, vis.normals, options, Timings(), candidates=cand)
    return lit


@pytest.mark.gl
def test_exact_without_small_node(gl, town):
    conventional = _lighting(gl, town, RenderOptions(method="conventional"))
    proposed = _lighting(gl, town, RenderOptions(method="proposed", small_node=False))
    assert np.array_equal(conventional.E_sky, proposed.E_sky)
    assert np.array_equal(conventional.sun_fraction, proposed.sun_fraction)
    assert proposed.counts["sky_triangle_tiles"] < 0.5 * conventional.counts["sky_triangle_tiles"]


def test_shared_planes_group_points_on_one_plane_with_one_normal():
    n = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0], [0, 0, 1.0]])
    offsets = np.array([0.05, 0.05 + 1e-9, 0.30, 0.05, 0.05])
    ids = culling.shared_planes(n, offsets, 1e-3)
    assert ids[0] == ids[1] == ids[4]  # one plane, offsets within a bin
    assert len({ids[0], ids[2], ids[3]}) == 3  # another offset, another normal
    assert len(culling.shared_planes(np.zeros((0, 3)), np.zeros(0), 1e-3)) == 0


@pytest.mark.gl
def test_receivers_on_shared_planes_share_lists_and_change_no_number(gl, town):
    # Receivers given without surfaces (grids, studies) share candidate lists where they share a
    # plane; triangle culling is exact, so with eq. 2's boxes off every number is the same as
    # with one list per receiver, for fewer lists.
    box = BoxSettings()
    illum = build_illumination(SunPosition(34.37, 182.2, 0.984), {"P": 0.8}, box, 35.68, 139.77, 1)
    # (spaced well below the c-planes' 1.8 m, so that receivers share cells as a dense grid's do)
    x, y = np.meshgrid(np.linspace(-10, 10, 41), np.linspace(-10, 10, 41))
    ground = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.05)])
    facade = np.column_stack([np.full(40, 3.0), np.linspace(-5, 5, 40), np.linspace(0.5, 9.0, 40)])
    rng = np.random.default_rng(4)
    tilted = rng.normal(size=(30, 3))
    tilted[:, 2] = np.abs(tilted[:, 2]) + 0.2
    points = np.concatenate([ground, facade, ground[:30] + [0.3, 0.2, 1.5]])
    normals = np.concatenate([np.tile([0, 0, 1.0], (len(ground), 1)), np.tile([1.0, 0, 0], (40, 1)),
                              tilted / np.linalg.norm(tilted, axis=1, keepdims=True)])
    options = RenderOptions(method="proposed", small_node=False, supersample=2)
    results = {}
    for label, ids in (("own", np.arange(len(points))), ("shared", None)):
        cand = CandidateSelector(town, illum.box, options, points, normals, ids)
        results[label] = light_points(gl, town, illum, points, normals, options, Timings(), candidates=cand)
        results[label].groups = cand.counts["candidate_groups"]
    own, shared = results["own"], results["shared"]
    assert np.array_equal(own.E_sky, shared.E_sky)
    assert np.array_equal(own.sun_fraction, shared.sun_fraction)
    assert 0 < shared.E_sky.sum() and shared.groups < 0.5 * own.groups


@pytest.mark.gl
@pytest.mark.parametrize("supersample,bands", [(1, (1.0,)), (2, (1.0,)), (2, (0.5, 1.0, 2.0))])
def test_near_first_coverage_culling_is_exact(gl, town, supersample, bands, monkeypatch):
    # a short near distance sends most ranges to later passes, so the culling has work to do
    monkeypatch.setattr(culling, "NEAR_BANDS", np.array(bands))
    common = dict(method="proposed", small_node=False, supersample=supersample, triangle_cull=False)
    one_pass = _lighting(gl, town, RenderOptions(near_first=False, **common))
    two_pass = _lighting(gl, town, RenderOptions(near_first=True, near_distance=8.0, **common))
    assert np.array_equal(one_pass.E_sky, two_pass.E_sky)
    assert np.array_equal(one_pass.sun_fraction, two_pass.sun_fraction)
    culled = two_pass.counts["sky_coverage_culled_triangle_tiles"]
    assert culled > 0 and one_pass.counts["sky_coverage_culled_triangle_tiles"] == 0
    assert two_pass.counts["sky_triangle_tiles"] == one_pass.counts["sky_triangle_tiles"] - culled


@pytest.mark.gl
@pytest.mark.parametrize("supersample", [1, 2])
def test_triangle_and_coverage_culling_change_nothing_but_the_work(gl, town, supersample):
    # Both of our culling stages on (the default) against both off, small-node boxes included:
    # the same E_sky, sun fraction and proxy-only element count (each coverage channel is a
    # union, whatever the draw order), for a fraction of the triangle-tile pairs.
    common = dict(method="proposed", supersample=supersample, small_node_factor=32.0)  # many boxes
    plain = _lighting(gl, town, RenderOptions(near_first=False, triangle_cull=False, **common))
    culled = _lighting(gl, town, RenderOptions(near_first=True, near_distance=8.0, triangle_cull=True, **common))
    assert np.array_equal(plain.E_sky, culled.E_sky)
    assert np.array_equal(plain.sun_fraction, culled.sun_fraction)
    assert plain.counts["small_node_elements"] == culled.counts["small_node_elements"] > 0
    assert plain.counts["sky_triangle_culled_triangle_tiles"] == 0
    assert culled.counts["sky_triangle_culled_triangle_tiles"] > 0
    assert culled.counts["sky_triangle_tiles"] < 0.5 * plain.counts["sky_triangle_tiles"]
    assert culled.counts["sun_triangle_tiles"] < plain.counts["sun_triangle_tiles"]


@pytest.mark.gl
@pytest.mark.parametrize("method", ["proposed", "conventional"])
def test_overlap_changes_nothing_but_the_order(gl, town, method, monkeypatch):
    # Lists, CPU steps and illuminance on worker threads, two batches in flight: the same
    # numbers and the same work as one thing after another (many small batches, so that the
    # pipeline is full most of the time).
    import lumiscape.render.points as pipeline

    monkeypatch.setattr(pipeline, "PROPOSED_BATCH_POINTS", 37)
    common = dict(method=method, supersample=2, near_distance=8.0, framebuffer_size=256 if method == "conventional" else None)
    serial = _lighting(gl, town, RenderOptions(overlap=False, **common))
    overlapped = _lighting(gl, town, RenderOptions(overlap=True, **common))
    assert np.array_equal(serial.E_sky, overlapped.E_sky) and np.array_equal(serial.E_sun, overlapped.E_sun)
    assert np.array_equal(serial.sun_fraction, overlapped.sun_fraction)
    work = [k for k in serial.counts if k.endswith("_tiles") or k.endswith("_commands") or k == "small_node_elements"]
    assert {k: serial.counts[k] for k in work} == {k: overlapped.counts[k] for k in work}
    assert serial.counts["sky_triangle_tiles"] > 0
    # on a software rasteriser every other batch is drawn by a second context, with the same numbers
    assert overlapped.counts.get("gl_contexts", 1) == (2 if gl.draws_on_the_cpu() else 1)
    assert serial.counts.get("gl_contexts", 1) == 1


@pytest.mark.gl
def test_a_failing_list_stops_the_render_with_its_error(gl):
    # an exception on the lists worker comes back to the caller (no hang, no partial result)
    from lumiscape.gpu.occlusion import OcclusionRenderer

    illum = build_illumination(SunPosition(34.37, 182.2, 0.984), {"P": 0.8}, BoxSettings(), 35.68, 139.77, 1)
    verts = np.array([[0.0, 5.0, 1.0], [1.0, 5.0, 1.0], [0.0, 5.0, 2.0]])
    r = OcclusionRenderer(gl, illum.box, verts, np.array([[0, 1, 2]]), list(illum.box.sky_volumes), max_points=3)
    calls = []

    def lists(point_ids, volumes):
        calls.append(len(point_ids))
        if len(calls) == 2:
            raise ValueError("broken list")
        return np.arange(len(point_ids)), np.zeros(len(point_ids), np.int64), np.full(len(point_ids), 3)

    mask = np.ones((9, len(illum.box.sky_volumes)), bool)
    with pytest.raises(ValueError, match="broken list"):
        r.render(np.zeros((9, 3)), np.tile([0.0, 0.0, 1.0], (9, 1)), mask, lists)
    r.release()


def test_boxes_meet_planes_is_conservative():
    rng = np.random.default_rng(5)
    n = 4000
    lo = rng.uniform(-50, 50, (n, 3))
    hi = lo + rng.uniform(0.01, 20, (n, 3))
    eyes = rng.uniform(-30, 30, (n, 3))
    planes = rng.normal(size=(n, 4, 3))
    planes /= np.linalg.norm(planes, axis=2, keepdims=True)
    got = boxes_meet_planes(lo, hi, eyes, planes)
    # brute force: every plane has some corner on (or in front of) it
    reach = np.einsum("nkd,ncd->nkc", planes, box_corners(lo, hi) - eyes[:, None, :]).max(axis=2)
    assert np.all(got[(reach >= 0).all(axis=1)])  # never drops a box that meets every plane
    assert not np.any(got[(reach < -1e-2).any(axis=1)])  # drops those clearly behind one
    assert 0.05 < got.mean() < 0.95
    # shared planes through `owner` rows give the same answers
    owner = rng.integers(0, 50, n)
    assert np.array_equal(boxes_meet_planes(lo, hi, eyes[:50], planes[:50], owner),
                          boxes_meet_planes(lo, hi, eyes[owner], planes[owner]))


@pytest.mark.gl
def test_small_node_changes_png_by_at_most_3_levels(gl, town):
    cam = Camera.from_config({**CAMERA, "width": 48, "height": 36})
    results = {}
    for method in ("conventional", "proposed"):
        results[method] = render(gl, town, cam, BoxSettings(), RenderOptions(method=method))
    a, b = (display_image(r.radiance, results["conventional"].white_radiance) for r in results.values())
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 3
    assert "small_node_elements" in results["proposed"].stats["counts"]


def _clip_nonempty(tri, planes, apex):
    """Does any part of the triangle lie in the intersection of half-spaces n . (x - apex) >= 0?"""
    poly = list(tri)
    for n in planes:
        out = []
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            da, db = n @ (a - apex), n @ (b - apex)
            if da >= 0:
                out.append(a)
            if (da >= 0) != (db >= 0):
                out.append(a + (b - a) * (da / (da - db)))
        poly = out
        if not poly:
            return False
    return True


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cplanes_never_drop_a_polygon_in_the_volume(seed):
    rng = np.random.default_rng(seed)
    tris = rng.uniform(-4, 4, (300, 3, 3)) + rng.uniform(-60, 60, (300, 1, 3))
    cfg = {"site": SITE, "atmosphere": {"model": "uniform", "zenith_radiance": 1.0},
           "object": [{"vertices": tris.reshape(-1, 3).tolist(), "triangles": np.arange(900).reshape(300, 3).tolist()}]}
    scene = build_scene(cfg, Path("/tmp/rand.toml"))
    sun = SunPosition(rng.uniform(5, 85), rng.uniform(0, 360))
    illum = build_illumination(sun, cfg["atmosphere"], BoxSettings(), 35.0, 135.0, 1)
    box = illum.box
    pts = rng.uniform(-20, 20, (12, 3))
    normals = np.zeros_like(pts)  # no receiver plane: the c-plane test alone decides
    options = RenderOptions(behind_surface=False, small_node=False, cplane_spacing=float(rng.uniform(0.5, 8)))
    sel = CandidateSelector(scene, box, options, pts, normals)
    vols = list(range(len(box.volumes) - 1))
    pid = np.repeat(np.arange(len(pts)), len(vols))
    vid = np.tile(vols, len(pts))
    lists = sel.sky_lists(pid, vid)
    tile, first, count = lists.tile, lists.first, lists.count
    kept = [set() for _ in range(len(pid))]
    for t, f, c in zip(tile, first, count):
        idx = sel.index_pool[f:f + c].reshape(-1, 3)
        for tri in idx:
            kept[t].add(tuple(sorted(tri.tolist())))
    dropped_checked = 0
    for k, (p, v) in enumerate(zip(pid, vid)):
        eye = sel.eyes[p]
        planes = sel.cplanes.normals[sel.cplanes.volume_planes[v]]
        for t in range(scene.n_polygons):
            verts = scene.vertices[scene.triangles[t]] - scene.origin
            if _clip_nonempty(verts, planes, eye):
                assert tuple(sorted(scene.triangles[t].tolist())) in kept[k]
                dropped_checked += 1
    assert dropped_checked > 0
    assert sum(len(s) for s in kept) < len(pid) * scene.n_polygons  # it does reduce


def box_solid_angle(lo, hi, p):
    """Exact solid angle (sr) of an axis-aligned box seen from an outside point p."""
    c = box_corners(lo[None], hi[None])[0] - p
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    normals = [[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0]]
    total = 0.0
    for f, n in zip(faces, normals):
        if np.dot(n, c[f[0]]) < 0:  # face turned toward p
            total += float(polygon_solid_angle(c[f][None])[0])
    return total


def test_eq2_bound_never_underestimates_where_it_fires():
    rng = np.random.default_rng(4)
    fired = 0
    for _ in range(4000):
        lo = rng.uniform(-1, 1, 3)
        hi = lo + rng.uniform(0.01, 2.0, 3)
        direction = rng.normal(size=3)
        p = 0.5 * (lo + hi) + direction / np.linalg.norm(direction) * rng.uniform(0.5, 60)
        if np.all((p > lo) & (p < hi)):
            continue
        dS = rng.uniform(0.002, 0.05)  # element solid angles of the box's faces
        bound = small_node_bound(np.linalg.norm(hi - lo), np.linalg.norm(p - 0.5 * (lo + hi)))
        if dS > bound:
            fired += 1
            assert box_solid_angle(lo, hi, p) <= bound
    assert fired > 500


@pytest.mark.gl
@pytest.mark.parametrize("seed", [0, 1])
def test_skipped_sun_passes_are_never_wrong(gl, seed):
    """Points whose layer-3 pass is skipped as certainly sunlit or certainly hidden: the
    conventional method (which never skips) must find the same fraction there, on random scenes."""
    rng = np.random.default_rng(seed)
    tris = rng.uniform(-6, 6, (120, 3, 3)) + rng.uniform([-40, -40, 2], [40, 40, 15], (120, 1, 3))
    cfg = {"site": SITE, "atmosphere": {"P": 0.8},
           "object": [{"vertices": tris.reshape(-1, 3).tolist(), "triangles": np.arange(360).reshape(120, 3).tolist()}]}
    scene = build_scene(cfg, Path("/tmp/sunrand.toml"))
    illum = build_illumination(SunPosition(rng.uniform(10, 70), rng.uniform(0, 360)), {"P": 0.8}, BoxSettings(), 35.68, 139.77, 1)
    pts = np.column_stack([rng.uniform(-40, 40, (300, 2)), np.zeros(300)])
    normals = np.tile([0.0, 0.0, 1.0], (300, 1))
    conventional = light_points(gl, scene, illum, pts, normals, RenderOptions(method="conventional"), Timings())
    options = RenderOptions(method="proposed", small_node=False, forced_effects={"sun_classification": True})
    sel = CandidateSelector(scene, illum.box, options, pts, normals)
    proposed = light_points(gl, scene, illum, pts, normals, options, Timings(), candidates=sel)
    skipped = proposed.counts["sun_passes_skipped"]
    hidden = proposed.counts["sun_passes_skipped_hidden"]
    assert 0 < skipped and 0 < hidden and skipped + hidden < 300
    assert np.array_equal(conventional.sun_fraction, proposed.sun_fraction)


@pytest.mark.gl
def test_a_larger_small_node_factor_draws_fewer_triangles_and_never_more_sky(gl):
    """Boxes contain what they stand for, so drawing more nodes as boxes can only cover more."""
    from lumiscape.scene.loader import load_scene

    scene = load_scene(Path(__file__).resolve().parents[2] / "scenes" / "default.toml", ["generate.polygons=3000"])
    cam = Camera.from_config(scene.section("camera"), 24, 18)
    base = render(gl, scene, cam, BoxSettings(N1=7), RenderOptions(supersample=1))  # the paper's factor 1
    coarse = render(gl, scene, cam, BoxSettings(N1=7), RenderOptions(supersample=1, small_node_factor=16.0))
    assert np.all(coarse.E_sky <= base.E_sky + 1e-9 * base.E_sky.max()) and coarse.E_sky.sum() < base.E_sky.sum()
    # triangles that gave coverage: drawn, or written by the culling pass
    def covering(result):
        return result.stats["counts"]["sky_triangle_tiles"] + result.stats["counts"]["sky_written_triangle_tiles"]

    assert covering(coarse) < covering(base)
    assert coarse.stats["counts"]["small_node_elements"] >= base.stats["counts"]["small_node_elements"]
