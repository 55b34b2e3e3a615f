"""Eq. 1's coverage samples weighted by their own light (issue: sky bias), against the closed
form of a horizontal receiver in front of a long wall under a uniform sky."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.culling.candidates import CandidateSelector
from lumiscape.render.options import RenderOptions
from lumiscape.render.pipeline import moment_illumination
from lumiscape.render.points import light_points
from lumiscape.render.timings import Timings
from lumiscape.scene.loader import build_scene

pytestmark = pytest.mark.gl


def test_horizontal_receivers_before_a_long_wall_match_the_closed_form(gl):
    # A wall 10 m tall and 4 km long along x, its face on y = 0; horizontal receivers at y = -d.
    # Under a uniform sky of radiance 1 the wall hides the wedge between the horizon and the
    # plane through the receiver and the wall's top, which rises at theta = atan(h / d):
    # E = pi (1 + cos theta) / 2 (the ends, 2 km away, change it by less than 1e-6).
    h, half = 10.0, 2000.0
    wall = {"primitive": "box", "size": [2 * half, 1.0, h], "translate": [0.0, 0.5, h / 2]}
    scene = build_scene({"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"},
                         "atmosphere": {"model": "uniform", "zenith_radiance": 1.0}, "object": [wall]},
                        Path("/tmp/wall.toml"))
    # 60 receivers from 0.2 to 12 m off the wall, along it at irregular x: where an element's
    # edge meets the wall's top differs from one to the next, so their mean is the bias
    rng = np.random.default_rng(7)
    d = np.geomspace(0.2, 12.0, 60)
    points = np.column_stack([rng.uniform(-50.0, 50.0, len(d)), -d, np.zeros(len(d))])
    normals = np.tile([0.0, 0.0, 1.0], (len(d), 1))
    exact = np.pi * (1 + np.cos(np.arctan(h / d))) / 2
    illum = moment_illumination(scene, BoxSettings())
    bias = {}
    for weighted in (False, True):
        options = RenderOptions(supersample=2, sample_weights=weighted)
        cand = CandidateSelector(scene, illum.box, options, points, normals)
        lit = light_points(gl, scene, illum, points, normals, options, Timings(), candidates=cand, passes=("skylight",))
        error = lit.E_sky.sum(axis=1) / exact - 1
        bias[weighted] = error.mean()
        assert np.abs(error).max() < 0.02  # one receiver's error: the element grid's own
    # counted equally, the covered samples of an element on the wall's top edge weigh as much
    # as its open ones, though they lie lower, at a smaller cosine: the receivers come out dark
    assert bias[False] < -1e-3
    assert abs(bias[True]) < 1e-3 and abs(bias[True]) < 0.5 * abs(bias[False])


def test_weights_leave_open_and_closed_elements_as_they_were(gl):
    # an open receiver and one in a closed crack: every element wholly open or wholly covered,
    # where the weights cannot change H (exactly pi, and exactly 0)
    cube = {"primitive": "box", "size": [4.0, 4.0, 4.0], "translate": [0.0, 0.0, 2.0]}
    scene = build_scene({"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"},
                         "atmosphere": {"model": "uniform", "zenith_radiance": 1.0}, "object": [cube]},
                        Path("/tmp/cube.toml"))
    points = np.array([[500.0, 500.0, 0.0], [0.0, 0.0, 2.0]])  # far away; inside the cube
    normals = np.tile([0.0, 0.0, 1.0], (2, 1))
    illum = moment_illumination(scene, BoxSettings())
    options = replace(RenderOptions(), supersample=4)
    cand = CandidateSelector(scene, illum.box, options, points, normals)
    lit = light_points(gl, scene, illum, points, normals, options, Timings(), candidates=cand, passes=("skylight",))
    assert lit.E_sky[0].sum() == pytest.approx(np.pi, rel=1e-9)
    assert np.all(lit.E_sky[1] == 0.0)


def test_weighted_coverage_of_a_batch_is_each_point_alone():
    # a batch of many distinct normals, weighed rows at a time, must give each point what it
    # gets alone
    from lumiscape.box.lighting import build_illumination
    from lumiscape.gpu.occlusion.coverage import ElementMap
    from lumiscape.gpu.occlusion.layout import make_layout
    from lumiscape.sky.sun import SunPosition

    box = build_illumination(SunPosition(40.0, 150.0, 1.0), {"model": "single-scattering"}, BoxSettings(),
                             35.0, 139.0, 6).box
    ss, fb_width = 2, 1024
    volumes = box.sky_volumes
    layout = make_layout(box, volumes, ss)
    per_row = fb_width // layout.block[0]
    elements = ElementMap(box, layout, {v: i for i, v in enumerate(volumes)}, ss, fb_width, per_row, True)
    rng = np.random.default_rng(5)
    n = 100
    normals = rng.normal(size=(n, 3))
    normals[:, 2] = np.abs(normals[:, 2]) + 0.2
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rows = -(-n // per_row)
    image = (rng.random(rows * layout.block[1] * fb_width) < 0.3).astype(np.uint8) * 255
    local = np.arange(n)
    base = (local // per_row) * layout.block[1] * fb_width + (local % per_row) * layout.block[0]
    mask = np.ones((n, len(volumes)), bool)
    # the block gather reads the samples that the target's pixel offsets name
    assert np.array_equal(elements._block_samples(image, n), image[base[:, None, None] + elements.sky_offsets[None]])
    some = np.array([0, 8, 9, 57, n - 1])  # blocks picked one by one (the sun's mixed tiles) are the same blocks
    assert np.array_equal(elements._blocks(image, n, some), elements._blocks(image, n)[some])
    together = elements.sky_coverage(image, n, normals, mask)

    def block_alone(k):  # point k's block moved to the origin of an image of its own
        (bw, bh) = layout.block
        own = np.zeros(bh * fb_width, np.uint8)
        r0, c0 = (k // per_row) * bh, (k % per_row) * bw
        own.reshape(bh, fb_width)[:, :bw] = image.reshape(-1, fb_width)[r0:r0 + bh, c0:c0 + bw]
        return own

    alone = np.concatenate([elements.sky_coverage(block_alone(k), 1, normals[k:k + 1], mask[k:k + 1]) for k in range(n)])
    assert np.allclose(together, alone, rtol=0, atol=1e-6)
    assert (together > 0).any() and (together < 1).any()
