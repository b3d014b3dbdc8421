"""Weighted least-squares fit of the cohesive equation of state of P2 (Gidaspow & Huilin 1998).

Model (P2 Eq. 22, with the dilute-limit intercept c0 left free so that P2 Eq. 14 can be tested;
docs/physics.md §8):

    f(ε; c0, a, b, e) = c0 + 2(1 + e) ε g0(ε) − (a ε + b ε²)  ≈  P/(ρ_s ε θ),

g0 either Carnahan–Starling (P2 Eq. 15) or Bagnold (P2 Eq. 6, ν_m = 0.636); P2 does not say
which one Eq. 22 used, so both are offered.

Errors in all three measured variables (P2 Appendix B: relative errors 14.36 % in P, 12.26 % in
θ, 8.14 % in ε) enter by the *effective-variance* method (Orear 1982, Am. J. Phys. 50, 912).
With y_i = P_i/(ρ_s ε_i θ_i) and multiplicative errors, to first order

    y_i − f(ε_i) ≈ f (δP/P − δθ/θ) − (f + ε f′) δε/ε,
    s_i² = f² (r_P² + r_θ²) + (f + ε f′)² r_ε²,
    β_i = f (r_ε² + r_θ²) − ε² f″ r_ε²/2,
    residual_i = (y_i − f(ε_i; p) − β_i(p_w)) / s_i(p_w).

β_i is the second-order mean of y_i − f(ε_i) at the true parameters (E[1/(1+u)] = 1 + r² for
a Gaussian relative error u, and the curvature of f).

The variance is evaluated at the model (not at the noisy y_i, which would bias the fit low)
with parameters p_w held fixed during one solve; p_w is then updated and the solve repeated
(iteratively reweighted least squares) until p stops changing. Even so, the effective-variance
estimator stays biased by the errors in ε (the regressors ε_i, ε_i² are correlated with the
error): about 0.1 standard error per √point, i.e. ≈ 1.5 σ in a, b at 200 synthetic points.
The default is therefore ``method="odr"``: a log-space orthogonal-distance fit (functional
maximum likelihood) with the true ε_i as latent unknowns, started from the effective-variance
fit; in tests its pulls are centred at 0 with unit spread. Every solve is a small
Levenberg–Marquardt (:func:`levenberg_marquardt`) on jitted residuals with ``jax.jacfwd``
Jacobians (optimistix's LM reaches the same minimum but compiles for seconds per
configuration, which dominated the run time). The covariance is the inverse Gauss–Newton
Hessian (JᵀJ)⁻¹ at the solution (the parameter block of it for ODR; not rescaled by χ²/ν unless
asked: P2's error levels are taken as known; ``chi2_per_dof`` says how well they fit).
Derived quantities carry delta-method errors: the dilute limit c0 (P2 Eq. 14: 1 within 3 %) and
the cohesive share at ε = 0.25, (a ε + b ε²) relative to the ideal pressure ρ_s ε θ (P2's
conclusions: about 70 %).

Optional free parameters: ``e`` (weakly identified: (1+e) multiplies a term ≈ 2ε that is
nearly collinear with a ε) and ``rho_s`` (P2 never states ρ_s; its Table 2 implies
1768 kg/m³, the default).
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from gasgrain.riser.kinetic import g0_function
from gasgrain.riser.data import REL_ERRORS, RHO_S_DEFAULT

PARAMS = ("intercept", "a", "b", "e", "rho_s")
DEFAULTS = {"intercept": 1.0, "a": 0.73, "b": 8.957, "e": 0.999, "rho_s": RHO_S_DEFAULT}
# internal scale of each parameter (the solver sees value / scale)
_SCALE = {"intercept": 1.0, "a": 1.0, "b": 10.0, "e": 1.0, "rho_s": RHO_S_DEFAULT}
EPS_SHARE = 0.25


@dataclass(frozen=True)
class EOSData:
    """Measured ε (−), θ (m²/s²), P (Pa) and their relative standard errors (−)."""

    eps: np.ndarray
    theta: np.ndarray
    P: np.ndarray
    rel_eps: np.ndarray
    rel_theta: np.ndarray
    rel_P: np.ndarray

    @classmethod
    def from_arrays(cls, eps, theta, P, rel_eps=REL_ERRORS["eps"], rel_theta=REL_ERRORS["theta"],
                    rel_P=REL_ERRORS["P"]):
        """Validate and broadcast; raises ValueError naming the field."""
        eps, theta, P = (np.asarray(v, float).ravel() for v in (eps, theta, P))
        if not (eps.size == theta.size == P.size):
            raise ValueError(f"eps, theta, P lengths differ ({eps.size}, {theta.size}, {P.size})")
        for name, v, lo, hi in (("eps", eps, 0.0, 0.6), ("theta", theta, 0.0, np.inf),
                                ("P", P, 0.0, np.inf)):
            bad = ~(np.isfinite(v) & (v > lo) & (v < hi))
            if bad.any():
                i = int(np.argmax(bad))
                raise ValueError(f"row {i + 1}: {name}={v[i]:g} is outside the allowed "
                                 f"range ({lo:g}, {hi:g})")
        rel = []
        for name, r in (("rel_eps", rel_eps), ("rel_theta", rel_theta), ("rel_P", rel_P)):
            r = np.broadcast_to(np.asarray(r, float), eps.shape).copy()
            if not np.all(np.isfinite(r) & (r >= 0) & (r < 1)):
                raise ValueError(f"{name} must lie in [0, 1)")
            rel.append(r)
        if np.all(rel[0] + rel[1] + rel[2] == 0):
            raise ValueError("at least one relative error must be positive")
        return cls(eps, theta, P, *rel)


def _g0(name):
    return g0_function(name)


def compressibility(eps, intercept, a, b, e, g0="cs"):
    """f(ε) = c0 + 2(1+e) ε g0(ε) − (a ε + b ε²), the model of P2 Eq. 22 (c0 = 1 there)."""
    eps = jnp.asarray(eps)
    return intercept + 2.0 * (1.0 + e) * eps * _g0(g0)(eps) - (a * eps + b * eps**2)


def _unpack(p, free, fixed):
    vals = dict(fixed)
    for i, name in enumerate(free):
        vals[name] = p[i] * _SCALE[name]
    return vals


def _pack(values, free):
    return jnp.asarray([values[n] / _SCALE[n] for n in free], dtype=float)


def residuals(p, p_w, data: EOSData, free, fixed, g0="cs"):
    """Normalised residuals (y_i − f(ε_i; p))/s_i(p_w), shape (n,). p, p_w: scaled vectors."""
    v, w = _unpack(p, free, fixed), _unpack(p_w, free, fixed)
    eps = jnp.asarray(data.eps)
    y = jnp.asarray(data.P) / (v["rho_s"] * eps * jnp.asarray(data.theta))
    f = compressibility(eps, v["intercept"], v["a"], v["b"], v["e"], g0)

    def f_w(x):
        return compressibility(x, w["intercept"], w["a"], w["b"], w["e"], g0)

    fw = f_w(eps)
    dfw = jax.vmap(jax.grad(f_w))(eps)
    d2fw = jax.vmap(jax.grad(jax.grad(f_w)))(eps)
    re2, rt2, rp2 = (jnp.asarray(x) ** 2 for x in (data.rel_eps, data.rel_theta, data.rel_P))
    s2 = fw**2 * (rp2 + rt2) + (fw + eps * dfw) ** 2 * re2
    s = jnp.sqrt(jnp.maximum(s2, 1e-30))
    # second-order mean of y_obs − f(ε_obs) at the truth: E[1/(1+u)] = 1 + r², E[f(ε(1+u))] =
    # f + ε² f''r_ε²/2; removing it makes the estimating equations unbiased to O(r²)
    bias = fw * (re2 + rt2) - 0.5 * eps**2 * d2fw * re2
    return (y - f - bias) / s


def objective(p, p_w, data: EOSData, free, fixed, g0="cs"):
    """χ²(p; p_w) = Σ residuals², the function each Gauss–Newton solve minimises."""
    r = residuals(p, p_w, data, free, fixed, g0)
    return jnp.sum(r**2)


def _arrays(data: EOSData, fixed_all: dict):
    """The data and fixed values as a pytree of arrays (traced, so one compile per shape)."""
    cols = tuple(jnp.asarray(getattr(data, c)) for c in
                 ("eps", "theta", "P", "rel_eps", "rel_theta", "rel_P"))
    return cols + (tuple(jnp.asarray(fixed_all[k]) for k in sorted(fixed_all)),)


@functools.lru_cache(maxsize=None)
def _residual_fn(free, fixed_names, g0):
    """A jitted residual ``fn(y, (p_w, arrays))`` per static configuration (cached)."""

    def fn(y, args):
        p_w, (eps, theta, P, re, rt, rp, fixed_vals) = args
        data = EOSData(eps, theta, P, re, rt, rp)
        return residuals(y, p_w, data, free, dict(zip(fixed_names, fixed_vals)), g0)

    return jax.jit(lambda y, args: (fn(y, args), jax.jacfwd(fn)(y, args)))


@dataclass(frozen=True)
class EOSFit:
    """Result of :func:`fit_eos`. Values in SI (ρ_s in kg/m³)."""

    g0: str
    free: tuple
    values: dict
    stderr: dict
    covariance: np.ndarray  # over ``free``, SI units
    chi2: float
    dof: int
    chi2_per_dof: float
    dilute_limit: dict  # {value, stderr}
    cohesive_share_025: dict  # {value, stderr}
    n_points: int
    n_reweight: int
    converged: bool
    fixed: dict = field(default_factory=dict)

    def predict(self, eps):
        """Fitted P/(ρ_s ε θ) at ε."""
        v = self.values
        return np.asarray(compressibility(eps, v["intercept"], v["a"], v["b"], v["e"], self.g0))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["covariance"] = np.asarray(self.covariance).tolist()
        d["free"] = list(self.free)
        return d


def _derived(values, free, cov):
    """Dilute limit and cohesive share with delta-method errors (gradients by jax)."""
    x = jnp.asarray([values[n] for n in free])

    def get(xx, name):
        return xx[free.index(name)] if name in free else values[name]

    def share(xx):
        return get(xx, "a") * EPS_SHARE + get(xx, "b") * EPS_SHARE**2

    def dilute(xx):
        return get(xx, "intercept") + 0.0 * xx[0]

    out = {}
    for key, fn in (("dilute_limit", dilute), ("cohesive_share_025", share)):
        gvec = np.asarray(jax.grad(fn)(x))
        out[key] = {"value": float(fn(x)), "stderr": float(np.sqrt(max(gvec @ cov @ gvec, 0.0)))}
    return out


def levenberg_marquardt(fun_and_jac, x0, *, rtol=1e-10, max_steps=200):
    """Minimise ½|r(x)|² by Levenberg–Marquardt (Marquardt 1963, diagonal scaling).

    ``fun_and_jac(x) -> (r, J)`` (here: a jitted jax residual and its ``jax.jacfwd``). Each step
    solves the damped Gauss–Newton system [J; √λ D] dx = [−r; 0] by least squares; λ shrinks on
    success and grows on failure. Stops when the step is below ``rtol`` (relative) or the cost
    stops decreasing. Returns ``(x, converged)``. Small dense problems only (n ≲ a few hundred).
    """
    x = np.asarray(x0, dtype=float)
    r, J = (np.asarray(v) for v in fun_and_jac(x))
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(max_steps):
        d = np.sqrt(np.maximum(np.sum(J * J, axis=0), 1e-12))
        A = np.vstack([J, np.sqrt(lam) * np.diag(d)])
        dx = np.linalg.lstsq(A, np.concatenate([-r, np.zeros(x.size)]), rcond=None)[0]
        x_new = x + dx
        r_new, J_new = (np.asarray(v) for v in fun_and_jac(x_new))
        cost_new = float(r_new @ r_new)
        if np.isfinite(cost_new) and cost_new <= cost:
            small = np.max(np.abs(dx)) <= rtol * (1.0 + np.max(np.abs(x)))
            flat = cost - cost_new <= 1e-15 * max(cost, 1e-300)
            x, r, J, cost = x_new, r_new, J_new, cost_new
            lam = max(lam / 3.0, 1e-12)
            if small or flat:
                return x, True
        else:
            lam *= 4.0
            if lam > 1e12:
                return x, False
    return x, False


def fit_eos(
    data: EOSData,
    *,
    g0: str = "cs",
    free=("intercept", "a", "b"),
    fixed: dict | None = None,
    init: dict | None = None,
    scale_covariance: bool = False,
    max_reweight: int = 30,
    rtol: float = 1e-10,
    method: str = "odr",
) -> EOSFit:
    """Fit P2 Eq. 22 to (ε, θ, P) data by effective-variance weighted least squares.

    Parameters
    ----------
    data : EOSData
        Measurements and relative errors (:meth:`EOSData.from_arrays`).
    g0 : {"cs", "bagnold"}
        Radial distribution at contact in the collisional term.
    free : tuple of str
        Parameters to fit, from ``("intercept", "a", "b", "e", "rho_s")``; the others are held
        at ``fixed`` (defaults: intercept 1, e 0.999, ρ_s 1768 kg/m³).
    init : dict, optional
        Starting values (default: P2's a = 0.73, b = 8.957, intercept 1).
    scale_covariance : bool
        Multiply the covariance by χ²/ν (use when the error levels are not trusted).
    method : {"odr", "effective_variance"}
        ``"odr"`` (default): log-space orthogonal-distance fit with the true ε as latent
        unknowns (needs every relative error of ε > 0), started from the effective-variance
        fit. ``"effective_variance"``: the reweighted effective-variance fit alone.
    max_reweight : int
        Maximum number of reweighting rounds.

    Returns
    -------
    EOSFit
    """
    free = tuple(free)
    unknown = [n for n in free if n not in PARAMS]
    if unknown or len(set(free)) != len(free) or not {"a", "b"} <= set(free) | set(fixed or {}):
        raise ValueError(f"free must be distinct names from {PARAMS}; got {free}")
    _g0(g0)
    if method not in ("odr", "effective_variance"):
        raise ValueError(f"method must be 'odr' or 'effective_variance', got {method!r}")
    if method == "odr" and not np.all(data.rel_eps > 0):
        raise ValueError("method 'odr' needs rel_eps > 0 for every point")
    dof = data.eps.size - len(free)
    if dof < 0:
        raise ValueError(f"{data.eps.size} points cannot determine {len(free)} parameters")
    fixed_all = {k: float(v) for k, v in (DEFAULTS | (fixed or {})).items() if k not in free}
    start = DEFAULTS | (fixed or {}) | (init or {})
    p = _pack(start, free)

    arrays = _arrays(data, fixed_all)
    ev = _residual_fn(free, tuple(sorted(fixed_all)), g0)
    p = np.asarray(p)
    converged = False
    k = 0
    for k in range(1, max_reweight + 1):
        args = (jnp.asarray(p), arrays)
        new, ok = levenberg_marquardt(lambda y: ev(jnp.asarray(y), args), p, rtol=rtol)
        step = float(np.max(np.abs(new - p)))
        p = new
        if step < 1e-9 * (1.0 + float(np.max(np.abs(p)))):
            converged = ok
            break
    if method == "odr":
        odr = _odr_fn(free, tuple(sorted(fixed_all)), g0)
        q0 = np.concatenate([p, np.log(data.eps)])
        q, converged = levenberg_marquardt(lambda y: odr(jnp.asarray(y), arrays), q0, rtol=rtol)
        r, J = (np.asarray(v) for v in odr(jnp.asarray(q), arrays))
        p = q[: len(free)]
        cov_scaled = np.linalg.pinv(J.T @ J)[: len(free), : len(free)]
    else:
        r, J = (np.asarray(v) for v in ev(jnp.asarray(p), (jnp.asarray(p), arrays)))
        cov_scaled = np.linalg.pinv(J.T @ J)
    chi2 = float(r @ r)
    scale = np.asarray([_SCALE[n] for n in free])
    cov = cov_scaled * np.outer(scale, scale)
    if scale_covariance and dof > 0:
        cov = cov * chi2 / dof
    values = {n: float(v) for n, v in _unpack(np.asarray(p), free, fixed_all).items()}
    stderr = {n: (float(np.sqrt(cov[i, i])) if n in free else 0.0) for i, n in
              enumerate(free)} | {n: 0.0 for n in fixed_all}
    derived = _derived(values, free, cov)
    return EOSFit(
        g0=g0, free=free, values=values, stderr=stderr, covariance=cov, chi2=chi2, dof=dof,
        chi2_per_dof=chi2 / dof if dof > 0 else float("nan"),
        dilute_limit=derived["dilute_limit"], cohesive_share_025=derived["cohesive_share_025"],
        n_points=int(data.eps.size), n_reweight=k, converged=converged, fixed=fixed_all,
    )


def synthetic_data(eps, theta, *, a=0.73, b=8.957, intercept=1.0, e=0.999, g0="cs",
                   rho_s=RHO_S_DEFAULT, rel_eps=REL_ERRORS["eps"], rel_theta=REL_ERRORS["theta"],
                   rel_P=REL_ERRORS["P"], seed=0) -> EOSData:
    """Noisy (ε, θ, P) drawn from the model with independent Gaussian relative errors.

    The true P = ρ_s ε θ f(ε) is computed at the true ε, θ; the observed values are
    ε(1 + r_ε u), θ(1 + r_θ v), P(1 + r_P w) with u, v, w ~ N(0, 1) (P2 Appendix B levels by
    default). For tests and for planning experiments.
    """
    rng = np.random.default_rng(seed)
    eps = np.asarray(eps, float)
    theta = np.broadcast_to(np.asarray(theta, float), eps.shape)
    P = rho_s * eps * theta * np.asarray(compressibility(eps, intercept, a, b, e, g0))
    u, v, w = rng.standard_normal((3, eps.size))
    return EOSData.from_arrays(eps * (1 + rel_eps * u), theta * (1 + rel_theta * v),
                               P * (1 + rel_P * w), rel_eps, rel_theta, rel_P)


# ---- orthogonal-distance (functional maximum-likelihood) fit in log space -------------------

def residuals_odr(q, data: EOSData, free, fixed, g0="cs"):
    """Residuals of the log-space orthogonal-distance fit, shape (2n,).

    q = (scaled parameters, ℓ_1..ℓ_n) with ℓ_i = ln ε*_i the unknown true solid fractions.
    With log-normal relative errors, ln ε_i = ℓ_i + r_ε u_i and
    ln(P_i/(ρ_s θ_i)) = ℓ_i + ln f(e^{ℓ_i}) + √(r_P² + r_θ²) w_i (θ* profiled out exactly),
    so Σ residuals² is −2 log-likelihood of the functional model.
    """
    k = len(free)
    v = _unpack(q[:k], free, fixed)
    ell = q[k:]
    eps_true = jnp.exp(ell)
    f = compressibility(eps_true, v["intercept"], v["a"], v["b"], v["e"], g0)
    lnf = jnp.log(jnp.maximum(f, 1e-6))
    z = jnp.log(jnp.asarray(data.P) / (v["rho_s"] * jnp.asarray(data.theta)))
    s_z = jnp.sqrt(jnp.asarray(data.rel_P) ** 2 + jnp.asarray(data.rel_theta) ** 2)
    r1 = (jnp.log(jnp.asarray(data.eps)) - ell) / jnp.asarray(data.rel_eps)
    r2 = (z - ell - lnf) / s_z
    return jnp.concatenate([r1, r2])


@functools.lru_cache(maxsize=None)
def _odr_fn(free, fixed_names, g0):
    def fn(q, args):
        (eps, theta, P, re, rt, rp, fixed_vals) = args
        data = EOSData(eps, theta, P, re, rt, rp)
        return residuals_odr(q, data, free, dict(zip(fixed_names, fixed_vals)), g0)

    return jax.jit(lambda q, args: (fn(q, args), jax.jacfwd(fn)(q, args)))


def chi2_at(data: EOSData, values: dict | None = None, g0: str = "cs") -> float:
    """Effective-variance χ² of the data at given parameters (default: P2's published ones)."""
    vals = DEFAULTS | (values or {})
    free = ("a", "b")
    fixed = {k: float(v) for k, v in vals.items() if k not in free}
    p = _pack(vals, free)
    return float(objective(p, p, data, free, fixed, g0))
