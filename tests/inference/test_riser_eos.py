"""EOS fit (P2 Eq. 22, Appendix B errors): recovery, fixed point, gradients, delta method."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.riser.data import REL_ERRORS, eos_dataset
from inference import riser_eos as re_

EPS = np.linspace(0.01, 0.25, 40)  # about P2's number of runs and range (Table 3)
TRUE = {"a": 0.73, "b": 8.957, "intercept": 1.0}


def _theta(eps):  # a Fig. 13-like temperature: rises, peaks near 6 %, falls slowly
    return 2.5 * (eps / 0.06) * np.exp(1 - eps / 0.06) ** 0.5 + 0.3


@pytest.mark.parametrize("g0", ["cs", "bagnold"])
def test_recovers_known_coefficients_with_p2_error_levels(g0):
    data = re_.synthetic_data(EPS, _theta(EPS), g0=g0, seed=11)
    fit = re_.fit_eos(data, g0=g0)
    assert fit.converged
    for k, v in TRUE.items():
        assert abs(fit.values[k] - v) < 3 * fit.stderr[k], (k, fit.values[k], fit.stderr[k])
    assert 0.4 < fit.chi2_per_dof < 1.8
    # with c0 free, 40 runs at P2's error levels leave b uncertain by more than b; holding
    # c0 = 1 (the form of P2 Eq. 22) shrinks that error markedly
    assert fit.stderr["b"] > 8.957
    fixed = re_.fit_eos(data, g0=g0, free=("a", "b"))
    assert fixed.stderr["b"] < 0.75 * fit.stderr["b"]
    assert abs(fixed.values["b"] - 8.957) < 3 * fixed.stderr["b"]


def test_pulls_are_unbiased_and_calibrated():
    pulls = []
    for seed in range(12):
        fit = re_.fit_eos(re_.synthetic_data(EPS, _theta(EPS), seed=100 + seed))
        pulls.append([(fit.values[k] - v) / fit.stderr[k] for k, v in TRUE.items()])
    pulls = np.asarray(pulls)
    assert np.all(np.abs(pulls.mean(0)) < 0.75)  # 2.6 standard errors of a 12-sample mean
    assert np.all((pulls.std(0) > 0.5) & (pulls.std(0) < 1.7))


def test_effective_variance_fixed_point_matches_independent_wls():
    """At convergence the EV fit is the weighted linear LSQ with weights at the solution.

    Weights, bias terms and the collisional term are recomputed here in numpy (f', f'' by
    central differences), independently of the jax code.
    """
    data = re_.synthetic_data(EPS, _theta(EPS), seed=5)
    fit = re_.fit_eos(data, method="effective_variance")
    v = fit.values
    e = data.eps

    def f(x):
        g = (1 - x / 2) / (1 - x) ** 3
        return v["intercept"] + 2 * 1.999 * x * g - v["a"] * x - v["b"] * x**2

    h = 1e-5
    f1 = (f(e + h) - f(e - h)) / (2 * h)
    f2 = (f(e + h) - 2 * f(e) + f(e - h)) / h**2
    re2, rt2, rp2 = REL_ERRORS["eps"] ** 2, REL_ERRORS["theta"] ** 2, REL_ERRORS["P"] ** 2
    s = np.sqrt(f(e) ** 2 * (rp2 + rt2) + (f(e) + e * f1) ** 2 * re2)
    beta = f(e) * (re2 + rt2) - 0.5 * e**2 * f2 * re2
    y = data.P / (1768.0 * e * data.theta)
    coll = 2 * 1.999 * e * (1 - e / 2) / (1 - e) ** 3
    X = np.column_stack([np.ones_like(e), -e, -(e**2)]) / s[:, None]
    sol = np.linalg.lstsq(X, (y - beta - coll) / s, rcond=None)[0]
    np.testing.assert_allclose(sol, [v["intercept"], v["a"], v["b"]], rtol=1e-6, atol=1e-8)
    # and the covariance is (XᵀX)⁻¹ of the same weighted design
    np.testing.assert_allclose(np.linalg.inv(X.T @ X), fit.covariance, rtol=1e-5)


def test_objective_gradient_matches_finite_differences():
    data = re_.synthetic_data(EPS, _theta(EPS), seed=3)
    free = ("intercept", "a", "b", "e", "rho_s")
    fixed = {}
    p = jnp.asarray([0.97, 1.1, 0.8, 0.95, 1.02])  # scaled parameters
    p_w = jnp.asarray([1.0, 0.73, 0.8957, 0.999, 1.0])
    objective = jax.jit(lambda pp: re_.objective(pp, p_w, data, free, fixed))
    grad = np.asarray(jax.jit(jax.grad(objective))(p))
    h = 1e-6
    for i in range(len(free)):
        dp = np.zeros(len(free))
        dp[i] = h
        fd = (objective(p + dp) - objective(p - dp)) / (2 * h)
        assert grad[i] == pytest.approx(float(fd), rel=1e-6, abs=1e-6)
    # the ODR objective too (parameters and latent ln ε*)
    q = jnp.concatenate([p, jnp.log(jnp.asarray(data.eps)) + 0.01])
    obj = jax.jit(lambda qq: jnp.sum(re_.residuals_odr(qq, data, free, fixed) ** 2))
    g = np.asarray(jax.jit(jax.grad(obj))(q))
    for i in (0, 2, 4, 7):
        dq = np.zeros(q.size)
        dq[i] = h
        fd = (obj(q + dq) - obj(q - dq)) / (2 * h)
        assert g[i] == pytest.approx(float(fd), rel=1e-5, abs=1e-5)


def test_delta_method_uncertainties():
    data = re_.synthetic_data(EPS, _theta(EPS), seed=7)
    fit = re_.fit_eos(data)
    C = fit.covariance  # over (intercept, a, b)
    gshare = np.array([0.0, 0.25, 0.0625])
    assert fit.cohesive_share_025["value"] == pytest.approx(
        0.25 * fit.values["a"] + 0.0625 * fit.values["b"])
    assert fit.cohesive_share_025["stderr"] == pytest.approx(np.sqrt(gshare @ C @ gshare))
    assert fit.dilute_limit["stderr"] == pytest.approx(np.sqrt(C[0, 0]))
    # P2's published coefficients: share at 0.25 = 0.742 ("about 70 %")
    assert 0.25 * 0.73 + 0.0625 * 8.957 == pytest.approx(0.742, abs=1e-3)


def test_fixed_intercept_and_optional_e():
    data = re_.synthetic_data(EPS, _theta(EPS), seed=9)
    fit = re_.fit_eos(data, free=("a", "b"))
    assert fit.dilute_limit == {"value": 1.0, "stderr": 0.0}
    fit_e = re_.fit_eos(data, free=("a", "b", "e"))
    assert np.isfinite(fit_e.values["e"]) and fit_e.stderr["e"] > 0


def test_p2_tables_fit_runs_and_is_weakly_determined():
    ds = eos_dataset()
    data = re_.EOSData.from_arrays(ds["eps"], ds["theta"], ds["P"])
    fit = re_.fit_eos(data)
    assert fit.n_points == 5 and fit.dof == 2
    assert np.all(np.isfinite(list(fit.values.values())))
    # P2's claims are consistent with these five runs within their large errors
    assert abs(fit.dilute_limit["value"] - 1) < 2 * fit.dilute_limit["stderr"]
    assert abs(fit.cohesive_share_025["value"] - 0.742) < 2 * fit.cohesive_share_025["stderr"]
    assert re_.chi2_at(data) / 5 < 2.0  # P2's Eq. 22 describes them


def test_input_validation():
    with pytest.raises(ValueError, match="theta"):
        re_.EOSData.from_arrays([0.1, 0.2], [1.0, -1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="lengths"):
        re_.EOSData.from_arrays([0.1, 0.2], [1.0], [1.0, 2.0])
    data = re_.EOSData.from_arrays([0.1, 0.2], [1.0, 1.0], [300.0, 800.0])
    with pytest.raises(ValueError, match="cannot determine"):
        re_.fit_eos(data)
    with pytest.raises(ValueError, match="free"):
        re_.fit_eos(data, free=("a", "c"))
