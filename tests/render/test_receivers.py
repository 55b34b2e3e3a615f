"""Receivers inside solids are found, marked and left out of the maps (issue: hardening)."""
import csv

import numpy as np
import pytest

from helpers import write_scene
from lumiscape.cli import main
from lumiscape.render.receivers import behind_every_axis_surface

BUILDING = """
[[object]]
primitive = "box"
size = [10, 10, 10]
translate = [0, 0, 5]
[[object]]
name = "canopy"
primitive = "box"
size = [8, 8, 0.3]
translate = [30, 0, 4]
[[object]]
name = "ground"
primitive = "plane"
size = [200, 200]
"""


def test_inside_rule_against_cases():
    # A closed unit cube with outward windings: points in it are inside, points beside or under it not.
    v = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    f = np.array([[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3],
                  [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]])
    pts = [[0.5, 0.5, 0.5], [0.5, 0.5, 0.999], [0.2, 0.7, 0.1], [2.0, 0.5, 0.5], [0.5, 0.5, -0.5]]
    assert behind_every_axis_surface(v, f, pts).tolist() == [True, True, True, False, False]
    assert not behind_every_axis_surface(v, f[:, ::-1], pts[:1]).any()      # inward windings: not a solid
    # Inside two overlapping boxes, and inside one of them only: inside.
    big = np.vstack([v * 3 - 1, v + 0.5])
    faces = np.vstack([f, f + 8])
    assert behind_every_axis_surface(big, faces, [[1.2, 1.2, 1.2], [0.0, 0.0, 0.0], [3.0, 3.0, 3.0]]).tolist() == \
        [True, True, False]


def _line_hits(corners, origin, direction, min_det=0.0):
    """The test's own Moller-Trumbore: for each triangle (corners (t, 3, 3)), the parameter t
    where the line origin + t direction passes through it, inf where it misses (or lies within
    `min_det` of the triangle's plane direction); callers keep the t they want."""
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        pv = np.cross(direction, e2)
        det = np.einsum("tk,tk->t", e1, pv)
        s = origin - corners[:, 0]
        u = np.einsum("tk,tk->t", s, pv) / det
        q = np.cross(s, e1)
        w = (q @ direction) / det
        t = np.einsum("tk,tk->t", e2, q) / det
        inside = (np.abs(det) > min_det) & (u >= 0) & (w >= 0) & (u + w <= 1)
    return np.where(inside, t, np.inf)


def _inside_by_brute_force(vertices, triangles, point):
    """The module's rule for one point, by the test's own means: every triangle tested along
    each axis ray, hits in order of distance, then triangle order."""
    v = np.asarray(vertices, float)[np.asarray(triangles)]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    for axis, sign in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0)):
        d = np.zeros(3)
        d[axis] = sign
        t = _line_hits(v, point, d)
        idx = np.nonzero(np.isfinite(t) & (t > 1e-9))[0]
        steps = np.sign(normal[idx] @ d)[np.lexsort((idx, t[idx]))]
        if not (np.cumsum(steps) > 0).any():
            return False
    return True


def test_the_vectorised_inside_rule_matches_one_point_at_a_time():
    """`behind_every_axis_surface` (bins, chunks of pairs) against the rule applied point by
    point with every triangle: overlapping closed boxes, an open sheet, points inside, beside,
    under and between them; chunks of a few pairs, so that every point's pairs span chunks'
    edges."""
    import trimesh

    parts = [trimesh.creation.box(extents=e).apply_translation(t) for e, t in
             (((4, 4, 4), (0, 0, 2)), ((3, 6, 2), (2, 1, 1)), ((2, 2, 8), (-3, -2, 4)))]
    sheet = trimesh.Trimesh([[-8, -8, 5], [8, -8, 5], [8, 8, 5], [-8, 8, 5]], [[0, 1, 2], [0, 2, 3]], process=False)
    vertices, triangles, base = [], [], 0
    for mesh in parts + [sheet]:
        vertices.append(mesh.vertices)
        triangles.append(mesh.faces + base)
        base += len(mesh.vertices)
    vertices, triangles = np.vstack(vertices), np.vstack(triangles)
    rng = np.random.default_rng(11)
    points = np.vstack([rng.uniform([-6, -6, -1], [6, 6, 9], (400, 3)),
                        np.column_stack([rng.integers(-4, 5, (100, 2)), rng.integers(0, 9, 100)]).astype(float)])
    want = np.array([_inside_by_brute_force(vertices, triangles, p) for p in points])
    assert 30 < want.sum() < len(points) - 30
    assert np.array_equal(behind_every_axis_surface(vertices, triangles, points, max_pairs=7), want)
    assert np.array_equal(behind_every_axis_surface(vertices, triangles, points), want)


