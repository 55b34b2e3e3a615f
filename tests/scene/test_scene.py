"""Scene files: mesh formats through trimesh, placement, y-up files, groups, the generator."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lumiscape.scene.landscape import generate_landscape
from lumiscape.scene.loader import build_scene, load_scene

SITE = {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"}


@pytest.mark.parametrize("ext", ["obj", "glb", "ply", "stl"])
def test_mesh_formats_and_placement(tmp_path, ext):
    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0])
    box.export(tmp_path / f"b.{ext}")
    cfg = {"site": SITE, "object": [{"mesh": f"b.{ext}", "translate": [10, 0, 0], "scale": 2.0, "group": "d/b"}]}
    scene = build_scene(cfg, tmp_path / "s.toml")
    assert scene.n_polygons == 12
    lo, hi = scene.bounds
    # glTF is y-up by its specification: the file's y (2 m) becomes the world's z
    half = [1, 3, 2] if ext == "glb" else [1, 2, 3]
    assert lo == pytest.approx(np.array([10, 0, 0]) - half) and hi == pytest.approx(np.array([10, 0, 0]) + half)
    assert scene.objects[0].group == ("d", "b")


def test_y_up_file_turns_y_into_z(tmp_path):
    tri = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 5, 0]], faces=[[0, 1, 2]], process=False)
    tri.export(tmp_path / "t.ply")
    scene = build_scene({"site": SITE, "object": [{"mesh": "t.ply", "up_axis": "y"}]}, tmp_path / "s.toml")
    assert scene.vertices[:, 2].max() == pytest.approx(5.0) and np.abs(scene.vertices[:, 1]).max() < 1e-12


def test_obj_with_mtl_takes_its_colour(tmp_path):
    (tmp_path / "a.mtl").write_text("newmtl red\nKd 0.8 0.1 0.1\n")
    (tmp_path / "a.obj").write_text("mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n")
    scene = build_scene({"site": SITE, "object": [{"mesh": "a.obj"}]}, tmp_path / "s.toml")
    diffuse = scene.materials[scene.objects[0].material].diffuse
    assert diffuse == pytest.approx([0.8, 0.1, 0.1], abs=0.01)


def test_rotation_and_matrix_agree(tmp_path):
    v = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    a = build_scene({"site": SITE, "object": [{"vertices": v, "triangles": [[0, 1, 2]], "rotate_deg": [0, 0, 90]}]}, tmp_path / "a")
    m = [[0, -1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    b = build_scene({"site": SITE, "object": [{"vertices": v, "triangles": [[0, 1, 2]], "matrix": m}]}, tmp_path / "b")
    assert a.vertices == pytest.approx(b.vertices)


@pytest.mark.parametrize("n", [1000, 27403, 120000])
def test_generator_exact_count_and_reproducible(n):
    a, b = generate_landscape(n, seed=5), generate_landscape(n, seed=5)
    assert a.n_triangles == n
    assert all(np.array_equal(x.vertices, y.vertices) for x, y in zip(a.objects, b.objects))
    groups = {o.group for o in a.objects}
    assert any(len(g) == 2 and g[0].startswith("district") for g in groups)  # district > block > object
    names = {o.name for o in a.objects}
    assert {"tower", "bridge_deck", "terrain"} <= names


def test_default_scene_is_the_papers_largest():
    scene = load_scene(Path(__file__).resolve().parents[2] / "scenes" / "default.toml")
    assert scene.n_polygons == 27403
    assert (scene.latitude, scene.longitude) == (35.68, 139.77)
    assert scene.time.isoformat() == "2026-01-21T12:00:00+09:00"
