"""Adaptive calculation points (issue: cost that follows detail). The refinement is tested
without GL on made-up images whose skylight is known at every pixel (an analytic field stands
in for the passes, so that what is interpolated can be compared with the truth everywhere), and
then on a real render against every pixel computed."""
from pathlib import Path

import numpy as np
import pytest

from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.render.interpolation import (RULES, Cells, PixelGeometry, adaptive_skylight, geometric_leaves, initial_cells,
                                           lattice_skylight, sun_allowance)
from lumiscape.render.options import RenderOptions
from lumiscape.render.pipeline import render
from lumiscape.scene.camera import Camera
from lumiscape.scene.loader import build_scene


def _pixels(cells: Cells, cols):
    out = set()
    for r0, c0, r1, c1 in zip(cells.r0, cells.c0, cells.r1, cells.c1):
        out |= {r * cols + c for r in range(r0, r1 + 1) for c in range(c0, c1 + 1)}
    return out


@pytest.mark.parametrize("rows, cols, stride", [(17, 33, 8), (24, 24, 8), (5, 40, 16), (1, 9, 4), (9, 1, 4)])
def test_cells_cover_the_image_and_children_their_parent(rows, cols, stride):
    cells = initial_cells(rows, cols, stride)
    assert _pixels(cells, cols) == set(range(rows * cols))
    for _ in range(5):
        children, parent = cells.split(with_parent=True)
        for k in range(len(cells)):
            assert _pixels(children.take(parent == k), cols) == _pixels(cells.take([k]), cols)
        # each side halved, or kept where it is one pixel across already
        for lo, hi in (("r0", "r1"), ("c0", "c1")):
            side = (getattr(cells, hi) - getattr(cells, lo))[parent]
            child = getattr(children, hi) - getattr(children, lo)
            assert np.all(np.where(side > 1, child <= -(-side // 2), child == side))
        cells = children.take(children.splittable())


def _plane_image(rows, cols, objects=None, normals=None):
    """A flat ground seen from 100 m above: pixel (r, c) at world (c, -r, 0) m, normal up, one
    metre a pixel; `objects` (rows, cols) ids and `normals` (rows, cols, 3) override."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    position = np.column_stack([c, -r, np.zeros(rows * cols)]).astype(float)
    normal = np.tile([0.0, 0.0, 1.0], (rows * cols, 1)) if normals is None else normals.reshape(-1, 3)
    obj = np.zeros(rows * cols, np.int64) if objects is None else objects.ravel().astype(np.int64)
    point = np.arange(rows * cols)
    return PixelGeometry(point, obj, position, normal, cols, np.ones(rows * cols), np.full(rows * cols, 100.0))


def _open_sky(n):
    """An open sky that differs per point (as eq. 1 does with the normal), W/m^2, 3 channels."""
    return np.repeat((90.0 + 20.0 * np.sin(np.arange(n)))[:, None], 3, axis=1)


def _run(geometry, rows, field, stride=8, rule="strict", lattice=None, calls=None, sun=None):
    """adaptive_skylight (with `lattice`, lattice_skylight) with the exact `field` (n,) as the
    'passes' (E_sky = field x the open sky / 100, W/m^2); returns (values in field units, the
    point indices that were computed, counts); `calls`, a list, receives the points of each call
    of the passes; sun (n,): the sun's irradiance per pixel, W/m^2 (all three channels), for
    the allowance."""
    computed = [] if calls is None else calls

    def sky(points):
        assert np.min(points, initial=0) >= 0, "a background pixel reached the passes"
        computed.append(np.asarray(points))
        return np.repeat(field[points][:, None], 3, axis=1) * open_values[points] / 100.0

    # (what is interpolated is the ratio to the open sky)
    open_values = _open_sky(len(field))
    allow = None if sun is None else sun_allowance(geometry, np.repeat(np.asarray(sun, float)[:, None], 3, axis=1),
                                                   open_values)
    if lattice is None:
        values, counts = adaptive_skylight(geometry, rows, stride, rule, sky, open_values, np.full(3, 1.0),
                                           allowance=allow)
    else:
        values, counts = lattice_skylight(geometry, rows, lattice, stride, rule, sky, open_values, np.full(3, 1.0),
                                          allowance=allow)
    done = np.concatenate(computed) if computed else np.zeros(0, int)
    assert len(np.unique(done)) == len(done), "a point computed twice"
    return values[:, 0] * 100.0 / open_values[:, 0], done, counts


def test_a_linear_field_is_interpolated_exactly_from_few_points():
    rows, cols = 65, 97
    g = _plane_image(rows, cols)
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = 20.0 + 0.3 * r + 0.2 * c  # varies by far more than the tolerance across a cell
    values, done, counts = _run(g, rows, field)
    assert np.allclose(values, field, rtol=1e-12)
    assert len(done) < 0.1 * rows * cols
    assert counts["sky_points"] == len(done) and counts["interpolated_points"] == rows * cols - len(done)


def _bowl(rows, cols):
    """Skylight that bends across the whole image (a shallow bowl between walls that no pixel
    shows): far beyond the strict rule's 4% from cell to cell, smooth at every scale."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    return 30.0 + 25.0 * np.cos(np.pi * c / (cols - 1)) ** 2 + 10.0 * np.sin(np.pi * r / (rows - 1))


@pytest.mark.parametrize("lattice", [None, 2])
def test_the_suns_allowance_bounds_the_error_of_what_a_pixel_shows(lattice):
    """With the sun's irradiance at each pixel as the allowance, the tolerance is a share of
    E_sky + E_sun: in sunlight far fewer points, each pixel's total within the rule's share of
    its own total, while E_sky alone may now miss by more than that; an allowance of 0 is the
    skylight's own rule, to the bit."""
    rows, cols = 49, 65
    g = _plane_image(rows, cols)
    field = _bowl(rows, cols)
    scale = _open_sky(rows * cols)[:, 0] / 100.0  # field units -> W/m^2
    plain, plain_done, _ = _run(g, rows, field, lattice=lattice)
    zero, zero_done, _ = _run(g, rows, field, lattice=lattice, sun=np.zeros(rows * cols))
    assert np.array_equal(plain, zero) and np.array_equal(np.sort(plain_done), np.sort(zero_done))
    sun = np.full(rows * cols, 8.0 * np.mean(field * scale))  # the default view's sunlit pixels: E_sun ~ 8 x E_sky
    lit, lit_done, _ = _run(g, rows, field, lattice=lattice, sun=sun)
    assert len(lit_done) < 0.6 * len(plain_done)
    tolerance = RULES["strict"][1]
    assert np.max(np.abs(lit - field) * scale / (field * scale + sun)) < tolerance
    assert np.max(np.abs(lit - field) / field) > np.max(np.abs(plain - field) / field)


@pytest.mark.parametrize("lattice", [None, 2])
def test_the_suns_allowance_is_spent_but_not_overspent(lattice):
    """Coarse cells (32 pixels) over the bowl under a sun twice the sky: the allowance lets
    the interpolation's error grow beyond a third of the tolerance, and no further than the
    tolerance of each pixel's total (measured: 1.5%; with ten times the sun's allowance 5.5%,
    so a rule that overweighs the sun fails here)."""
    rows, cols = 65, 97
    g = _plane_image(rows, cols)
    field = _bowl(rows, cols)
    scale = _open_sky(rows * cols)[:, 0] / 100.0
    sun = np.full(rows * cols, 2.0 * np.mean(field * scale))
    lit, _, _ = _run(g, rows, field, stride=32, lattice=lattice, sun=sun)
    worst = np.max(np.abs(lit - field) * scale / (field * scale + sun))
    tolerance = RULES["strict"][1]
    assert tolerance / 3 < worst < tolerance


def test_an_edge_cells_pixel_is_judged_by_its_own_sun():
    """Two surfaces in one plane (a road meeting grass: edge cells, no contact) under skylight
    that bends along the rows: a pixel inside an edge cell takes its corners only if they agree
    within the tolerance of its own total, so a shaded column there gets what the skylight's
    own rule gives it, while its sunlit neighbours need fewer points."""
    rows, cols = 40, 40
    objects = np.zeros((rows, cols), int)
    objects[:, 21:] = 1
    g = _plane_image(rows, cols, objects)
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = 40.0 + 0.1 * r ** 2
    scale = _open_sky(rows * cols)[:, 0] / 100.0
    shadow = c == 21
    sun = np.where(shadow, 0.0, 8.0 * np.mean(field * scale))
    plain, plain_done, counts = _run(g, rows, field)
    lit, lit_done, _ = _run(g, rows, field, sun=sun)
    assert counts["edge_cells"] > 0 and counts["contact_points"] == 0
    assert np.array_equal(lit[shadow], plain[shadow])
    assert len(lit_done) < len(plain_done)


def test_the_suns_allowance_is_a_share_of_each_pixels_open_sky():
    """sun_allowance: E_sun over the open sky, channel by channel; 0 where exempt (the sky's
    specular term follows E_sky's cells and is no share of the sun); inf on the background and
    where no sky can reach (no skylight error is possible there)."""
    rows, cols = 2, 3
    g = _plane_image(rows, cols)
    g.point[5] = -1  # background
    open_values = np.array([[100.0, 50.0, 25.0], [80.0, 80.0, 80.0], [0.0, 0.0, 0.0], [10.0, 20.0, 40.0], [1.0, 2.0, 4.0]])
    sun = np.array([[50.0, 50.0, 50.0], [40.0, 0.0, 8.0], [30.0, 30.0, 30.0], [5.0, 5.0, 5.0], [1.0, 1.0, 1.0]])
    exempt = np.array([False, False, False, False, True])
    allow = sun_allowance(g, sun, np.hstack([open_values, open_values]), exempt=exempt)
    assert np.array_equal(allow[:2], sun[:2] / open_values[:2])
    assert np.all(np.isinf(allow[2])) and np.array_equal(allow[3], [0.5, 0.25, 0.125])
    assert np.array_equal(allow[4], [0.0, 0.0, 0.0]) and np.all(np.isinf(allow[5]))


@pytest.mark.parametrize("lattice", [None, 2])
@pytest.mark.parametrize("first, last", [(29, 31), (33, 33)])
def test_a_shadow_inside_a_sunlit_cell_keeps_the_skylights_own_tolerance(lattice, first, last):
    """A pole's shadow crossing sunlit cells (the allowance 0 on columns first to last; one
    column between two lattice columns too): every cell that holds a shadowed pixel, or a
    lattice pixel next to one, is judged by its least allowance, so the shadow's pixels get
    exactly what the skylight's own rule gives them, while the sunlit rest needs fewer points."""
    rows, cols = 49, 65
    g = _plane_image(rows, cols)
    field = _bowl(rows, cols)
    c = np.arange(rows * cols) % cols
    shadow = (c >= first) & (c <= last)
    scale = _open_sky(rows * cols)[:, 0] / 100.0
    sun = np.where(shadow, 0.0, 8.0 * np.mean(field * scale))
    plain, plain_done, _ = _run(g, rows, field, lattice=lattice)
    lit, lit_done, _ = _run(g, rows, field, lattice=lattice, sun=sun)
    assert np.array_equal(lit[shadow], plain[shadow])
    assert len(lit_done) < len(plain_done)
    total = field * scale + sun
    assert np.max((np.abs(lit - field) * scale / total)[~shadow]) < RULES["strict"][1]


def test_a_kinked_dip_is_refined_densely_and_sparse_elsewhere():
    rows, cols = 64, 64
    g = _plane_image(rows, cols)
    r, c = np.divmod(np.arange(rows * cols), cols)
    # a dip along column 20 that bends sharply (a kink), on a gentle slope; wider than a cell's
    # corners can miss (a narrower one, with no edge in the image to show it, is the method's
    # documented blind spot)
    field = 50.0 + 0.05 * r - 30.0 * np.exp(-np.abs(c - 20.3) / 4.0)
    values, done, _ = _run(g, rows, field)
    rel = np.abs(values - field) / field
    assert rel.max() < 0.15 and np.sqrt(np.mean(rel ** 2)) < 0.01
    computed = np.zeros(rows * cols, bool)
    computed[done] = True
    assert computed.reshape(rows, cols)[:, 19:23].mean() > 0.4  # dense where the field bends
    assert computed.reshape(rows, cols)[:, 40:].mean() < 0.1  # sparse where it does not


def test_object_edges_split_cells_and_a_touching_edge_is_computed():
    """Two surfaces meeting on a cell's side (a wall's foot seen from above as a change of
    object): no pixel is interpolated across the edge, and the pixels along it are computed,
    not interpolated along the cell's side."""
    rows, cols = 40, 40
    objects = np.zeros((rows, cols), int)
    objects[:, 9:] = 1  # the edge runs between columns 8 and 9, on the 8-pixel grid
    slope = np.radians(30.0)  # the second surface a ramp rising away from the first
    normals = np.zeros((rows, cols, 3))
    normals[..., 2] = 1.0
    normals[:, 9:] = [-np.sin(slope), 0.0, np.cos(slope)]
    g = _plane_image(rows, cols, objects, normals)
    r, c = np.divmod(np.arange(rows * cols), cols)
    g.position[:, 2] = np.where(c >= 9, np.tan(slope) * (c - 8.5), 0.0)
    field = np.where(c <= 8, 30.0, 60.0 - 0.1 * r)  # flat on the first: its cells pass at once
    values, done, counts = _run(g, rows, field)
    assert np.allclose(values, field, rtol=1e-12)  # both sides are linear: exact
    computed = np.zeros(rows * cols, bool)
    computed[done] = True
    assert computed.reshape(rows, cols)[:, 8:10].all()  # contact pixels on both sides
    assert counts["contact_points"] == 2 * rows


def test_a_uniform_cell_is_interpolated_from_its_own_corners_up_to_its_sides():
    """A small object next to a coarse uniform cell's side: the edge cells around it interpolate
    that side's pixels too, between their own (nearer) corners, but the uniform cell's
    interpolation wins there, so that its values run on, without a seam, from its inside to its
    sides. A gentle curved field (within the strict rule's tolerance: every uniform cell is
    filled at once) makes the two interpolations differ."""
    rows, cols = 40, 40
    objects = np.zeros((rows, cols), int)
    objects[17:19, 19:21] = 1  # below the side on row 16 of the uniform cell rows 8-16, cols 16-24
    g = _plane_image(rows, cols, objects)
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = 50.0 + 0.3 * np.cos(2 * np.pi * c / 16) + 0.3 * np.cos(2 * np.pi * r / 16)
    values, done, _ = _run(g, rows, field)
    computed = np.zeros(rows * cols, bool)
    computed[done] = True
    uniform, edges = geometric_leaves(g, initial_cells(rows, cols, 8), RULES["strict"][0])

    def cover(cells):  # (cells, pixels) bool: the pixels of each cell, sides included
        return ((r[None] >= cells.r0[:, None]) & (r[None] <= cells.r1[:, None])
                & (c[None] >= cells.c0[:, None]) & (c[None] <= cells.c1[:, None]))

    in_uniform, in_edge = cover(uniform), cover(edges).any(axis=0)
    # pixels of one uniform cell that only edge cells share (two uniform cells of different
    # sizes may meet on a side too; then the later one's interpolation stands)
    side = in_edge & (in_uniform.sum(axis=0) == 1) & ~computed
    shared = 0
    for k in np.nonzero(in_uniform[:, side].any(axis=1))[0]:
        pix = np.nonzero(in_uniform[k] & side)[0]
        r0, c0, r1, c1 = uniform.r0[k], uniform.c0[k], uniform.r1[k], uniform.c1[k]
        ty, tx = (r[pix] - r0) / (r1 - r0), (c[pix] - c0) / (c1 - c0)
        f = field[[r0 * cols + c0, r0 * cols + c1, r1 * cols + c0, r1 * cols + c1]]
        bilinear = (1 - ty) * (1 - tx) * f[0] + (1 - ty) * tx * f[1] + ty * (1 - tx) * f[2] + ty * tx * f[3]
        assert np.allclose(values[pix], bilinear, rtol=0, atol=1e-9)
        shared += len(pix)
    assert shared >= 2  # (the case is there: side pixels that both kinds of cell interpolate)


@pytest.mark.parametrize("lattice", [2, 3])
def test_a_lattice_computes_only_its_own_pixels_where_the_field_is_smooth(lattice):
    """point_lattice: on a plane with a linear field (rows and columns not multiples of the
    lattice, so that the last ones lie past the last lattice row and column), only lattice
    pixels are computed, and every pixel between is interpolated exactly."""
    rows, cols = 34, 47
    g = _plane_image(rows, cols)
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = 20.0 + 0.3 * r + 0.2 * c
    values, done, counts = _run(g, rows, field, lattice=lattice)
    assert np.allclose(values, field, rtol=1e-12)
    dr, dc = np.divmod(done, cols)
    assert np.all(dr % lattice == 0) and np.all(dc % lattice == 0)
    assert counts["sky_points_between_lattice"] == 0
    assert counts["sky_points"] == len(done) and counts["interpolated_points"] == rows * cols - len(done)
    plain, _, _ = _run(g, rows, field)
    assert np.allclose(plain, field, rtol=1e-12)


@pytest.mark.parametrize("rows, cols, lattice", [(2, 5, 2), (4, 9, 4), (7, 3, 3), (1, 9, 2)])
def test_a_lattice_of_one_row_or_column_extrapolates_nothing(rows, cols, lattice):
    """An image at most `lattice` pixels tall or wide has one lattice row or column: the pixels
    past it have nothing to extrapolate from, so they are computed, or (on a lattice of 2) lie
    between two computed ones along the row, never copied (exact)."""
    g = _plane_image(rows, cols)
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = 20.0 + 0.3 * r + 0.2 * c
    values, done, counts = _run(g, rows, field, lattice=lattice)
    assert np.allclose(values, field, rtol=1e-12)
    assert counts["sky_points"] == len(done) and counts["interpolated_points"] == rows * cols - len(done)


def _stripe_and_ramp():
    """(rows, cols, PixelGeometry, objects (rows, cols)): a 40 x 40 ground with a one-pixel
    stripe of another object on column 31 (odd: between lattice columns) and a ramp rising from
    column 9 to 19 at 30 deg (the contact: columns 8 and 9)."""
    rows, cols = 40, 40
    objects = np.zeros((rows, cols), int)
    objects[:, 31] = 2
    objects[:, 9:20] = 1
    slope = np.radians(30.0)
    normals = np.zeros((rows, cols, 3))
    normals[..., 2] = 1.0
    normals[:, 9:20] = [-np.sin(slope), 0.0, np.cos(slope)]
    g = _plane_image(rows, cols, objects, normals)
    c = np.arange(rows * cols) % cols
    g.position[:, 2] = np.where((c >= 9) & (c < 20), np.tan(slope) * (c - 8.5), 0.0)
    g.position[objects.ravel() == 2, 2] = 0.0
    return rows, cols, g, objects


def test_a_lattice_computes_what_it_cannot_see():
    """point_lattice 2: a stripe of another object one pixel wide between lattice columns (no
    lattice pixel on its surface) and a ramp's foot between lattice columns (contact pixels
    with their surface on one side only): their pixels on lattice rows are computed, those
    between lie between two of them along the stripe and the contact and take their mean, all
    exact on fields linear along them; a dip along a row between lattice rows, with no edge to
    show it, is missed (the documented blind spot)."""
    rows, cols, g, objects = _stripe_and_ramp()
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = np.where(objects.ravel() == 1, 60.0 - 0.1 * r, 30.0 + 0.05 * c)
    field = np.where(objects.ravel() == 2, 10.0 + 0.1 * r, field)
    field = np.where((objects.ravel() == 0) & (c >= 20) & (r == 25), 24.0, field)
    values, done, counts = _run(g, rows, field, lattice=2)
    computed = np.zeros(rows * cols, bool)
    computed[done] = True
    grid = computed.reshape(rows, cols)
    # (column 8, a lattice column, runs along the contact; the last row has no row below it)
    for column in (31, 9):
        assert grid[0::2, column].all() and not grid[1:-1:2, column].any() and grid[-1, column]
    assert counts["between_lattice_from_neighbours"] == 2 * (rows // 2 - 1)
    exact = (r != 25) | (c < 20)
    assert np.allclose(values[exact], field[exact], rtol=1e-12)
    # the blind spot: a dip between lattice rows 24 and 26, which agree
    ground = np.r_[21:31, 32:cols]  # (column 31 is the stripe)
    assert not grid[25, ground].any() and np.allclose(values.reshape(rows, cols)[25, ground], 30.0 + 0.05 * ground)
    assert counts["sky_points_between_lattice"] >= 2 * (rows // 2 + 1)
    assert counts["sky_points"] == len(done) and counts["interpolated_points"] == rows * cols - len(done)


@pytest.mark.parametrize("ground_slope", [1.0, 0.0])
def test_a_pixel_between_is_computed_unless_it_lies_between_two_of_its_surface_that_agree(ground_slope):
    """point_lattice 2, a stripe one pixel wide between lattice columns, broken by another
    object on a lattice row: the stripe's pixels next to the break have a neighbour of another
    surface above or below them, and the pixel whose neighbours along the stripe differ by more
    than the rule's tolerance (10 against 40) is computed, in the coarse image's second call
    (a steep ground's refinement; on a flat ground, which needs none, in a call of its own); the
    others take their neighbours' mean (exact on the stripe's linear stretches)."""
    rows, cols = 24, 24
    objects = np.zeros((rows, cols), int)
    objects[:, 11] = 2
    objects[12, 11] = 3
    g = _plane_image(rows, cols, objects)
    r, c = np.divmod(np.arange(rows * cols), cols)
    stripe = (objects.ravel() == 2)
    field = np.where(stripe, np.where(r < 6, 10.0, 40.0 + 0.1 * r), 50.0 + ground_slope * c)
    field = np.where(objects.ravel() == 3, 5.0, field)
    calls = []
    values, done, counts = _run(g, rows, field, lattice=2, calls=calls)
    grid = np.zeros(rows * cols, bool)
    grid[done] = True
    grid = grid.reshape(rows, cols)
    assert grid[11:14, 11].all()  # the break and the stripe's pixels on either side of it
    assert grid[5, 11] and 5 * cols + 11 in calls[1] and 5 * cols + 11 not in calls[0]
    assert counts["sky_point_calls"] == len(calls)
    assert len(calls) == 2 and counts["between_lattice_recomputed"] == 1
    if ground_slope == 0:  # (the ground's cells need no second call: the judged pixel gets its own)
        assert calls[1].tolist() == [5 * cols + 11]
    else:  # (it rides along with the ground's refinement)
        assert len(calls[1]) > 1
    between_rows = [k for k in range(1, rows - 1, 2) if k not in (5, 11, 13)]
    assert not grid[between_rows, 11].any()
    assert counts["between_lattice_from_neighbours"] == len(between_rows)
    assert np.allclose(values, field, rtol=1e-12)
    assert counts["sky_points"] == len(done) == sum(len(k) for k in calls)


def test_points_known_from_the_g_buffer_alone_ride_along_with_the_first_calls():
    """Each call of the passes waits for its first batch's candidate lists, so the points
    whose need follows from the G-buffer alone join a call that is made anyway: the pixels
    between lattice pixels that are computed join the coarse image's first call, and the edge
    cells' computed pixels the first level's probes (the call after the first). The stripe and
    ramp of the test above, on a field that also needs refining: a call per level and no more."""
    rows, cols, g, objects = _stripe_and_ramp()
    r, c = np.divmod(np.arange(rows * cols), cols)
    # a kinked dip on the ground beside the stripe: refined in several levels, and the edge
    # cells around the stripe see their ground corners disagree
    field = np.where(objects.ravel() == 1, 60.0 - 0.1 * r, 50.0 - 30.0 * np.exp(-np.abs(c - 29.3) / 3.0))
    field = np.where(objects.ravel() == 2, 10.0, field)
    for lattice in (None, 2):
        calls = []
        values, done, counts = _run(g, rows, field, lattice=lattice, calls=calls)
        assert counts["sky_point_calls"] == len(calls)
        if lattice:
            off = done[(done // cols % lattice != 0) | (done % cols % lattice != 0)]
            assert len(off) == counts["sky_points_between_lattice"] > 0
            assert counts["between_lattice_recomputed"] == 0  # (none judged and then computed here)
            assert np.isin(off, calls[0]).all()
        else:
            # the calls: the first, then one per level of refinement, none for the edge cells alone
            assert counts["sky_points_at_edges"] > 0
            _, edges = geometric_leaves(g, initial_cells(rows, cols, 8), RULES["strict"][0])
            in_edge_cells = _pixels(edges, cols)
            assert all(not set(k.tolist()) <= in_edge_cells for k in calls[1:])
        first_only = counts["sky_points_first"] + (counts.get("sky_points_between_lattice", 0) if lattice else 0)
        assert len(calls[0]) == first_only
        assert len(calls[1]) >= counts["sky_points_at_edges"]
        assert sum(len(k) for k in calls) == counts["sky_points"] == len(done)


def test_a_convex_edge_is_no_contact():
    """A flat roof meeting a slope that falls away from it (an eave): neither surface hides the
    other's sky, so the edge costs no contact points."""
    rows, cols = 24, 24
    objects = np.zeros((rows, cols), int)
    objects[:, 9:] = 1
    slope = np.radians(30.0)
    normals = np.zeros((rows, cols, 3))
    normals[..., 2] = 1.0
    normals[:, 9:] = [np.sin(slope), 0.0, np.cos(slope)]
    g = _plane_image(rows, cols, objects, normals)
    c = np.arange(rows * cols) % cols
    g.position[:, 2] = np.where(c >= 9, -np.tan(slope) * (c - 8.5), 0.0)
    contact, guarded = g.edges(RULES["strict"][0])
    assert not contact.any() and not guarded.any()


def test_a_surface_border_is_never_extrapolated():
    """Ground that darkens toward a wall no pixel shows (the border is a depth jump, not a
    contact): the pixels next to the border are computed, not copied from one side."""
    rows, cols = 24, 24
    objects = np.zeros((rows, cols), int)
    objects[:, 12:] = 1  # the border falls between lattice columns (11 odd)
    g = _plane_image(rows, cols, objects)
    g.position[objects.ravel() == 1, 2] = 50.0  # far above: a roof in front, no contact
    g.depth[objects.ravel() == 1] = 50.0
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = np.where(c <= 11, 60.0 - 40.0 * np.exp(-(11.5 - c) / 0.8), 80.0)
    values, done, counts = _run(g, rows, field)
    assert counts["contact_points"] == 0
    assert np.allclose(values.reshape(rows, cols)[:, 11], field.reshape(rows, cols)[:, 11])
    rel = np.abs(values - field) / field
    assert rel.max() < 0.2


def test_a_cell_on_a_border_must_be_flat_not_just_linear_at_its_probes():
    """Skylight that bends between the probes of a cell next to a border (values 40, 26, 12
    at the probes, 14 between the last two): the cell is split until the bend is computed."""
    rows, cols = 17, 24
    objects = np.zeros((rows, cols), int)
    objects[:, 13:] = 1
    g = _plane_image(rows, cols, objects)
    g.position[objects.ravel() == 1, 2] = 50.0
    g.depth[objects.ravel() == 1] = 50.0
    c = np.arange(rows * cols) % cols
    field = np.where(c <= 10, 40.0 - 7.0 * (c - 8), np.where(c == 11, 14.0, 12.0)).astype(float)
    field = np.where(c < 8, 40.0, field)
    field[objects.ravel() == 1] = 80.0
    values, _, _ = _run(g, rows, field)
    assert np.allclose(values, field, rtol=1e-12)


def test_creases_use_each_pixels_own_normal():
    """Faceted terrain (normals 8 deg apart, within the strict rule): the ratio to the open sky
    is what is interpolated, so a constant ratio gives each pixel its own normal's value."""
    rows, cols = 33, 33
    tilt = np.radians(np.where(np.arange(cols) % 4 < 2, 2.0, -6.0))
    normals = np.zeros((rows, cols, 3))
    normals[..., 0] = np.sin(tilt)[None]
    normals[..., 2] = np.cos(tilt)[None]
    g = _plane_image(rows, cols, normals=normals)
    open_values = 100.0 * (1.0 + normals.reshape(-1, 3)[:, 0:1].repeat(3, axis=1))  # a stand-in for eq. 1 unoccluded

    def sky(points):
        return 0.7 * open_values[points]

    values, counts = adaptive_skylight(g, rows, 8, "strict", sky, open_values, np.full(3, 1.0))
    assert np.allclose(values, 0.7 * open_values, rtol=1e-12)
    assert counts["sky_points"] < rows * cols / 4


def test_background_pixels_get_nothing_and_results_follow_point_order():
    rows, cols = 20, 30
    g = _plane_image(rows, cols)
    hole = (np.arange(rows * cols) % cols > 10) & (np.arange(rows * cols) // cols < 6)
    g.point[:] = -1
    g.point[~hole] = np.random.default_rng(3).permutation((~hole).sum())  # points in another order
    field_by_point = np.zeros((~hole).sum())
    r, c = np.divmod(np.arange(rows * cols), cols)
    field_by_point[g.point[~hole]] = (30.0 + r + c)[~hole]
    values, done, _ = _run(g, rows, field_by_point)
    assert len(values) == (~hole).sum()
    assert np.allclose(values, field_by_point, rtol=1e-12)


def test_rules_are_ordered_by_accuracy():
    assert RULES["strict"][0] < RULES["loose"][0] and RULES["strict"][1] < RULES["loose"][1]


def test_edges_of_a_one_column_image():
    """A step that touches and rises (a wall's foot) in a 1-column image is a contact, as in
    its 1-row transpose."""
    for rows, cols in ((10, 1), (1, 10)):
        g = _plane_image(rows, cols)
        step = np.arange(rows * cols) >= 5
        g.obj[step] = 1
        g.position[step, 2] = 0.5
        contact, _ = g.edges(RULES["strict"][0])
        assert contact[4], (rows, cols)


@pytest.mark.gl
@pytest.mark.parametrize("lattice, rms, worst, share", [(1, 0.01, 0.2, 0.6), (2, 0.01, 0.25, 0.15)])
def test_adaptive_render_against_every_pixel(gl, lattice, rms, worst, share):
    """A building on the ground: the sun is computed at every pixel (bit for bit the dense
    render's), and the skylight is within 1% RMS of every pixel computed (no pixel off by a
    fifth), with fewer skylight points; on a lattice of 2 (the draft preset's) also within 1%
    RMS (no pixel off by a quarter), with fewer still (measured with the skylight's own
    tolerance: 18% and 10% of the points, 0.22% and 0.57% RMS, worst 1.9% and 15%). With the
    tolerance a share of what each pixel shows (E_sky + E_sun, the default), fewer points again
    (measured: 13% and 8%), the total within 1% RMS, E_sky still within 1% RMS (0.49%, 0.62%)."""
    cfg = {"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T10:00:00+09:00"},
           "atmosphere": {"P": 0.75},
           "object": [{"primitive": "plane", "size": [80, 80]}, {"primitive": "box", "size": [6, 6, 8], "translate": [0, 0, 4]},
                      {"primitive": "box", "size": [6, 6, 8], "translate": [0, 0, 10], "rotate_deg": [20, 0, 0]}]}
    scene = build_scene(cfg, Path("/tmp/adaptive.toml"))
    cam = Camera.from_config({"position": [-30.0, -40.0, 20.0], "look_at": [0, 0, 2.0], "width": 64, "height": 48})
    dense = render(gl, scene, cam, BoxSettings(), RenderOptions(small_node=False))
    points = {}
    for basis in ("sky", "total"):
        adaptive = render(gl, scene, cam, BoxSettings(), RenderOptions(small_node=False, point_stride=8,
                                                                       point_lattice=lattice, interpolation_basis=basis))
        c = adaptive.stats["counts"]
        points[basis] = c["sky_points"]
        assert 0 < c["sky_points"] < share * c["points"]
        assert np.array_equal(adaptive.sun_fraction, dense.sun_fraction)
        assert np.array_equal(adaptive.E_sun, dense.E_sun)
        seen = dense.E_sky > 0
        rel = np.abs(adaptive.E_sky - dense.E_sky)[seen] / dense.E_sky[seen]
        assert np.sqrt(np.mean(rel ** 2)) < rms and rel.max() < worst
        total = dense.E_sky + dense.E_sun
        rel_total = np.abs(adaptive.E_sky + adaptive.E_sun - total)[seen] / total[seen]
        assert np.sqrt(np.mean(rel_total ** 2)) < rms and rel_total.max() < worst
    assert points["total"] < points["sky"]


def test_closed_points_are_never_interpolated_with_lit_ones():
    """A receiver grid's enclosed receivers (no sky at all) beside faintly lit ones (below the
    floor, where spreads are not refined): with closed_apart no value mixes the two, so exactly
    the closed points are 0 (the inside test needs them so), and none of the lit ones."""
    rows, cols = 33, 33
    g = _plane_image(rows, cols)
    r, c = np.divmod(np.arange(rows * cols), cols)
    field = np.where((r >= 5) & (r <= 13) & (c >= 5) & (c <= 13), 0.0, 0.01 + 0.0002 * c)  # spreads under the floor
    mixed, _, _ = _run(g, rows, field)
    assert ((mixed == 0) != (field == 0)).any()  # the floor lets a cell's corners mix the two
    computed = []

    def sky(points):
        computed.append(points)
        return np.repeat(field[points][:, None], 3, axis=1)

    open_values = np.full((rows * cols, 3), 100.0)
    values, _ = adaptive_skylight(g, rows, 8, "strict", sky, open_values, np.full(3, 1.0), closed_apart=True)
    assert np.array_equal(values[:, 0] == 0, field == 0)
    assert len(np.concatenate(computed)) < rows * cols / 2
