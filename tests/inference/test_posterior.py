"""Posterior sampling (NUTS through the steady solve): exact posteriors, coverage, failed solves.

Two problems, each compiled once per module:

- a linear-Gaussian forward model (:mod:`inference.linear_gaussian`) through the very same
  code path (parameters by name, solve with a convergence flag, fit, sampler, counting), whose
  posterior is known in closed form, also truncated where its "solve" is made to fail;
- the 1D dilute cell (16 cells, bump friction off, nu_mean = 0.05, St = 50, as test_fit),
  rdiss_scale alone: the posterior against quadrature of the likelihood on a grid and
  against the Gauss-Newton standard error of the fit.

The dissipation coordinates of :mod:`inference.reparam` are checked three ways: their
log-Jacobian against autodiff and finite differences, the posterior sampled in them against
the exact one (the target must be unchanged), and their weights (a, b) against a model that
depends on a R + b (1 - e) only.
"""

import dataclasses
import json

import numpy as np
import pytest
from scipy import stats

from gasgrain.scenes.couette import model_from_scene, params_from_scene
from gasgrain.scenes.spec import load_scene
from inference import fit as fitmod, linear_gaussian as lg, measured, posterior, reparam


NAMES = ("rdiss_scale", "e")
M = 12
B = np.column_stack([np.linspace(0.5, 1.5, M), np.linspace(1.0, -1.0, M) ** 2]) * 0.05
TRUTH = np.array([0.1, 2.0])  # theta = (ln rdiss_scale, logit e)
SIGMA = 0.005


@pytest.fixture(scope="module")
def base_params():
    return params_from_scene(load_scene("microgravity-cell-dilute", []))


@pytest.fixture(scope="module")
def linear():
    return lg.LinearGaussianModel.make(NAMES, np.full(M, 0.1), B)


def _run_linear(model, params, data, **kw):
    kw = dict(dict(chains=2, draws=300, warmup=150, seed=0, reparam="none"), **kw)
    return posterior.sample(model, params, data, NAMES, backend=lg.LINEAR_BACKEND, **kw)


def _assert_matches_exact(linear, data, res, min_ess):
    """The draws against the exact Gaussian posterior of the linear model: mean and sd of each
    parameter within 4 Monte-Carlo standard errors, r-hat < 1.05, the correlation within 0.1.
    Returns the draws ``(N, 2)``."""
    mean, cov = lg.exact_posterior(linear, data)
    sd = np.sqrt(np.diag(cov))
    th = res.theta.reshape(-1, 2)
    diag = res.diagnostics()
    for k, n in enumerate(NAMES):
        ess = diag[n]["ess_bulk"]
        assert ess > min_ess and diag[n]["rhat"] < 1.05
        assert abs(th[:, k].mean() - mean[k]) < 4 * sd[k] / np.sqrt(ess)
        assert abs(th[:, k].std() / sd[k] - 1) < 4 / np.sqrt(2 * ess)
    assert abs(np.corrcoef(th.T)[0, 1] - cov[0, 1] / (sd[0] * sd[1])) < 0.1
    return th


@pytest.fixture(scope="module")
def linear_run(linear, base_params):
    data = lg.synthetic_data(linear, TRUTH, SIGMA, 1)
    return data, _run_linear(linear, base_params, data, chains=2, draws=500, warmup=200)


def test_linear_gaussian_mean_and_sd_within_monte_carlo_error(linear, linear_run):
    data, res = linear_run
    _assert_matches_exact(linear, data, res, min_ess=300)
    s = res.summary()
    assert s["failed_solves"] == 0 and s["divergences"] == 0
    assert s["forward_solves"] >= res.n_leapfrog.sum()
    json.dumps(s)  # the posterior.json document is plain JSON