@pytest.mark.gl
def test_irradiance_marks_inside_receivers_and_greys_them_on_the_map(tmp_path):
    scene = write_scene(tmp_path, objects=BUILDING, time="2026-06-21T12:00:00+00:00", lat=35.0,
                        atmosphere='model = "uniform"\nzenith_radiance = 1.0\ndirect_normal_Wm2 = 800.0')
    out, png = tmp_path / "e.csv", tmp_path / "e.png"
    # 16 x 1 receivers 1 m above the ground along y = 0, x = -17.5 to 57.5 every 5 m: two inside
    # the building, two under the open canopy (shaded, not inside), the rest in the open.
    assert main(["irradiance", str(scene), "--grid", "ground:-20,-1,60,1,16,1,1", "-o", str(out), "--map", str(png),
                 "--quiet"]) == 0
    rows = list(csv.DictReader(out.open()))
    inside = [int(float(r["inside"])) for r in rows]
    x = [float(r["x"]) for r in rows]
    assert inside == [int(abs(xi) < 5) for xi in x] and sum(inside) == 2
    canopy = [r for r in rows if 26 < float(r["x"]) < 34]
    assert len(canopy) == 2 and all(float(r["inside"]) == 0 and float(r["E_sky"]) > 0 for r in canopy)
    import OpenImageIO as oiio

    img = oiio.ImageInput.open(str(png)).read_image("uint8")
    grey = (np.abs(img.astype(int) - 158) <= 1).all(axis=2)
    assert grey.sum() > 0


@pytest.mark.gl
def test_receivers_in_chunks_match_one_chunk(gl, tmp_path):
    """`light_receivers` in chunks of 37 gives the rows in order and the values of one chunk
    (the tiles' places in the framebuffer move at most a few edge pixels' coverage), and the
    same inside flags."""
    from lumiscape.render.options import options_from_config
    from lumiscape.render.pipeline import moment_illumination
    from lumiscape.render.timings import Timings
    from lumiscape.render.receivers import light_receivers
    from lumiscape.scene.loader import load_scene

    scene = load_scene(write_scene(tmp_path, objects=BUILDING, atmosphere='model = "single-scattering"', lat=35.0))
    box, options = options_from_config({"N1": 5, "Nc": 1, "N2": 3, "N3": 3})
    x, y = np.meshgrid(np.linspace(-12, 40, 15), np.linspace(-12, 12, 10))
    points = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.05)])
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    illum = moment_illumination(scene, box)
    whole = list(light_receivers(gl, scene, illum, points, normals, options, Timings(), chunk=10 ** 6))
    parts = list(light_receivers(gl, scene, illum, points, normals, options, Timings(), chunk=37))
    assert len(whole) == 1 and len(parts) == 5
    assert [p.rows.start for p in parts] == [0, 37, 74, 111, 148] and parts[-1].rows.stop == len(points)
    joined = {k: np.concatenate([getattr(p, k) for p in parts]) for k in ("E_sky", "E_sun", "sun_fraction", "inside")}
    assert np.array_equal(joined["inside"], whole[0].inside) and whole[0].inside.sum() >= 4
    assert np.array_equal(joined["sun_fraction"], whole[0].sun_fraction)
    rel = np.abs(joined["E_sky"] - whole[0].E_sky) / np.maximum(whole[0].E_sky, 1.0)
    assert np.mean(rel > 0) < 0.05 and rel.max() < 0.05


def _first_object_along(vertices, triangles, triangle_object, points, direction):
    """The object of the nearest triangle along +direction (t > 0) from each point, or -1 (the
    test's own ray cast, one point at a time)."""
    v = np.asarray(vertices, float)[np.asarray(triangles)]
    out = []
    for p in points:
        t = _line_hits(v, p, direction, min_det=1e-12)
        t = np.where(t > 0, t, np.inf)
        out.append(int(triangle_object[np.argmin(t)]) if np.isfinite(t).any() else -1)
    return np.array(out)


def _turned_box(name, size, translate, rotate_deg):
    return (f'[[object]]\nname = "{name}"\nprimitive = "box"\nsize = {list(size)}\ntranslate = {list(translate)}\n'
            f'rotate_deg = {list(rotate_deg)}\n')


# BUILDING with a tilted slab over the house and a second canopy turned off the grid's axes
GRID_SCENE = (BUILDING + _turned_box("slab", (12, 6, 0.5), (0, 0, 14), (20, 0, 0))
              + _turned_box("turned canopy", (6, 6, 0.3), (-14, 0, 3), (0, 0, 30)))


