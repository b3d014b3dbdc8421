"""Bumpy-wall ratios (docs/physics.md §6.1): pinned values, limits, identities, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, stats

from gasgrain.walls import (
    bump_contact_angle,
    bumpy_wall_ratios,
    dissipation_coefficient,
    slip_coefficient,
)

from ._helpers import bumpy, bumpy_grads


E_W = 0.85
TH_HALF = float(np.arcsin(0.75))  # d_w = d, s = 0.5 d
THETAS = [np.pi / 6, TH_HALF, np.pi / 2]


def ratios(xi, e_w, theta_b, mu_w, beta0_w, friction=False, large_slip=True):
    return bumpy(xi, e_w, theta_b, mu_w, beta0_w, friction=friction, large_slip=large_slip)


# ---------------------------------------------------------------- geometry and pinned values
@pytest.mark.parametrize(
    "gap, theta, F",
    [(0.0, np.pi / 6, 0.1812), (0.5, 0.848, 0.4693), (1.0, np.pi / 2, np.pi / 2)],
)
def test_contact_angle_and_F_pinned(gap, theta, F):
    """docs/physics.md §6.1: theta_b and F for d_w = d at s = 0, 0.5 d, d."""
    th = bump_contact_angle(1.0, gap, 1.0)
    assert float(th) == pytest.approx(theta, abs=5e-4)
    assert float(slip_coefficient(th)) == pytest.approx(F, abs=5e-5)


def test_contact_angle_clip_and_scaling():
    assert float(bump_contact_angle(1.0, 3.0, 1.0)) == pytest.approx(np.pi / 2)
    # dimensional inputs: only ratios matter
    assert float(bump_contact_angle(2e-3, 1e-3, 2e-3)) == pytest.approx(TH_HALF)
    g = jax.grad(lambda s: bump_contact_angle(1.0, s, 1.0))(0.5)
    assert float(g) == pytest.approx(1.0 / (2.0 * np.cos(TH_HALF)), rel=1e-10)
    # plain numbers take the NumPy path (no eager JAX), arrays the JAX one: the same values
    for gap in (0.0, 0.5, 3.0):
        plain = bump_contact_angle(1.0, gap, 1.0)
        assert isinstance(plain, (float, np.floating, np.ndarray))
        assert float(plain) == float(bump_contact_angle(jnp.asarray(1.0), gap, 1.0))


def test_coefficients_small_angle_branch():
    th = np.array([1e-4, 9.9e-4, 1.01e-3, 0.01])
    # theta - sin(2 theta)/2 summed as its Taylor series: no cancellation in the reference
    k = np.arange(1, 12)[:, None]
    fact = np.array([float(np.prod(np.arange(1, 2 * j + 2))) for j in range(1, 12)])[:, None]
    num = np.sum((-1.0) ** (k + 1) * (2 * th) ** (2 * k + 1) / (2 * fact), axis=0)
    exact = num / np.sin(th)
    np.testing.assert_allclose(slip_coefficient(th), exact, rtol=1e-9)
    np.testing.assert_allclose(dissipation_coefficient(th), th / np.sin(th), rtol=1e-14)
    assert np.isfinite(jax.grad(slip_coefficient)(0.0))
    assert float(dissipation_coefficient(0.0)) == 1.0


# ------------------------------------------------------------ small slip (docs/physics.md §6.1)
@pytest.mark.parametrize("theta_b", THETAS)
def test_small_slip_slope_and_dissipation(theta_b):
    h = 1e-4
    s_p, d0 = ratios(h, E_W, theta_b, 0.0, 0.0)
    s_m, _ = ratios(-h, E_W, theta_b, 0.0, 0.0)
    F = (theta_b - np.sin(theta_b) * np.cos(theta_b)) / np.sin(theta_b)
    slope = (float(s_p) - float(s_m)) / (2 * h)
    assert slope == pytest.approx(np.sqrt(2 / np.pi) * F, rel=1e-7)
    d_exp = (1 - E_W) * np.sqrt(2 / np.pi) * theta_b / np.sin(theta_b)
    assert float(d0) == pytest.approx(d_exp, rel=1e-7)
    # the correction to D is O(xi^2): d(xi) - d(0) ~ xi^2
    _, d1 = ratios(1e-2, E_W, theta_b, 0.0, 0.0)
    _, d2 = ratios(2e-2, E_W, theta_b, 0.0, 0.0)
    assert float(d2 - d0) / float(d1 - d0) == pytest.approx(4.0, rel=1e-3)


def test_linear_mode_is_the_tangent_of_the_full_model():
    xi = np.linspace(-3.0, 3.0, 7)
    for friction in (False, True):
        s_lin, d_lin = ratios(xi, E_W, TH_HALF, 0.3, 0.4, friction=friction, large_slip=False)
        (slope, *_), _ = bumpy_grads(0.0, E_W, TH_HALF, 0.3, 0.4, friction=friction)
        _, d0 = ratios(0.0, E_W, TH_HALF, 0.3, 0.4, friction=friction)
        np.testing.assert_allclose(s_lin, slope * xi, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(d_lin, d0 * np.ones_like(xi), rtol=1e-12)
    s_lin, d_lin = ratios(xi, E_W, TH_HALF, 0.0, 0.0, large_slip=False)
    F = float(slip_coefficient(TH_HALF))
    np.testing.assert_allclose(s_lin, np.sqrt(2 / np.pi) * F * xi, rtol=1e-14)
    # friction changes the slope (the test above is not vacuous)
    s_fr, _ = ratios(1.0, E_W, TH_HALF, 0.3, 0.4, friction=True, large_slip=False)
    assert float(s_fr) > 1.05 * np.sqrt(2 / np.pi) * F


# ---------------------------------------------------------------- symmetry, positivity
@pytest.mark.parametrize("friction", [False, True])
def test_odd_even_positive(friction):
    xi = np.array([0.0, 1e-3, 0.3, 1.0, 3.0, 10.0, 50.0])
    s, d = ratios(xi, E_W, TH_HALF, 0.2, 0.4, friction=friction)
    s_m, d_m = ratios(-xi, E_W, TH_HALF, 0.2, 0.4, friction=friction)
    np.testing.assert_allclose(s_m, -s, rtol=1e-15, atol=0)  # odd and even to round-off
    np.testing.assert_allclose(d_m, d, rtol=1e-15)
    assert s[0] == 0.0
    assert np.all(np.asarray(s[1:]) > 0) and np.all(np.asarray(d) > 0)
    assert np.all(np.diff(np.asarray(s)) > 0)


# ---------------------------------------------------------------- independent integration
def _scipy_frictionless(xi, th, e):
    """Direct quad over psi of the docs/physics.md §6.1 averages (independent of the library)."""
    cdf, pdf = stats.norm.cdf, stats.norm.pdf

    def e2(a):
        return (a * a + 1) * cdf(a) + a * pdf(a)

    def e3(a):
        return (a**3 + 3 * a) * cdf(a) + (a * a + 2) * pdf(a)

    def q(f):
        return integrate.quad(f, -th, th, points=[0.0], limit=200, epsrel=1e-12)[0]

    n = q(lambda p: e2(xi * np.sin(p)) * np.cos(p))
    s = q(lambda p: e2(xi * np.sin(p)) * np.sin(p))
    d = q(lambda p: e3(xi * np.sin(p)))
    return s / n, 0.5 * (1 - e) * d / n


@pytest.mark.parametrize("xi", [0.0, 0.4, 2.5, 12.0, 50.0])
@pytest.mark.parametrize("theta_b", THETAS)
def test_frictionless_against_scipy(xi, theta_b):
    s_ref, d_ref = _scipy_frictionless(xi, theta_b, E_W)
    s, d = ratios(xi, E_W, theta_b, 0.0, 0.0)
    assert float(s) == pytest.approx(s_ref, rel=1e-9, abs=1e-15)
    assert float(d) == pytest.approx(d_ref, rel=1e-9)


def _monte_carlo(xi, th, e, mu, beta0, n=1_500_000, seed=1):
    """Brute-force 3D collision average with explicit impulse vectors (independent code).

    Returns the estimates of S/N, D/N and their standard errors (delta method on batches).
    """
    rng = np.random.default_rng(seed)
    psi = rng.uniform(-th, th, n)
    c = rng.standard_normal((n, 3))
    c[:, 0] += xi
    k = np.stack([-np.sin(psi), np.cos(psi), np.zeros(n)], axis=1)  # bump -> particle
    w = -(c * k).sum(1)
    hit = w > 0
    c, k, w = c[hit], k[hit], w[hit]
    gt = c + w[:, None] * k  # tangential part of the contact velocity (no spin)
    g = np.linalg.norm(gt, axis=1)
    alpha = 2.0 / 7.0 * (1 + beta0)
    mt = np.minimum(alpha * g, mu * (1 + e) * w)
    imp = (1 + e) * w[:, None] * k - (mt / g)[:, None] * gt  # impulse per unit mass
    loss = 0.5 * (1 - e * e) * w * w + mt * g - 1.75 * mt * mt
    rows = np.stack([w * imp[:, 1], -w * imp[:, 0], w * loss], axis=1)  # rate-weighted
    batches = np.array_split(rows, 50)
    means = np.array([b.sum(0) / (n / 50) for b in batches])
    s_b, d_b = means[:, 1] / means[:, 0], means[:, 2] / means[:, 0]
    tot = rows.sum(0)
    return tot[1] / tot[0], tot[2] / tot[0], s_b.std() / np.sqrt(50), d_b.std() / np.sqrt(50)


@pytest.mark.parametrize("xi, mu, beta0", [(2.0, 0.5, 0.4), (0.7, 0.15, -0.3), (6.0, 0.3, 0.9)])
def test_frictional_average_against_monte_carlo(xi, mu, beta0):
    s_mc, d_mc, s_se, d_se = _monte_carlo(xi, TH_HALF, E_W, mu, beta0)
    s, d = ratios(xi, E_W, TH_HALF, mu, beta0, friction=True)
    s0, d0 = ratios(xi, E_W, TH_HALF, mu, beta0, friction=False)
    # friction changes the ratios by much more than the sampling error ...
    assert abs(float(s - s0)) > 10 * s_se and abs(float(d - d0)) > 10 * d_se
    # ... and the quadrature agrees with the brute-force average within it
    assert abs(float(s) - s_mc) < 5 * s_se
    assert abs(float(d) - d_mc) < 5 * d_se


# ---------------------------------------------------------------- friction limits
def test_zero_friction_is_frictionless():
    xi = np.array([0.0, 0.2, 1.5, 8.0, 50.0])
    s0, d0 = ratios(xi, E_W, TH_HALF, 0.0, 0.4)
    for mu in (0.0, 1e-9):
        s, d = ratios(xi, E_W, TH_HALF, mu, 0.4, friction=True)
        np.testing.assert_allclose(s, s0, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(d, d0, rtol=1e-7)
    # beta0 = -1 with any mu: sticking contacts carry no impulse, sliding ones do
    s, d = ratios(xi, E_W, TH_HALF, 0.3, -1.0, friction=True)
    np.testing.assert_allclose(s, s0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d, d0, rtol=1e-12)


def test_friction_tends_to_flat_wall_at_zero_angle():
    from ._helpers import flat

    xi = np.array([0.3, 2.0, 20.0])
    s_f, d_f = flat(xi, E_W, 0.3, 0.4)
    s, d = ratios(xi, E_W, 1e-6, 0.3, 0.4, friction=True)
    np.testing.assert_allclose(s, s_f, rtol=1e-9)
    np.testing.assert_allclose(d, d_f, rtol=1e-9)


# ---------------------------------------------------------------- large slip
def _large_slip_coeffs(th):
    """xi -> inf: S/N = s_inf (1 + c_s/xi^2), D/(N xi) = (1-e)/2 s_inf (1 + c_d/xi^2).

    For psi > 0, E2 = a^2 + 1 and E3 = a^3 + 3a up to exp(-a^2/2); psi < 0 contributes
    exponentially little, and N = sinc(th) (1 + xi^2 sin^2 th / 3)/2 exactly. With
    A1 = int_0^th sin = 1 - c, A3 = int_0^th sin^3 = 2/3 - c + c^3/3, B0 = sin th,
    B2 = sin^3 th / 3: s_inf = A3/B2, c_s = A1/A3 - B0/B2, c_d = 3 A1/A3 - B0/B2.
    """
    c = np.cos(th)
    a1, a3, b0, b2 = 1 - c, 2 / 3 - c + c**3 / 3, np.sin(th), np.sin(th) ** 3 / 3
    return a3 / b2, a1 / a3 - b0 / b2, 3 * a1 / a3 - b0 / b2


@pytest.mark.parametrize("theta_b", THETAS)
def test_large_slip_asymptotics(theta_b):
    s_inf, c_s, c_d = _large_slip_coeffs(theta_b)
    c = np.cos(theta_b)
    assert s_inf == pytest.approx(np.tan(theta_b / 2) * (2 + c) / (1 + c), rel=1e-12)
    # the next term is O(xi^-4): the xi^-2 coefficient is recovered to O(xi^-2)
    for xi, tol in ((25.0, 4e-2), (50.0, 1e-2)):
        s, d = ratios(xi, E_W, theta_b, 0.0, 0.0)
        assert (float(s) / s_inf - 1) * xi**2 == pytest.approx(c_s, rel=tol)
        ratio = float(d) / xi / (0.5 * (1 - E_W) * s_inf) - 1
        assert ratio * xi**2 == pytest.approx(c_d, rel=tol)


def test_large_slip_limit_monotone_in_angle():
    th = np.linspace(0.05, np.pi / 2, 8)
    s, _ = ratios(50.0, E_W, th, 0.0, 0.0)
    assert np.all(np.diff(np.asarray(s)) > 0)
    assert float(s[-1]) == pytest.approx(2.0, rel=2e-3)
    # energy flux into the flow Q = S v - D -> (1 + e)/2 S v > 0 at large slip
    xi = 50.0
    s, d = ratios(xi, E_W, TH_HALF, 0.0, 0.0)
    q = float(s) * xi - float(d)
    assert q / (float(s) * xi) == pytest.approx(0.5 * (1 + E_W), rel=1e-3)


# ---------------------------------------------------------------- gradients
NAMES = ["xi", "e_w", "theta_b", "mu_w", "beta0_w"]


@pytest.mark.parametrize("friction", [False, True])
def test_gradients_vs_central_differences(friction):
    xi = np.array([0.0, 0.8, 7.0, -50.0])
    p0 = [xi, E_W, TH_HALF, 0.2, 0.4]
    g_s, g_d = bumpy_grads(*p0, friction=friction)
    for k, name in enumerate(NAMES if friction else NAMES[:3]):
        h = 1e-5 * np.maximum(1.0, np.abs(np.asarray(p0[k])))
        up = [x + h if i == k else x for i, x in enumerate(p0)]
        dn = [x - h if i == k else x for i, x in enumerate(p0)]
        s_u, d_u = ratios(*up, friction=friction)
        s_d, d_d = ratios(*dn, friction=friction)
        for g, fd in ((g_s[k], (s_u - s_d) / (2 * h)), (g_d[k], (d_u - d_d) / (2 * h))):
            assert np.all(np.isfinite(g))
            np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-8, err_msg=name)


def test_finite_values_and_gradients_at_edges():
    """Values and (forward-mode) derivatives finite at zero / large slip and parameter edges;
    reverse mode at the same edges is in ``test_api``."""
    xi = np.array([-50.0, -1e-12, 0.0, 1e-12, 50.0])
    for e_w, mu, beta0, th in [(1.0, 0.0, -1.0, np.pi / 2), (0.05, 2.0, 1.0, 1e-3),
                               (0.85, 0.0, 0.0, 0.0), (0.5, 0.5, -1.0, TH_HALF)]:
        vals = ratios(xi, e_w, th, mu, beta0, friction=True)
        assert all(np.all(np.isfinite(v)) for v in vals)
        for g in bumpy_grads(xi, e_w, th, mu, beta0, friction=True):
            assert all(np.all(np.isfinite(x)) for x in g)
        (ds_dxi, *_), (dd_dxi, *_) = bumpy_grads(xi, e_w, th, mu, beta0, friction=True)
        assert dd_dxi[2] == 0.0 and ds_dxi[2] >= 0.0  # even / odd at exactly zero slip


# ---------------------------------------------------------------- transforms and shapes
def test_jit_vmap_broadcast_equivalence():
    xi = np.linspace(-5.0, 5.0, 4)
    e = np.array([0.7, 0.95])

    def f(x, ee, friction):
        return bumpy_wall_ratios(x, e_w=ee, theta_b=TH_HALF, mu_w=0.2, beta0_w=0.4,
                                 friction=friction)

    # jit(vmap(vmap(scalar call))) with friction against the padded batched evaluation
    vm = jax.jit(jax.vmap(jax.vmap(lambda x, ee: f(x, ee, True), (None, 0)), (0, None)))(xi, e)
    ref = ratios(xi[:, None], e[None, :], TH_HALF, 0.2, 0.4, friction=True)
    for a, b in zip(vm, ref):
        assert a.shape == (4, 2)
        np.testing.assert_allclose(a, b, rtol=1e-13)
    # broadcasting of array inputs of different ranks, eager vs jit (frictionless: cheap)
    eager = f(jnp.asarray(xi)[:, None], jnp.asarray(e)[None, :], False)
    jitted = jax.jit(lambda x, ee: f(x, ee, False))(xi[:, None], e[None, :])
    ref = ratios(xi[:, None], e[None, :], TH_HALF, 0.2, 0.4)
    for a, b, c in zip(eager, jitted, ref):
        assert a.shape == (4, 2)
        np.testing.assert_allclose(a, b, rtol=1e-13)
        np.testing.assert_allclose(a, c, rtol=1e-13)
    s_scalar, _ = bumpy_wall_ratios(1.0, e_w=0.9, theta_b=0.5)
    assert s_scalar.shape == ()
