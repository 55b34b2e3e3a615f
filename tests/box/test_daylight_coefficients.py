"""Daylight coefficients (issue: annual studies): the fixed box's exact cosine weights against
closed forms (GL-free)."""
import numpy as np
import pytest

from lumiscape.box.daylight_coefficients import cosine_weights, fixed_box
from lumiscape.box.parallelepiped import BoxSettings

#: CIE overcast sky (Moon & Spencer), L = Lz (1 + 2 sin(altitude)) / 3: vertical / horizontal
#: illuminance of the open sky, (pi/2 + 4/3) / (7 pi / 3) (integrated by hand: 39.618%).
OPEN_VSC = (np.pi / 2 + 4.0 / 3.0) / (7.0 * np.pi / 3.0)


@pytest.fixture(scope="module")
def elements():
    return fixed_box(BoxSettings())


def test_cosine_weights_give_the_sky_view_of_any_tilted_plane(elements, rng):
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[:4] = [[0, 0, 1.0], [0, -1.0, 0], [0.6, -0.8, 0], [0, 0, -1.0]]
    W = cosine_weights(elements, normals)
    tilt = np.arccos(np.clip(normals[:, 2], -1, 1))
    # the sky hemisphere seen by a plane of tilt beta: pi (1 + cos beta) / 2, exactly
    assert np.allclose(W.sum(1), np.pi * (1 + np.cos(tilt)) / 2, rtol=0, atol=1e-12)
    assert (W >= 0).all()
    # a zero normal: no plane, every element's whole solid angle (the upper hemisphere)
    assert cosine_weights(elements, np.zeros((1, 3))).sum() == pytest.approx(2 * np.pi)


def test_a_plane_through_elements_is_weighted_by_their_front_part_only(elements):
    # a normal that cuts many elements (no face is parallel to it): each cut element weighs
    # less than its whole cosine moment would, and the sum stays exact
    n = np.array([[0.3, -0.5, 0.81]])
    n /= np.linalg.norm(n)
    W = cosine_weights(elements, n)[0]
    whole = np.maximum(elements.moment.sum(1) @ n[0], 0)
    cut = np.abs(W - whole) > 1e-12
    assert 10 < cut.sum() < 0.3 * elements.n_elements
    assert (W[cut] > whole[cut] - 1e-12).all()  # max(0, n.M) of a cut element loses its behind part's negative share


@pytest.mark.parametrize("normal", [[0, -1.0, 0], [1.0, 0, 0], [0.6, -0.8, 0], [-0.28, 0.96, 0]])
def test_vertical_sky_component_of_an_open_window_is_39_6_percent(elements, normal):
    overcast = 1.0 + 2.0 * elements.direction[..., 2]
    window = cosine_weights(elements, np.array([normal]), overcast)[0].sum()
    ground = cosine_weights(elements, np.array([[0, 0, 1.0]]), overcast)[0].sum()
    assert 100 * window / ground == pytest.approx(100 * OPEN_VSC, abs=0.02)


def test_mean_radiance_is_the_solid_angle_mean_over_the_open_subcells(elements, rng):
    """Each element's mean radiance from its open sub-cells' radiances is the solid-angle
    weighted mean over all its sub-cells (those below the horizon weigh 0): computed here
    element by element; an element with no sky gives 0, and a uniform sky gives itself."""
    open_ = elements.open_subcells
    assert 0 < open_.sum() < open_.size  # half of the fixed box lies below the horizon
    rad = rng.uniform(0.5, 2.0, (3, int(open_.sum())))
    got = elements.mean_radiance(rad)
    full = np.zeros((3, open_.size))
    full[:, open_] = rad
    full = full.reshape(3, *elements.omega.shape)
    for e in rng.choice(elements.n_elements, 200, replace=False):
        w = elements.omega[e]
        want = (full[:, e] * w).sum(axis=1) / w.sum() if w.sum() > 0 else np.zeros(3)
        np.testing.assert_allclose(got[:, e], want, rtol=1e-12, atol=0)
    no_sky = elements.omega.sum(axis=1) == 0
    assert no_sky.any() and np.all(got[:, no_sky] == 0)
    uniform = elements.mean_radiance(np.full((1, int(open_.sum())), 1.7))
    np.testing.assert_allclose(uniform[0, ~no_sky], 1.7, rtol=1e-12)
