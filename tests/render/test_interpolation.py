"""Sparse calculation points: anchors exact, interpolation only inside uniform cells, refinement
elsewhere (issue: accuracy)."""
from pathlib import Path

import numpy as np
import pytest

from lumiscape.scene.camera import Camera
from lumiscape.render.interpolation import refinement_mask
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.render.options import RenderOptions
from lumiscape.render.pipeline import render
from lumiscape.scene.loader import build_scene


def test_refinement_rule():
    ok = np.array([True, True, True, True, False, True])
    same = np.array([True, True, True, False, True, True])
    ncos = np.ones((6, 4))
    ncos[5, 2] = np.cos(np.radians(5))
    frac = np.array([[1, 1, 1, 1], [1, 1, 0.5, 1], [0, 0, 0, 0], [1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]], float)
    tot = np.array([[100, 101, 102, 100], [100] * 4, [10, 10, 12, 10], [100] * 4, [100] * 4, [100] * 4], float)
    assert refinement_mask(ok, same, ncos, frac, tot).tolist() == [True, False, False, False, False, False]


@pytest.mark.gl
def test_sparse_points_match_dense_where_interpolated(gl):
    cfg = {"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T10:00:00+09:00"},
           "atmosphere": {"P": 0.75},
           "object": [{"primitive": "plane", "size": [80, 80]}, {"primitive": "box", "size": [6, 6, 8], "translate": [0, 0, 4]}]}
    scene = build_scene(cfg, Path("/tmp/sparse.toml"))
    cam = Camera.from_config({"position": [-30.0, -40.0, 20.0], "look_at": [0, 0, 2.0], "width": 40, "height": 30})
    dense = render(gl, scene, cam, BoxSettings(), RenderOptions(small_node=False))
    sparse = render(gl, scene, cam, BoxSettings(), RenderOptions(small_node=False, point_stride=3))
    c = sparse.stats["counts"]
    assert c["interpolated_points"] > 0 and c["refined_points"] > 0
    assert np.array_equal(dense.sun_fraction[::3, ::3], sparse.sun_fraction[::3, ::3])  # anchors exact
    lit = dense.E_sky + dense.E_sun
    rel = np.abs(sparse.E_sky + sparse.E_sun - lit) / np.maximum(lit, 1e-9)
    assert rel.max() < 0.05  # refined pixels are exact; interpolated ones lie within the 5% rule
    penumbra = (dense.sun_fraction > 0) & (dense.sun_fraction < 1)
    assert np.array_equal(sparse.sun_fraction[penumbra], dense.sun_fraction[penumbra])  # shadow edges refined


def test_loose_rule_allows_other_objects_and_creases_but_not_shadow_edges():
    ok = np.ones(4, bool)
    same = np.array([False, True, True, True])
    ncos = np.ones((4, 4))
    ncos[1, 0] = np.cos(np.radians(20))
    ncos[2, 0] = np.cos(np.radians(40))
    frac = np.array([[1, 1, 1, 1], [0, 0, 0, 0], [1, 1, 1, 1], [1, 1, 0.3, 1]], float)
    tot = np.array([[100, 110, 115, 100], [10, 10, 11, 10], [100] * 4, [100] * 4], float)
    assert refinement_mask(ok, same, ncos, frac, tot, "loose").tolist() == [True, True, False, False]
    assert refinement_mask(ok, same, ncos, frac, tot, "strict").tolist() == [False, False, False, False]


@pytest.mark.gl
def test_interpolated_pixels_take_the_sun_with_their_own_normal(gl):
    """A pitched roof's crease inside a cell: the loose rule interpolates across it, and the
    sun's term of every interpolated pixel is the exact beam on that pixel's own face."""
    cfg = {"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T10:00:00+09:00"},
           "atmosphere": {"P": 0.75},
           "object": [{"primitive": "plane", "size": [80, 80]}, {"primitive": "box", "size": [6, 6, 8], "translate": [0, 0, 4]},
                      {"primitive": "box", "size": [6, 6, 8], "translate": [0, 0, 10], "rotate_deg": [20, 0, 0]}]}
    scene = build_scene(cfg, Path("/tmp/sparse_loose.toml"))
    cam = Camera.from_config({"position": [-30.0, -40.0, 20.0], "look_at": [0, 0, 2.0], "width": 40, "height": 30})
    dense = render(gl, scene, cam, BoxSettings(), RenderOptions(small_node=False))
    loose = render(gl, scene, cam, BoxSettings(), RenderOptions(small_node=False, point_stride=2, interpolation="loose"))
    assert loose.stats["counts"]["interpolated_points"] > dense.E_sky.size // 8
    same_fraction = loose.sun_fraction == dense.sun_fraction
    assert same_fraction.mean() > 0.95
    assert np.allclose(loose.E_sun[same_fraction], dense.E_sun[same_fraction], rtol=1e-9, atol=1e-9)