def test_coverage_of_the_68_percent_interval_over_20_data_sets(linear, base_params):
    """Binomial(20, 0.68) lies in [9, 18] with probability 0.99."""
    hits = 0
    for seed in range(20):
        data = lg.synthetic_data(linear, TRUTH, SIGMA, 100 + seed)
        res = _run_linear(linear, base_params, data, seed=seed, draws=100, warmup=60)
        lo, hi = np.quantile(res.theta[:, :, 0], [0.16, 0.84])
        hits += lo <= TRUTH[0] <= hi
    assert 9 <= hits <= 18, hits


def test_same_seed_same_draws(linear, base_params):
    data = lg.synthetic_data(linear, TRUTH, SIGMA, 7)
    a = _run_linear(linear, base_params, data, seed=5, draws=50, warmup=50)
    b = _run_linear(linear, base_params, data, seed=5, draws=50, warmup=50)
    c = _run_linear(linear, base_params, data, seed=6, draws=50, warmup=50)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)


def test_failed_solves_are_rejected_and_counted_not_a_crash(linear, base_params):
    """Where the solve fails (theta_0 > 0.12) the log density is -inf: no draw there, no NaN,
    every failure counted, and the draws follow the truncated Gaussian."""
    cut = 0.12
    failing = lg.LinearGaussianModel.make(NAMES, np.full(M, 0.1), B, fail_above=(0, cut))
    data = lg.synthetic_data(linear, TRUTH, SIGMA, 1)
    fit = fitmod.fit_profile(linear, base_params, data, NAMES, backend=lg.LINEAR_BACKEND)
    res = _run_linear(failing, base_params, data, fit=fit, chains=2, draws=400, warmup=150)
    assert res.theta[:, :, 0].max() <= cut
    assert np.all(np.isfinite(res.logdensity))
    assert res.counts["failed_solves"] > 0
    # each failure ends its trajectory as a divergence, and nothing else diverges here
    assert res.counts["failed_solves_sampling"] == int(res.divergent.sum())
    mean, cov = lg.exact_posterior(linear, data)
    s = np.sqrt(cov[0, 0])
    tn = stats.truncnorm(-np.inf, (cut - mean[0]) / s, loc=mean[0], scale=s)
    ess = res.diagnostics()["rdiss_scale"]["ess_bulk"]
    assert abs(res.theta[:, :, 0].mean() - tn.mean()) < 5 * tn.std() / np.sqrt(ess)


def test_priors_parse_and_enter_the_log_density():
    from inference import priors as pr

    p = pr.parse_prior("gas.rdiss_scale=lognormal(0, 0.5)")
    assert (p.name, p.kind, p.a, p.b) == ("rdiss_scale", "lognormal", 0.0, 0.5)
    # lognormal on a log-transformed parameter is normal in theta (Jacobian included)
    th = np.array([[0.3], [-0.7]])
    lp = np.asarray(pr.log_prior((p,), th))
    np.testing.assert_allclose(lp[0] - lp[1], -0.5 * (0.3**2 - 0.7**2) / 0.25, rtol=1e-12)
    # uniform in e is flat in the value: density in logit e is v(1 - v)
    u = pr.parse_prior("e=uniform(0.5, 0.99)")
    x = np.array([[0.5], [2.0]])
    v = 1 / (1 + np.exp(-x[:, 0]))
    lpu = np.asarray(pr.log_prior((u,), x))
    np.testing.assert_allclose(lpu[0] - lpu[1], np.log(v[0] * (1 - v[0]) / (v[1] * (1 - v[1]))))
    assert np.isneginf(np.asarray(pr.log_prior((u,), np.array([[-1.0]]))))[0]
    from inference.parameters import TRANSFORMS

    assert set(TRANSFORMS) <= set(pr.DEFAULT_BOUNDS)  # a default prior for every parameter
    d = pr.default_prior("rdiss_scale")
    assert pr.support(d) == pytest.approx((np.log(1e-2), np.log(1e2)))
    for bad in ("e=gamma(1, 2)", "e=normal(0.9)", "e=uniform(0.5, 1.5)", "e=normal(0.9, -1)",
                "rdiss_scale", "nope=normal(0, 1)"):
        with pytest.raises(ValueError):
            pr.parse_prior(bad)


