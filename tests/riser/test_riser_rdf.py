"""Radial distribution: edge correction, lattice peak, P2's 300-particle rule."""

import numpy as np
import pytest

from gasgrain.riser.rdf import contact_peak, first_minimum_after, radial_distribution

W, H = 1.0, 2.0  # a 1:2 window (P2's camera window is 5 mm x 20 mm)


@pytest.fixture(scope="module")
def uniform():
    rng = np.random.default_rng(1)
    n = 3000
    return rng.uniform(0, W, n), rng.uniform(0, H, n)


@pytest.mark.parametrize("method", ["translation", "inner"])
def test_uniform_points_give_one_up_to_a_quarter_window(uniform, method):
    x, y = uniform
    res = radial_distribution(x, y, W, H, r_max=0.25 * W, dr=0.0125, method=method)
    z = (res.g - 1) / res.g_stderr
    assert np.max(np.abs(z)) < 4.0  # each bin within 4 Poisson standard errors
    outer = res.r > 0.15
    assert abs(np.mean(res.g[outer]) - 1) < 0.03


def test_naive_estimator_fails_the_same_test(uniform):
    x, y = uniform
    res = radial_distribution(x, y, W, H, r_max=0.25 * W, dr=0.0125, method="naive")
    outer = res.r > 0.15
    assert np.mean(res.g[outer]) < 0.9  # ≈ 1 − (perimeter/π area) r: edge losses
    assert np.max(np.abs((res.g - 1) / res.g_stderr)) > 10


def test_lattice_peaks_at_its_spacing():
    a, dr = 0.021, 0.002  # a falls at the centre of the bin [0.020, 0.022]
    rng = np.random.default_rng(4)
    xs, ys = np.meshgrid(np.arange(a / 2, W, a), np.arange(a / 2, H, a))
    x = np.clip(xs.ravel() + rng.normal(0, 2e-4, xs.size), 0, W)
    y = np.clip(ys.ravel() + rng.normal(0, 2e-4, xs.size), 0, H)
    res = radial_distribution(x, y, W, H, r_max=0.1, dr=dr)
    r_peak, g_peak, k = contact_peak(res.r, res.g)
    assert abs(r_peak - a) <= dr / 2 + 1e-12
    assert g_peak > 5
    assert np.all(res.g[res.r < 0.8 * a] == 0)  # no pairs closer than the spacing
    r0, g0, _ = first_minimum_after(res.r, res.g, k)
    assert a < r0 < np.sqrt(2) * a and g0 < 1
    # with a mean diameter the peak is searched in [0.5 d, 1.5 d]
    assert contact_peak(res.r, res.g, d_mean=a)[0] == pytest.approx(r_peak)


def test_translation_weights_are_jit_free_numpy_and_symmetric(uniform):
    x, y = uniform
    a = radial_distribution(x, y, W, H, r_max=0.2, dr=0.02)
    b = radial_distribution(W - x, H - y, W, H, r_max=0.2, dr=0.02)  # point reflection
    np.testing.assert_allclose(a.g, b.g, rtol=1e-12)


def test_rules_and_errors(uniform):
    x, y = uniform
    with pytest.raises(ValueError, match="at least 300"):
        radial_distribution(x[:299], y[:299], W, H)
    with pytest.raises(ValueError, match="outside the window"):
        radial_distribution(np.r_[x, 1.5], np.r_[y, 0.5], W, H)
    with pytest.raises(ValueError, match="NaN"):
        radial_distribution(np.r_[x, np.nan], np.r_[y, 0.5], W, H)
    with pytest.raises(ValueError, match="inner region"):
        radial_distribution(x[:400], y[:400], W, H, r_max=0.45, method="inner")
    with pytest.raises(ValueError, match="dr"):
        radial_distribution(x, y, W, H, dr=-1.0)
