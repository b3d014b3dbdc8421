r"""Weighted least-squares fits of cell parameters to a measured temperature profile.

Objective: with the measured profile :math:`(r_i, \tilde y_i, \sigma_i)`
(:mod:`inference.measured`) and the model :math:`y(r; p)` from the steady cell,

.. math::

    \chi^2(p) = \sum_i \rho_i^2, \qquad
    \rho_i = \frac{(W y(p))_i - \tilde y_i}{\sigma_i},

with :math:`W` the linear interpolation from cell centres to :math:`r_i` (1D, or the depth
average of a 2D cell), or the bilinear one from the (r, z) centres to :math:`(r_i, z_i)` for
point values of a 2D cell (a ``z_over_d`` column; :func:`inference.measured.model_matrix`). Parameters are
fitted in unconstrained coordinates :math:`\vartheta` (logit for restitutions, log for
``rdiss_scale`` and ``stokes``; :mod:`inference.parameters`), so bounded ones stay in bounds.
The Jacobian :math:`\partial\rho/\partial p` is the implicit forward-mode Jacobian of
:mod:`inference.forward`; every trial point is solved warm from the last accepted state.

Methods:

- ``"lm"`` (default): Levenberg–Marquardt with Marquardt's diagonal scaling,
  :math:`(J^TJ + \lambda\,\mathrm{diag}\,J^TJ)\,\delta = -J^T\rho`, λ divided by 10 after an
  accepted step and multiplied by 10 after a rejected one (Moré 1978, Lecture Notes in Math.
  630, 105; Nocedal & Wright 2006, §10.3). Hand-written so that it runs on the cached compiled
  forward model; tested against optimistix on the same problem.
- ``"optimistix"``: ``optx.least_squares`` with ``optx.LevenbergMarquardt`` (forward-mode
  Jacobian through ``steady_state``'s custom JVP); every step is warm-started from the state at
  the initial guess (optimistix cannot update it), so keep it for moderate moves.
- ``"adam"``, ``"lbfgs"``: optax optimisers of :math:`\chi^2(\vartheta)` (for many parameters),
  with the gradient :math:`2 J_\vartheta^T\rho`; L-BFGS uses ``optax.scale_by_lbfgs`` with a
  backtracking Armijo search.

Uncertainty: Gauss–Newton covariance :math:`C = (J_p^T J_p)^{-1}` in the parameter values at
the optimum (the σ_i are taken as known, so C is not rescaled by :math:`\chi^2/\nu` unless
``scale_covariance=True``), standard errors :math:`\sqrt{C_{kk}}`, correlations
:math:`C_{kl}/\sqrt{C_{kk}C_{ll}}`; :math:`\chi^2/\nu` with :math:`\nu = m - p`.
Profile likelihood of one parameter: :math:`\Delta\chi^2(p_k) = \min_{p_{\ne k}}\chi^2 -
\chi^2_{min}`, and the interval where :math:`\Delta\chi^2 \le 1` (68 % for one parameter).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from . import forward
from .measured import MeasuredProfile, model_matrix
from .parameters import (dvalue_dtheta, expand_names, from_unconstrained, get_values,
                         jacobian_columns, set_values, to_unconstrained)


__all__ = ["FitResult", "fit_profile", "profile_likelihood", "METHODS"]

METHODS = ("lm", "optimistix", "adam", "lbfgs")


@dataclasses.dataclass
class FitResult:
    """Outcome of :func:`fit_profile` (numpy arrays; ``values`` etc. ordered as ``names``)."""

    names: tuple
    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    chi2: float
    dof: int
    iterations: int
    converged: bool
    n_forward_solves: int
    method: str
    r_over_d: np.ndarray  # measurement positions
    y_model: np.ndarray  # model at the measurement positions
    residuals: np.ndarray  # normalised residuals rho
    Y: np.ndarray = None
    z: np.ndarray = None
    message: str = ""
    #: the first forward solve, at the initial guess: ``(values, Y, z, ok)``
    initial: tuple | None = None
    #: whether the solve at ``values`` converged (``Y``, ``z`` are then its state)
    state_ok: bool = True

    @property
    def chi2_per_dof(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    def to_dict(self) -> dict:
        """The ``fit.json`` contract: ``params.<name>.value/stderr``, ``correlation`` ..."""
        return dict(
            params={n: dict(value=float(v), stderr=float(s))
                    for n, v, s in zip(self.names, self.values, self.stderr)},
            names=list(self.names), correlation=self.correlation.tolist(),
            covariance=self.covariance.tolist(), chi2=self.chi2, dof=self.dof,
            chi2_per_dof=self.chi2_per_dof, iterations=self.iterations,
            converged=self.converged, n_forward_solves=self.n_forward_solves,
            method=self.method, message=self.message,
        )


class _Problem:
    """Residuals and Jacobians of one fit; counts forward solves."""

    def __init__(self, model, params, data, names, backend, column):
        self.model, self.params, self.names = model, params, names
        self.backend, self.column = backend, column
        self.yd = np.asarray(data.sqrtT_over_dU, dtype=float)
        self.sd = np.asarray(data.sigma, dtype=float)
        self.r = np.asarray(data.r_over_d, dtype=float)
        self.W = model_matrix(model, data)
        self.n_solves = 0
        self.first = None  # (values, Y, z, ok) of the first solve: the initial guess

    def evaluate(self, values, state=None):
        """(rho, J_values, ev) at ``values``; ``ev.ok`` False when the solve failed."""
        p = set_values(self.params, self.names, jnp.asarray(values))
        Y0, z0 = (None, None) if state is None else state
        ev = forward.evaluate(self.model, p, Y0, z0, column=self.column, backend=self.backend)
        self.n_solves += 1
        rho = (self.W @ ev.y - self.yd) / self.sd
        J = self.W @ np.asarray(jacobian_columns(ev.jac, self.names)) / self.sd[:, None]
        ok = bool(ev.ok) and np.all(np.isfinite(rho)) and np.all(np.isfinite(J))
        if self.first is None:
            self.first = (np.asarray(values, dtype=float), ev.Y, ev.z, bool(ok))
        return rho, J, ev._replace(ok=np.asarray(ok))


def _lm(prob, theta, ev_state, max_iter, tol):
    names = prob.names
    v = np.asarray(from_unconstrained(names, theta))
    rho, Jv, ev = prob.evaluate(v, ev_state)
    if not bool(ev.ok):
        return theta, ev, 0, False, "the forward solve failed at the initial guess"
    lam, it, converged, msg = 1e-3, 0, False, "maximum number of iterations reached"
    chi2 = float(rho @ rho)
    while it < max_iter:
        it += 1
        J = Jv * np.asarray(dvalue_dtheta(names, v))[None, :]
        A, g = J.T @ J, J.T @ rho
        if np.max(np.abs(g)) <= tol * (1.0 + chi2):
            converged, msg = True, "gradient below tolerance"
            break
        D = np.maximum(np.diag(A), 1e-12 * max(np.max(np.diag(A)), 1e-300))
        accepted = False
        while lam < 1e16:
            step = np.linalg.solve(A + lam * np.diag(D), -g)
            th_new = theta + step
            v_new = np.asarray(from_unconstrained(names, th_new))
            rho_n, Jv_n, ev_n = prob.evaluate(v_new, (ev.Y, ev.z))
            chi2_n = float(rho_n @ rho_n) if bool(ev_n.ok) else np.inf
            if chi2_n <= chi2:
                accepted = True
                lam = max(lam / 10.0, 1e-12)
                break
            lam *= 10.0
        if not accepted:
            converged, msg = True, "no further decrease of chi2 (at the round-off floor)"
            break
        small = np.max(np.abs(step)) <= np.sqrt(tol) * (1.0 + np.max(np.abs(theta)))
        tiny = chi2 - chi2_n <= tol * (1.0 + chi2)
        theta, v, rho, Jv, ev, chi2 = th_new, v_new, rho_n, Jv_n, ev_n, chi2_n
        if small and tiny:
            converged, msg = True, "step and chi2 change below tolerance"
            break
    return theta, ev, it, converged, msg


def _optax(prob, theta, ev_state, max_iter, tol, method, learning_rate):
    import optax

    names = prob.names

    def value_grad(th, state):
        v = np.asarray(from_unconstrained(names, th))
        rho, Jv, ev = prob.evaluate(v, state)
        if not bool(ev.ok):
            return np.inf, None, ev
        J = Jv * np.asarray(dvalue_dtheta(names, v))[None, :]
        return float(rho @ rho), 2.0 * J.T @ rho, ev

    f, g, ev = value_grad(theta, ev_state)
    if g is None:
        return theta, ev, 0, False, "the forward solve failed at the initial guess"
    opt = optax.scale_by_lbfgs() if method == "lbfgs" else optax.adam(learning_rate)
    state = opt.init(jnp.asarray(theta))
    update = jax.jit(opt.update)  # one small compilation instead of many eager dispatches
    converged, msg, it = False, "maximum number of iterations reached", 0
    for it in range(1, max_iter + 1):
        upd, state = update(jnp.asarray(g), state, jnp.asarray(theta))
        upd = np.asarray(upd)
        if method == "lbfgs":
            d, t = -upd, 1.0
            slope = float(g @ d)
            if slope >= 0:
                d, slope = -g, -float(g @ g)
            while t > 1e-10:
                f_n, g_n, ev_n = value_grad(theta + t * d, (ev.Y, ev.z))
                if g_n is not None and f_n <= f + 1e-4 * t * slope:
                    break
                t *= 0.5
            else:
                converged, msg = True, "line search found no decrease (round-off floor)"
                break
            step = t * d
        else:
            step = upd  # optax.adam's update already holds the -learning_rate factor
            f_n, g_n, ev_n = value_grad(theta + step, (ev.Y, ev.z))
            if g_n is None:
                msg = "the forward solve failed during the iterations"
                break
        theta_old, f_old = theta, f
        theta, f, g, ev = theta + step, f_n, g_n, ev_n
        if abs(f_old - f) <= tol * (1.0 + f) and np.max(np.abs(theta - theta_old)) <= \
                np.sqrt(tol) * (1.0 + np.max(np.abs(theta))):
            converged, msg = True, "step and chi2 change below tolerance"
            break
    return theta, ev, it, converged, msg


def _optimistix(prob, theta, ev_state, max_iter, tol):
    import optimistix as optx

    names, model, backend, column = prob.names, prob.model, prob.backend, prob.column
    ev0 = ev_state
    W = jnp.asarray(prob.W)
    yd, sd = jnp.asarray(prob.yd), jnp.asarray(prob.sd)

    def fn(th, args):
        params, Y0, z0 = args
        p = set_values(params, names, from_unconstrained(names, th))
        (Y, z), _ = backend.steady_with_info(model, p, Y0, z0)
        y = backend.observables(model, p, Y, z)[column]
        return (W @ y - yd) / sd

    solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    sol = optx.least_squares(fn, solver, jnp.asarray(theta), args=(prob.params, *ev0),
                             options=dict(jac="fwd"), max_steps=max_iter, throw=False)
    steps = int(sol.stats["num_steps"])
    prob.n_solves += steps + 1
    ok = bool(sol.result == optx.RESULTS.successful)
    th = np.asarray(sol.value)
    _, _, ev = prob.evaluate(np.asarray(from_unconstrained(names, th)), ev0)
    msg = "optimistix: successful" if ok else f"optimistix: {optx.RESULTS[sol.result]}"
    return th, ev, steps, ok and bool(ev.ok), msg


def _backend(data, backend):
    """The given backend, else the profile (depth averages) or, for point values
    (``z_over_d``), the 2D fields."""
    if backend is not None:
        return backend
    return forward.COUETTE if data.z_over_d is None else forward.COUETTE_FIELDS


def fit_profile(model, params, data: MeasuredProfile, names, *, init=None, method: str = "lm",
                max_iter: int | None = None, tol: float = 1e-10, scale_covariance=False,
                state=None, learning_rate: float = 0.05, column: str = "sqrtT_over_dU",
                backend=None) -> FitResult:
    """Fit ``names`` of ``params`` to ``data`` by weighted least squares (module docstring).

    Parameters
    ----------
    model, params : CouetteModel, CouetteParams
        The cell; ``params`` holds the fixed values and the default initial guess.
    data : MeasuredProfile
        Measured :math:`\\sqrt{T}/\\Delta U` with uncertainties.
    names : sequence of str
        Fitted parameters (``k1`` expands to four coefficients).
    init : dict or None
        Initial values by name (default: the values in ``params``).
    method : {"lm", "optimistix", "adam", "lbfgs"}
    state : (Y, z) or None
        A converged state near ``init`` to warm-start from (default: a cold solve).
    """
    names = expand_names(names)
    backend = _backend(data, backend)
    if method not in METHODS:
        raise ValueError(f"method={method!r} must be one of {', '.join(METHODS)}")
    v0 = np.array(get_values(params, names), dtype=float)
    for k, n in enumerate(names):
        if init and n in init:
            v0[k] = float(init[n])
    prob = _Problem(model, params, data, names, backend, column)
    theta0 = np.asarray(to_unconstrained(names, v0))
    if method == "optimistix":
        _, _, ev = prob.evaluate(v0, state)
        th, ev, it, conv, msg = _optimistix(prob, theta0, (ev.Y, ev.z), max_iter or 100, tol)
    elif method in ("adam", "lbfgs"):
        th, ev, it, conv, msg = _optax(prob, theta0, state, max_iter or
                                       (3000 if method == "adam" else 200), tol, method,
                                       learning_rate)
    else:
        th, ev, it, conv, msg = _lm(prob, theta0, state, max_iter or 100, tol)
    values = np.asarray(from_unconstrained(names, th))
    rho, Jv, ev = prob.evaluate(values, (ev.Y, ev.z))
    chi2 = float(rho @ rho)
    dof = len(data) - len(names)
    A = Jv.T @ Jv
    try:
        cov = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(A)
        msg += "; singular Gauss-Newton matrix (parameters not identifiable)"
    if scale_covariance and dof > 0:
        cov = cov * chi2 / dof
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    corr[np.diag_indices_from(corr)] = np.where(se > 0, 1.0, 0.0)
    return FitResult(
        names=names, values=values, stderr=se, covariance=cov, correlation=corr, chi2=chi2,
        dof=dof, iterations=int(it), converged=bool(conv and ev.ok),
        n_forward_solves=prob.n_solves, method=method, r_over_d=prob.r,
        y_model=prob.W @ ev.y, residuals=rho, Y=ev.Y, z=ev.z, message=msg,
        initial=prob.first, state_ok=bool(ev.ok),
    )


def profile_likelihood(model, params, data, names, target: str, result: FitResult, *,
                       n_points: int = 13, span: float = 3.0, method: str = "lm",
                       backend=None) -> dict:
    """Profile :math:`\\Delta\\chi^2` of ``target`` over ``result.value ± span·stderr``
    (``n_points``, bounded by the transform's domain) and the interval with
    :math:`\\Delta\\chi^2 \\le 1` (linear interpolation between grid points; an end that is not
    bracketed is reported as None). The other parameters are refitted at each point, warm
    started from the neighbour; the grid is walked outwards from the optimum."""
    names = expand_names(names)
    backend = _backend(data, backend)
    if target not in names:
        raise ValueError(f"profile parameter '{target}' is not among the fitted parameters")
    k = names.index(target)
    v_hat, s = float(result.values[k]), float(result.stderr[k])
    th_hat = float(to_unconstrained((target,), np.array([v_hat]))[0])
    dth = s / float(dvalue_dtheta((target,), np.array([v_hat]))[0])  # stderr in theta
    dth = float(np.clip(dth, 1e-12, 5.0)) if np.isfinite(dth) else 5.0  # unidentified: cap
    grid_th = th_hat + np.linspace(-span, span, n_points) * dth
    grid = np.asarray(from_unconstrained((target,), grid_th[:, None]))[:, 0]
    others = tuple(n for n in names if n != target)
    order = np.argsort(np.abs(grid_th - th_hat), kind="stable")
    chi2 = np.full(n_points, np.nan)
    states = {}
    best = dict(zip(names, result.values))
    for i in order:
        p = set_values(params, (target,), jnp.asarray([grid[i]]))
        nb = [j for j in states if abs(j - i) == 1]
        st = states[nb[0]][0] if nb else (result.Y, result.z)
        init = states[nb[0]][1] if nb else best
        if others:
            fr = fit_profile(model, p, data, others, init=init, method=method, state=st,
                             backend=backend)
            chi2[i] = fr.chi2
            states[i] = ((fr.Y, fr.z), dict(zip(others, fr.values)))
        else:
            prob = _Problem(model, p, data, (target,), backend, "sqrtT_over_dU")
            rho, _, ev = prob.evaluate(np.array([grid[i]]), st)
            chi2[i] = float(rho @ rho) if bool(ev.ok) else np.nan
            states[i] = ((ev.Y, ev.z), {})
    dchi2 = chi2 - min(result.chi2, np.nanmin(chi2))
    return dict(name=target, values=grid, delta_chi2=dchi2,
                interval=_interval(grid, dchi2, int(np.nanargmin(dchi2))))


def _interval(x, d, i0):
    def cross(rng):
        for a, b in zip(rng[:-1], rng[1:]):
            if np.isfinite(d[b]) and d[b] > 1.0 >= d[a]:
                t = (1.0 - d[a]) / (d[b] - d[a])
                return float(x[a] + t * (x[b] - x[a]))
        return None

    return [cross(list(range(i0, -1, -1))), cross(list(range(i0, len(x))))]