# ---------------------------------------------------------------- the dissipation coordinates

def _walled(power, names=NAMES):
    """The dissipation map with the walls of the default (box) prior."""
    from inference.priors import priors_for

    return reparam.make_dissipation(names, priors_for(names), 0.3, 2.0, power)


RP = {k: reparam.Reparam("dissipation", 0, 1, np.log(0.3), np.log(2.0), k) for k in (1, 2)}


@pytest.mark.parametrize("power, walls", [(1, False), (2, False), (1, True), (2, True)])
def test_dissipation_coordinates_log_jacobian_against_autodiff_and_differences(power, walls):
    import jax

    rp = _walled(power, NAMES + ("mu_f",)) if walls else RP[power]
    # (ln R, logit e, a third parameter left alone)
    th = np.array([[0.1, 2.0, 0.5], [-4.0, 6.0, -1.0], [3.0, -1.2, 0.0], [-1.0, 0.3, 2.0]])
    phi = np.asarray(rp.from_theta(th))
    np.testing.assert_allclose(np.asarray(rp.to_theta(phi)), th, atol=1e-12)
    np.testing.assert_array_equal(phi[:, 2], th[:, 2])
    for p in phi:
        J = np.asarray(jax.jacfwd(rp.to_theta)(p))
        np.testing.assert_allclose(float(rp.log_det(p)), np.log(abs(np.linalg.det(J))),
                                   rtol=1e-10, atol=1e-12)
        h = 1e-6  # central differences of the map itself
        Jfd = np.column_stack([(np.asarray(rp.to_theta(p + h * ei)) -
                                np.asarray(rp.to_theta(p - h * ei))) / (2 * h)
                               for ei in np.eye(3)])
        np.testing.assert_allclose(J, Jfd, rtol=1e-6, atol=1e-8)
        assert bool(rp.valid(p))
    # (u, v) with no e in (0, 1) (w = ln q >= 0), or below the walls (u < u_min): outside,
    # and nothing is NaN there
    bad = np.array([3.0, 0.0, 0.0]) if not walls else np.array([rp._u_min() - 0.1, 0.0, 0.0])
    assert not bool(rp.valid(bad))
    from inference.priors import priors_for

    names3 = NAMES + ("mu_f",)
    ld = posterior.LogDensity(None, names3, priors_for(names3), reparam=rp)
    _, lp, ins = ld.log_prior_phi(bad)
    assert np.isneginf(float(lp)) and not bool(ins)
    g = jax.grad(lambda x: ld.log_prior_phi(x)[1])(phi[0])
    assert np.all(np.isfinite(np.asarray(g)))


def test_dissipation_coordinates_leave_the_posterior_unchanged(linear, base_params):
    """The exact Gaussian posterior of the linear model, sampled in (u, v): the draws, mapped
    back, have its mean, sd and correlation (a wrong log-Jacobian would bend them)."""
    data = lg.synthetic_data(linear, TRUTH, SIGMA, 1)
    res = _run_linear(linear, base_params, data, chains=2, draws=400, warmup=200,
                      reparam=_walled(1))
    assert res.reparam["kind"] == "dissipation" and res.phi is not None
    th = _assert_matches_exact(linear, data, res, min_ess=200)
    cols, rows = res.draws_table()
    assert cols[-2:] == ["phi_u_ln_total_dissipation", "phi_s_gas_collisional_split"]
    np.testing.assert_allclose(rows[:, 4:6], th, rtol=1e-12)  # theta columns: mapped back


@dataclasses.dataclass(frozen=True)
class _BandModel(lg.LinearGaussianModel):
    """A check model that sees a R + b (1 - e) only: y = y0 + g (a R + b (1 - e))."""

    ab: tuple = (1.0, 1.0)

    def predict(self, params):
        import jax.numpy as jnp
        from inference.parameters import get_values

        R, e = get_values(params, self.names)
        return jnp.asarray(self.y0) + jnp.asarray(self.B)[:, 0] * (self.ab[0] * R +
                                                                   self.ab[1] * (1 - e))


