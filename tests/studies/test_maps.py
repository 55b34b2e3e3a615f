"""Illuminance maps: receiver grids, CSV and a false-colour PNG with a legend."""
import numpy as np
import pytest

from helpers import write_scene
from lumiscape.cli import main
from lumiscape.errors import InputError
from lumiscape.studies.maps import colour, map_image, nice_max, parse_grid


def test_ground_grid_cells_and_order():
    g = parse_grid("ground:0,0,10,20,5,4,1.5")
    assert g.shape == (4, 5) and len(g.points) == 20
    assert g.points[0] == pytest.approx([1.0, 17.5, 1.5])  # first row is the northernmost
    assert g.points[-1] == pytest.approx([9.0, 2.5, 1.5])
    assert np.all(g.normals == [0, 0, 1])


def test_facade_normal_points_right_of_its_direction():
    g = parse_grid("facade:0,0,10,0,0,6,5,3")
    assert g.shape == (3, 5)
    assert g.normals[0] == pytest.approx([0, -1, 0])  # walking east, the right hand points south
    assert g.points[:, 2].max() == pytest.approx(5.0) and g.points[:, 2].min() == pytest.approx(1.0)


@pytest.mark.parametrize("bad", ["ground:0,0,1,1", "ground:0,0,0,1,3,3", "ground:0,0,1,1,2.5,3", "facade:0,0,0,0,0,1,2,2",
                                 "roof:0,0,1,1,2,2", "ground:a,b,c,d,1,1", "ground:0,0,1,1,0,3", "ground:0,0,1,nan,2,2"])
def test_bad_grids(bad):
    with pytest.raises(InputError, match="--grid"):
        parse_grid(bad)


def test_colour_scale_and_legend():
    assert nice_max(73_000) == 100_000 and nice_max(0.7) == 1.0 and nice_max(420) == 500
    # viridis's published ends, #440154 and #FDE725
    assert colour(0, 1) == pytest.approx([68 / 255, 1 / 255, 84 / 255], abs=1 / 255)
    assert colour(1, 1) == pytest.approx([253 / 255, 231 / 255, 37 / 255], abs=1 / 255)
    img = map_image(np.linspace(0, 1000, 12), (3, 4))
    assert img.dtype == np.uint8 and img.shape[1] > 4 * 16
    assert (img == 0).all(axis=2).any()  # legend ticks and labels in black



def test_legend_over_the_data_own_range():
    # values from 612 to 931: with vmin="data" the scale runs over round steps about them, so
    # the lowest cell is near the scale's bottom and the highest near its top (from 0, the
    # lowest would sit at about 60%)
    rows, cols, cell = 4, 5, 16
    values = np.linspace(612.0, 931.0, rows * cols)
    scale = np.array([colour(t, 1.0) for t in np.linspace(0, 1, 256)]) * 255

    def position(img, index):  # the axes start 10 px from the top and the left (no title, no extent)
        r, c = divmod(index, cols)
        px = img[10 + cell * r + cell // 2, 10 + cell * c + cell // 2].astype(float)
        return np.argmin(((scale - px) ** 2).sum(axis=1)) / 255.0

    own = map_image(values, (rows, cols), cell_px=cell, vmin="data")
    assert position(own, 0) < 0.2 and position(own, rows * cols - 1) > 0.8
    from_zero = map_image(values, (rows, cols), cell_px=cell)
    assert 0.5 < position(from_zero, 0) < 0.7

@pytest.mark.gl
def test_irradiance_grid_writes_csv_and_map(tmp_path, gl_backend, capsys):
    scene = write_scene(tmp_path, objects='[[object]]\nprimitive = "box"\nsize = [4, 4, 10]\ntranslate = [0, 0, 5]\n')
    out, png = tmp_path / "g.csv", tmp_path / "g.png"
    code = main(["irradiance", str(scene), "--grid", "ground:-10,-10,10,10,8,8,0.01", "-o", str(out), "--map", str(png),
                 "--gl", gl_backend, "--quiet"])
    assert code == 0, capsys.readouterr().err
    rows = out.read_text().strip().splitlines()
    assert len(rows) == 65 and png.stat().st_size > 0
    E = np.array([float(r.split(",")[6]) for r in rows[1:]])
    assert E.max() <= np.pi * (1 + 1e-12) and E.min() < E.max()  # the box shades part of the grid
    assert main(["irradiance", str(scene), "--points", str(out), "--map", str(png)]) == 2


def test_footprints_are_the_buildings_plans_and_leave_trees_out(tmp_path):
    from helpers import write_scene
    from lumiscape.scene.loader import load_scene
    from lumiscape.studies.maps import building_footprints
    from scipy.spatial import ConvexHull

    objects = ('[[object]]\nprimitive = "box"\nsize = [10, 6, 12]\ntranslate = [20, 0, 6]\n'
               '[[object]]\nvertices = [[-21.5, 0, 6], [-18.5, 0, 6], [-20, -1.5, 6], [-20, 1.5, 6], [-20, 0, 4.5], [-20, 0, 7.5]]\n'
               'triangles = [[0, 2, 5], [2, 1, 5], [1, 3, 5], [3, 0, 5], [2, 0, 4], [1, 2, 4], [3, 1, 4], [0, 3, 4]]\n'  # a crown
               '[[object]]\nprimitive = "box"\nsize = [400, 400, 0.5]\ntranslate = [0, 0, -0.25]\n')  # a ground slab
    scene = load_scene(write_scene(tmp_path, objects=objects))
    outlines = building_footprints(scene, (-50.0, 50.0, -50.0, 50.0))
    assert len(outlines) == 1
    assert ConvexHull(outlines[0]).volume == pytest.approx(60.0)
    assert np.allclose(outlines[0].mean(0), [20.0, 0.0], atol=1.0)


def test_surfaces_from_above_are_the_highest_under_each_point():
    from lumiscape.studies.maps import surfaces_from_above

    # a sloped plane z = 0.1 x + 1 over [-10, 10]^2 and a roof square at z = 5 over [0, 2]^2
    v = np.array([[-10, -10, 0], [10, -10, 2], [10, 10, 2], [-10, 10, 0], [0, 0, 5], [2, 0, 5], [2, 2, 5], [0, 2, 5.0]])
    tri = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    rng = np.random.default_rng(3)
    xy = rng.uniform(-12, 12, (2000, 2))
    z, normal, hit = surfaces_from_above(v, tri, xy)
    inside = (np.abs(xy) <= 10).all(1)
    assert np.array_equal(hit, inside)
    roof = (xy >= 0).all(1) & (xy <= 2).all(1)
    assert np.allclose(z[roof], 5.0) and np.allclose(normal[roof], [0, 0, 1])
    slope = inside & ~roof
    assert np.allclose(z[slope], 0.1 * xy[slope, 0] + 1.0)
    assert np.allclose(normal[slope], np.array([-0.1, 0, 1]) / np.sqrt(1.01))