@pytest.mark.parametrize("grid", ["ground:-20,-15,45,15,53,31,0.05", "facade:-6,-30,-6,30,0.5,20,40,17"])
def test_front_objects_match_a_ray_cast(tmp_path, grid):
    """The rasterised first object along the grids' normal (`front_objects`, the adaptive
    receivers' geometry) against an independent ray cast from every receiver: under the house,
    the tilted slab above it, the turned canopy, the open sky; and across a facade grid."""
    from lumiscape.render.receivers import front_objects
    from lumiscape.scene.loader import load_scene
    from lumiscape.studies.maps import parse_grid

    scene = load_scene(write_scene(tmp_path, objects=GRID_SCENE))
    g = parse_grid(grid)
    got = front_objects(scene.vertices, scene.triangles, scene.triangle_object, g.points, g.shape, g.normals[0])
    want = _first_object_along(scene.vertices, scene.triangles, scene.triangle_object, g.points, g.normals[0])
    assert len(np.unique(want)) >= 3
    assert np.array_equal(got, want)


FENCED = BUILDING + _turned_box("fence", (30, 0.1, 1.2), (5, -8, 0.6), (0, 0, 17)) + \
    _turned_box("leaning wall", (0.2, 9, 5), (-20, 3, 2.5), (0, 35, 0))


@pytest.mark.parametrize("grid", ["ground:-30,-15,45,15,61,27,0.37", "facade:1,-30,1,30,0.3,9,45,19"])
def test_plane_cuts_match_segments_cast_between_neighbours(tmp_path, grid):
    """`grid_plane_cuts` against a ray cast along every segment between two neighbouring
    receivers (the test's own Moller-Trumbore, 0 < t < 1): the fence, a leaning wall, the
    house's walls and the ground plane's edge-on crossings of a facade grid."""
    from lumiscape.render.receivers import grid_plane_cuts
    from lumiscape.scene.loader import load_scene
    from lumiscape.studies.maps import parse_grid

    scene = load_scene(write_scene(tmp_path, objects=FENCED))
    g = parse_grid(grid)
    rows, cols = g.shape
    across, down = grid_plane_cuts(scene.vertices, scene.triangles, g.points, g.shape, g.normals[0])
    v = np.asarray(scene.vertices, float)[np.asarray(scene.triangles)]
    p = g.points.reshape(rows, cols, 3)
    assert across.sum() + down.sum() > 10
    for got, a, b in ((across, p[:, :-1], p[:, 1:]), (down, p[:-1], p[1:])):
        want = np.zeros(got.shape, bool)
        for idx in np.ndindex(got.shape):
            t = _line_hits(v, a[idx], b[idx] - a[idx], min_det=1e-12)
            want[idx] = ((t > 0) & (t < 1)).any()
        assert np.array_equal(got, want)


@pytest.mark.gl
def test_an_adaptive_grid_follows_every_receiver_computed(gl, tmp_path):
    """A ground grid's skylight from adaptive points (`render.point_stride` 8, the default)
    against every receiver computed: far fewer skylight passes, E_sky within the strict rule's
    tolerance of each receiver's own, the sun and the inside flags the same at every receiver."""
    from lumiscape.render.options import options_from_config
    from lumiscape.render.pipeline import moment_illumination
    from lumiscape.render.timings import Timings
    from lumiscape.render.receivers import light_receivers
    from lumiscape.scene.loader import load_scene
    from lumiscape.studies.maps import parse_grid

    scene = load_scene(write_scene(tmp_path, objects=GRID_SCENE, atmosphere='model = "single-scattering"', lat=35.0))
    grid = parse_grid("ground:-20,-15,45,15,65,30,0.05")
    illum = None
    runs = {}
    for stride in (1, 8):
        box, options = options_from_config({"N1": 7, "Nc": 1, "N2": 5, "N3": 5, "point_stride": stride})
        illum = illum or moment_illumination(scene, box)
        parts = list(light_receivers(gl, scene, illum, grid.points, grid.normals, options, Timings(), chunk=700,
                                     grid_shape=grid.shape))
        runs[stride] = ({k: np.concatenate([getattr(p, k) for p in parts]) for k in ("E_sky", "sun_fraction", "inside")},
                        parts[0].counts)
    (exact, _), (adaptive, counts) = runs[1], runs[8]
    n = len(grid.points)
    assert counts["sky_points"] + counts["interpolated_points"] == n and counts["sky_points"] < 0.6 * n
    assert np.array_equal(adaptive["sun_fraction"], exact["sun_fraction"])
    assert np.array_equal(adaptive["inside"], exact["inside"]) and exact["inside"].sum() >= 20
    assert np.array_equal(adaptive["E_sky"] == 0, exact["E_sky"] == 0)
    lit = exact["E_sky"] > 0
    rel = np.abs(adaptive["E_sky"][lit] / exact["E_sky"][lit] - 1)
    assert np.percentile(rel, 99) < 0.04 and np.sqrt(np.mean(rel ** 2)) < 0.01