def test_dissipation_weights_come_from_the_data_sensitivities(linear, base_params):
    """On a model that depends on a R + b (1 - e) only, the leading Gauss-Newton direction
    (the weights) is (a, b) itself; on the linear model, whose data do not see a sum of two
    positive rates, ``auto`` falls back to the fit's coordinates and says why."""
    ab = (0.7, 3.0)
    band = _BandModel.make(NAMES, np.full(M, 0.1), B)
    band = dataclasses.replace(band, ab=ab)
    data = lg.synthetic_data(linear, TRUTH, SIGMA, 1)
    fit = fitmod.fit_profile(band, base_params, data, NAMES, backend=lg.LINEAR_BACKEND,
                             max_iter=3)
    rp, note = reparam.choose("auto", band, base_params, data, NAMES, fit,
                              backend=lg.LINEAR_BACKEND)
    assert rp.kind == "dissipation" and rp.power == 1 and note == ""
    assert np.exp(rp.ln_b - rp.ln_a) == pytest.approx(ab[1] / ab[0], rel=1e-8)
    R, e = fit.values
    assert np.exp(rp.ln_a) * R + np.exp(rp.ln_b) * (1 - e) == pytest.approx(1.0)
    # the Laplace sd of u: sd of a R + b q from the Gauss-Newton matrix (g = B[:, 0] here)
    g = B[:, 0] / SIGMA
    sd_c = 1.0 / np.sqrt(g @ g)  # sd of c = ab[0] R + ab[1] q; u = ln c + const
    assert rp.u_sd == pytest.approx(sd_c / (ab[0] * R + ab[1] * (1 - e)), rel=1e-6)
    fit_lin = fitmod.fit_profile(linear, base_params, data, NAMES, backend=lg.LINEAR_BACKEND)
    rp2, note2 = reparam.choose("auto", linear, base_params, data, NAMES, fit_lin,
                                backend=lg.LINEAR_BACKEND)
    assert rp2.kind == "none" and "not a sum of the two dissipation rates" in note2
    with pytest.raises(ValueError, match="not a sum"):
        reparam.choose("dissipation", linear, base_params, data, NAMES, fit_lin,
                       backend=lg.LINEAR_BACKEND)
    assert reparam.choose("auto", linear, base_params, data, ("rdiss_scale",), fit_lin,
                          backend=lg.LINEAR_BACKEND)[0].kind == "none"


# ------------------------------------------------------------------------------- the 1D cell

BASE = ["geometry.cells=16", "effects.bump_friction=false", "flow.nu_mean=0.05"]


@pytest.fixture(scope="module")
def cell():
    sc = load_scene("microgravity-cell-1d", BASE)
    model, params = model_from_scene(sc), params_from_scene(sc)
    data = measured.synthesize(model, params, 0.02, 11)
    fit = fitmod.fit_profile(model, params, data, ["rdiss_scale"])
    assert fit.converged
    return model, params, data, fit


@pytest.fixture(scope="module")
def cell_run(cell):
    model, params, data, fit = cell
    return posterior.sample(model, params, data, ["rdiss_scale"], chains=2, draws=400,
                            warmup=150, seed=1, fit=fit)


def test_cell_posterior_sd_agrees_with_gauss_newton_stderr(cell, cell_run):
    _, _, _, fit = cell
    sd = cell_run.values[:, :, 0].std(ddof=1)
    assert abs(sd / fit.stderr[0] - 1) < 0.15, (sd, fit.stderr[0])
    assert cell_run.diagnostics()["rdiss_scale"]["rhat"] < 1.05
    assert np.all(np.isfinite(cell_run.logdensity))


