"""The sun-facing box's cosine weights for receivers whose plane cuts its elements (issue: sky
bias), against the closed form of a tilted plane under a uniform sky (GL-free)."""
from pathlib import Path

import numpy as np
import pytest

from lumiscape.box.illuminance import open_sky_irradiance
from lumiscape.box.parallelepiped import SEEN_COSINE, BoxSettings
from lumiscape.render.pipeline import moment_illumination
from lumiscape.scene.loader import build_scene


@pytest.fixture(scope="module")
def uniform_box():
    scene = build_scene({"site": {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"},
                         "atmosphere": {"model": "uniform", "zenith_radiance": 1.0}, "object": []},
                        Path("/tmp/uniform.toml"))
    return moment_illumination(scene, BoxSettings()).box


def _tilted_normals(rng, n=60):
    beta = np.radians(np.r_[np.linspace(0.0, 90.0, 19), rng.uniform(0.0, 90.0, n - 19)])
    az = np.r_[np.zeros(19), rng.uniform(0.0, 2 * np.pi, n - 19)]
    normals = np.column_stack([np.sin(beta) * np.sin(az), np.sin(beta) * np.cos(az), np.cos(beta)])
    return normals, beta


def test_open_tilted_receivers_get_the_sky_of_their_front_half_space(uniform_box, rng):
    # Under a uniform sky of radiance 1 with a dark ground, a plane of tilt beta receives
    # pi (1 + cos beta) / 2. The elements that the plane cuts must count their front part (to
    # the sub-cell), not their net moment n . G, whose part behind the plane is negative, nor
    # only those whose centre lies in front: either made every tilted receiver dark.
    box = uniform_box
    normals, beta = _tilted_normals(rng)
    exact = np.pi * (1 + np.cos(beta)) / 2
    error = open_sky_irradiance(box, normals).sum(axis=1) / exact - 1
    # the net moments of the elements whose centre lies in front, as eq. 1 had them, here on their own
    net = np.maximum(np.einsum("pk,eck->pec", normals, box.G), 0.0)
    seen = normals @ box.direction.T > SEEN_COSINE
    error_net = (net * seen[:, :, None]).sum(axis=(1, 2)) / exact - 1
    assert error[0] == pytest.approx(0.0, abs=1e-12)  # horizontal: the box's faces clip at the horizon
    assert abs(error.mean()) < 3e-4 and np.abs(error).max() < 5e-4
    assert abs(error.mean()) < 0.2 * abs(error_net.mean())
    assert (error >= error_net - 1e-12).all()  # a cut element's front part gives at least its net moment


def test_cut_elements_are_found_by_their_sub_cells(uniform_box):
    # the weights of a cut element (sub-cells on both sides of the plane) are its front
    # sub-cells' light; the others keep max(0, n . G)
    box = uniform_box
    n = np.array([[0.3, -0.5, 0.81]])
    n /= np.linalg.norm(n)
    w = box.cosine_weights(n)[0]
    whole = np.maximum(box.G @ n[0], 0.0)
    sub = np.einsum("k,esck->esc", n[0], box.subcell_G)
    cut = (sub < 0).any(axis=(1, 2)) & (sub > 0).any(axis=(1, 2))
    assert 5 < cut.sum() < 0.3 * len(box.C)
    assert np.allclose(w[~cut], whole[~cut], rtol=1e-12, atol=0)
    assert np.allclose(w[cut], np.maximum(sub[cut], 0.0).sum(axis=1), rtol=1e-12, atol=0)
    assert (w[cut] > whole[cut]).all()
