"""Potential of mean force and the pressure parts of P2 Eqs. 16-22."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.riser import potential as pm


def test_potential_and_force_analytic():
    r = np.linspace(0.5, 3.0, 251)
    lam = 0.7
    g = np.exp(-lam * (r - 1.0) ** 2) + 0.5  # any positive g
    w = np.asarray(pm.potential_of_mean_force(g, theta=2.0))
    np.testing.assert_allclose(w, -2.0 * np.log(g))
    F = pm.mean_force(r, g)
    exact = np.gradient(np.log(g), r)  # interior: central differences of ln g
    dlng = (-2 * lam * (r - 1) * np.exp(-lam * (r - 1) ** 2)) / g
    np.testing.assert_allclose(F[1:-1], exact[1:-1])
    np.testing.assert_allclose(F[1:-1], dlng[1:-1], atol=2e-4)


def test_potential_safe_where_g_is_zero():
    w = pm.potential_of_mean_force(jnp.array([0.0, 1.0, np.e]))
    assert np.isinf(w[0]) and w[1] == 0 and w[2] == pytest.approx(-1)
    grad = jax.grad(lambda g: pm.potential_of_mean_force(g).sum())(jnp.array([0.0, 2.0]))
    assert np.all(np.isfinite(grad)) and grad[1] == pytest.approx(-0.5)


def test_eq18_power_law_recovers_p2_fit():
    """Contact values made from P2's Eq. 18 fit: P_col/(ρεθ) = 9.33 ε^1.22."""
    n = 1.22
    alpha = 9.33 / n
    eps = np.array([0.02, 0.05, 0.1, 0.15, 0.2])
    g_contact = np.exp(alpha * eps**n)
    a_fit, n_fit = pm.fit_contact_power_law(eps, g_contact)
    assert a_fit * n_fit == pytest.approx(9.33, rel=1e-10)
    assert n_fit == pytest.approx(1.22, rel=1e-10)
    col = np.asarray(pm.collisional_compressibility(eps, a_fit, n_fit))
    np.testing.assert_allclose(col, 9.33 * eps**1.22, rtol=1e-10)


def test_eq18_hard_sphere_limit():
    """For g(d, ε) = CS, −ε d(W/θ)/dε = ε d ln g0/dε: compare with the fit-free derivative."""
    eps = np.linspace(0.02, 0.1, 6)
    g = (1 - eps / 2) / (1 - eps) ** 3
    exact = eps * (-0.5 / (1 - eps / 2) + 3 / (1 - eps))
    alpha, n = pm.fit_contact_power_law(eps, g)
    col = np.asarray(pm.collisional_compressibility(eps, alpha, n))
    np.testing.assert_allclose(col, exact, rtol=0.05)  # a power law fits CS to 4 % here


def test_barrier_fit_gives_p2_cohesive_coefficients():
    eps = np.linspace(0.02, 0.25, 8)
    w = 0.1 + 0.73 * eps + 8.957 / 2 * eps**2  # W(r0)/θ from P2 Eq. 22's cohesive part
    a, b, c = pm.fit_barrier_quadratic(eps, w)
    assert (a, b, c) == pytest.approx((0.73, 8.957, 0.1), rel=1e-9)
    # P2 conclusions: about 70 % of the ideal pressure at ε = 0.25
    assert -float(pm.cohesive_compressibility(0.25, a, b)) == pytest.approx(0.742, abs=1e-3)


def test_eq20_equals_eq21_at_constant_theta():
    rho_s, theta, eps = 1768.0, 1.5, 0.2
    a, b = 0.73, 8.957

    def W(e):  # W(r0, ε) at constant θ, m²/s²
        return theta * (a * e + 0.5 * b * e**2)

    p_coh = float(pm.cohesive_pressure(eps, jax.grad(W)(eps), rho_s))
    assert p_coh == pytest.approx(rho_s * eps * theta * float(pm.cohesive_compressibility(eps, a, b)))


def test_image_series_and_contact_barrier():
    r = np.linspace(0.05, 3.0, 60)
    g = 1 + 0.8 * np.exp(-((r - 1) ** 2) / 0.02) - 0.3 * np.exp(-((r - 1.5) ** 2) / 0.05)
    info = pm.contact_and_barrier(r, g, d_mean=1.0)
    assert info["r_contact"] == pytest.approx(1.0, abs=0.03)
    assert info["r0"] == pytest.approx(1.5, abs=0.1) and info["g_r0"] < 1
    assert info["W_over_theta_r0"] > 0  # FCC: positive structural barrier (P2)
    eps = np.array([0.05, 0.1, 0.15, 0.2])
    out = pm.analyse_image_series(eps, np.full(4, 1.2), np.exp(2 * eps**1.1),
                                  np.exp(-(0.73 * eps + 4.4785 * eps**2)))
    assert out["n"] == pytest.approx(1.1) and out["b"] == pytest.approx(8.957)
    np.testing.assert_allclose(out["W_r0"], 1.2 * (0.73 * eps + 4.4785 * eps**2))
