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