def test_cell_posterior_matches_quadrature_of_the_likelihood(cell, cell_run):
    """Mean and sd of ln rdiss_scale against trapezoidal quadrature of exp(ln pi) on a grid
    (flat prior in ln rdiss_scale), both from the same log density."""
    model, params, data, fit = cell
    th_hat = np.log(fit.values[0])
    s = fit.stderr[0] / fit.values[0]
    grid = th_hat + np.linspace(-6, 6, 61) * s
    lp, grad, ok = posterior.log_density_at(model, params, data, ["rdiss_scale"],
                                            grid[:, None], (fit.Y, fit.z), chains=2)
    assert ok.all()
    w = np.exp(lp - lp.max())
    Z = np.trapezoid(w, grid)
    mean = np.trapezoid(w * grid, grid) / Z
    sd = np.sqrt(np.trapezoid(w * (grid - mean) ** 2, grid) / Z)
    # the gradient is the derivative of the same log density (central differences on the grid)
    fd = np.gradient(lp, grid)
    np.testing.assert_allclose(grad[5:-5, 0], fd[5:-5], rtol=2e-2, atol=0.05 * np.abs(fd).max())
    th = cell_run.theta[:, :, 0]
    ess = cell_run.diagnostics()["rdiss_scale"]["ess_bulk"]
    assert abs(th.mean() - mean) < 4 * sd / np.sqrt(ess)
    assert abs(th.std() / sd - 1) < 4 / np.sqrt(2 * ess) + 0.02


def test_cell_failed_solve_is_minus_inf_with_zero_gradient(cell):
    """A solve that cannot converge (a NaN warm start) gives -inf and a zero gradient, not NaN."""
    model, params, data, fit = cell
    bad = (np.full_like(fit.Y, np.nan), np.asarray(fit.z))
    lp, grad, ok = posterior.log_density_at(model, params, data, ["rdiss_scale"],
                                            np.array([[0.0], [0.1]]), bad, chains=2)
    assert not ok.any()
    assert np.all(np.isneginf(lp)) and np.all(grad == 0.0)


def test_cli_sample_writes_outputs_and_refuses_bad_input(cell, tmp_path):
    from gasgrain.cli.main import main

    model, params, data, _ = cell
    csv = tmp_path / "m.csv"
    measured.write_profile_csv(csv, data)
    sets = sum((["--set", s] for s in BASE), [])
    out = tmp_path / "out"
    rc = main(["sample", "microgravity-cell-1d", str(csv), *sets, "--param", "rdiss_scale",
               "--chains", "2", "--draws", "30", "--warmup", "20", "--seed", "3",
               "--predictive-draws", "10", "--out", str(out)])
    assert rc == 0
    names = sorted(p.name for p in out.iterdir() if p.name != "posterior.nc")
    assert names == ["corner.png", "draws.csv", "posterior.json", "predictive.csv",
                     "predictive.png", "trace.png"]
    doc = json.loads((out / "posterior.json").read_text())
    for key in ("mean", "sd", "q05", "q50", "q95", "rhat", "ess_bulk"):
        assert key in doc["params"]["rdiss_scale"]
    for key in ("divergences", "failed_solves", "wall_time_s", "ess_per_second"):
        assert key in doc
    lines = [ln for ln in (out / "draws.csv").read_text().splitlines()
             if not ln.startswith("#")]  # comment and units lines, then the header
    rows = np.loadtxt(lines[1:], delimiter=",")
    assert rows.shape[0] == 60
    bad = tmp_path / "bad"
    assert doc["reparam"] == {"kind": "none"}  # one parameter: the fit's coordinates
    assert main(["sample", "microgravity-cell-1d", str(csv), *sets, "--param", "rdiss_scale",
                 "--reparam", "dissipation", "--out", str(bad)]) == 2
    assert main(["sample", "microgravity-cell-1d", str(csv), *sets, "--param", "e",
                 "--prior", "e=beta(1,2)", "--out", str(bad)]) == 2
    assert not bad.exists()
