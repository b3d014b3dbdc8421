r"""Sampling coordinates for the posterior: the (gas, collisional) dissipation split.

Why. At small solid fraction the steady granular temperature is set by the balance of shear
work against dissipation, and two sinks act on the same fluctuation energy: the gas, the
viscous dissipation :math:`\Phi_v = 3\rho_s\nu T R_{diss}/\tau_s` of Sangani, Mo, Tsao & Koch
(1996, JFM 313, 309; Eqs. 7-8 of "Studies of gas-particle interactions in a microgravity flow
cell", the project's P1) scaled by ``rdiss_scale`` :math:`R`, and inelastic
collisions, :math:`\Gamma_c = (24/\sqrt\pi)(1-e)\rho_s\nu G T^{3/2}/d` (Jenkins & Richman
1985, Phys. Fluids 28, 3485, the default closure) or :math:`(12/\sqrt\pi)(1-e^2)\rho_s\nu G
T^{3/2}/d` (Lun, Savage, Jeffrey & Chepurniy 1984, JFM 140, 223, Eq. 4.21; the ``lun``
form). Both are linear in their parameter, :math:`R` and :math:`q = 1-e^k` (:math:`k = 1`
or 2 by the model's dissipation closure). A profile that only measures the temperature
therefore constrains, to first order, one linear combination of the two rates,

.. math::

    a R + b\,q \approx c, \qquad q = 1 - e^k,

and leaves the split between them loose. With the default prior (flat in the fit's
coordinates :math:`\vartheta = (\ln R, \operatorname{logit} e)`) this straight band becomes
an L-shaped ridge: for small :math:`R` the collisions carry everything and logit e is pinned;
for :math:`e \to 1` the gas does and :math:`\ln R` is pinned. No single (dense) mass matrix
fits both arms, so NUTS runs into its tree depth and random-walk Metropolis does not move.
(With bump friction, :math:`1 - e_{eff} = 1 - e + f(\mu_f)`, the band is offset and less
straight in these coordinates; the map below stays exact, only less useful.)

The coordinates. With :math:`x = \ln(aR)` and :math:`y = \ln(b q)`, sample

.. math::

    u = \ln(aR + bq) = \operatorname{logaddexp}(x, y), \qquad
    v = \ln(aR) - \ln(bq) = x - y,

:math:`u` the (log) total dissipation, well determined, and :math:`v` the log ratio of gas to
collisional dissipation, spread along the ridge. The inverse map is

.. math::

    x = u - \operatorname{softplus}(-v), \qquad y = u - \operatorname{softplus}(v),\qquad
    \ln R = x - \ln a, \qquad w \equiv \ln q = y - \ln b,

with :math:`\partial(x, y)/\partial(u, v) = \begin{pmatrix}1 & \sigma(-v)\\ 1 & -\sigma(v)
\end{pmatrix}`, whose determinant is :math:`-(\sigma(v)+\sigma(-v)) = -1`: a flat prior in
:math:`(\ln R, \ln q)` is flat in :math:`(u, v)`. The last step, :math:`w \to
\operatorname{logit} e`, has

.. math::

    k = 1:\ e = -\operatorname{expm1}(w),\ \frac{d \operatorname{logit} e}{dw} = -\frac1e;
    \qquad
    k = 2:\ e = \sqrt{-\operatorname{expm1}(w)},\
    \frac{d \operatorname{logit} e}{dw} = \frac{1}{e(1-e)}\cdot\frac{-e^w}{2e}
    = -\frac{1+e}{2e^2},

so :math:`\ln|\det\partial\vartheta/\partial(u, v)| = -\ln e` (k = 1) or
:math:`\ln(1+e) - \ln 2 - 2\ln e` (k = 2).
The walls. Along the ridge the data say nothing, so the posterior in v is set by the prior:
for the default box prior it runs flat from the wall :math:`R = R_{lo}` to the wall
:math:`e = e_{hi}` (:math:`q = q_{lo}`), where it drops to zero. A hard wall ends every HMC
trajectory that reaches it (a divergence), so v is mapped once more, as Stan maps a bounded
parameter (Stan Reference Manual, "Lower and upper bounded scalar"): at fixed u, with
:math:`x_{lo} = \ln(aR_{lo})`, :math:`y_{lo} = \ln(bq_{lo})`,

.. math::

    v_{lo}(u) = -\ln(e^{u-x_{lo}} - 1), \qquad v_{hi}(u) = \ln(e^{u-y_{lo}} - 1),\qquad
    v = v_{lo} + (v_{hi} - v_{lo})\,\sigma(s),

(:math:`x(v_{lo}) = x_{lo}`, :math:`y(v_{hi}) = y_{lo}`), defined for
:math:`u > \operatorname{logaddexp}(x_{lo}, y_{lo})`; with one wall only,
:math:`v = v_{lo} + e^s` or :math:`v_{hi} - e^s`; with none, :math:`v = s`. The map
:math:`(u, s) \to (u, v)` is triangular, so its log-Jacobian is
:math:`\ln\partial v/\partial s = \ln(v_{hi} - v_{lo}) + \ln\sigma(s) + \ln\sigma(-s)` (or
:math:`s`). A flat density in v becomes the smooth logistic density in s. The other bounds
(:math:`R_{hi}`, :math:`e_{lo}`, :math:`q < 1`) lie across the band, not along it, and stay
walls checked on :math:`\vartheta`.

The sampler's target in :math:`\phi` (``u, s`` in place of ``ln R, logit e``; every other
parameter unchanged) is :math:`\ln\pi_\phi(\phi) = \ln\pi_\vartheta(\vartheta(\phi)) +
\ln|\det\partial\vartheta/\partial\phi|` (change of variables), so **the posterior is
unchanged**; draws are mapped back and reported in the user's parameters. Points with
:math:`w \ge 0` (no e in (0, 1)) are outside the support (log density :math:`-\infty`); the
prior bounds of ``rdiss_scale`` and ``e`` are checked on :math:`\vartheta` as before.

The weights. :math:`(a, b)` is the best-determined direction of the data in the values
:math:`(R, q)`: the leading eigenvector of the Gauss–Newton matrix :math:`F = J^T J` of the
normalised residuals, :math:`J = [\partial\rho/\partial R,\ \partial\rho/\partial q]`, at the
least-squares point (its last iterate on a ridge) -- **from the data's sensitivities, not
from the truth**. If only :math:`aR + bq` mattered, :math:`J = g\,(a, b)` and the leading
eigenvector is exactly :math:`\propto (a, b)`. Both components must have the same sign (more
of either dissipation cools the cell); otherwise the split is not the ridge of this problem
and the map is refused. The scale is fixed by :math:`a\hat R + b\hat q = 1` (so
:math:`u \approx 0` at the fit); it does not change the posterior, only where u = 0 lies.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np


__all__ = ["Reparam", "IDENTITY", "REPARAMS", "dissipation", "dissipation_power", "choose",
           "make_dissipation"]

REPARAMS = ("auto", "none", "dissipation")


def _log_expm1(t):
    r""":math:`\ln(e^t - 1)` for :math:`t > 0`, accurate for small and large t (finite, with a
    finite gradient, for every input: ``t`` is clipped to a tiny positive value)."""
    t = jnp.maximum(t, 1e-300)
    big = t > 1.0
    tb = jnp.where(big, t, 2.0)
    ts = jnp.where(big, 0.5, t)
    return jnp.where(big, tb + jnp.log1p(-jnp.exp(-tb)), jnp.log(jnp.expm1(ts)))


@dataclasses.dataclass(frozen=True)
class Reparam:
    r"""A bijection :math:`\phi \mapsto \vartheta` (hashable: part of the compiled program's
    key). ``kind="none"`` is the identity; ``"dissipation"`` replaces the coordinates
    ``i_r`` (ln rdiss_scale) and ``i_e`` (logit e) by (u, s) of the module docstring, with
    ``q = 1 - e**power`` and the walls ``x_lo = ln(a R_lo)``, ``y_lo = ln(b q_lo)`` of the
    prior's support (``-inf``: no wall)."""

    kind: str = "none"
    i_r: int = -1
    i_e: int = -1
    ln_a: float = 0.0
    ln_b: float = 0.0
    power: int = 1
    x_lo: float = -math.inf
    y_lo: float = -math.inf
    u_sd: float = math.nan  # Laplace sd of u (Gauss-Newton), for the first metric

    # --- public: phi = (.., u, .., s, ..) <-> theta
    def to_theta(self, phi):
        phi = jnp.asarray(phi)
        if self.kind == "none":
            return phi
        u, s = phi[..., self.i_r], phi[..., self.i_e]
        return self._uv_to_theta(phi.at[..., self.i_e].set(self._v_of(u, s)))

    def from_theta(self, theta):
        theta = jnp.asarray(theta)
        if self.kind == "none":
            return theta
        uv = self._theta_to_uv(theta)
        u, v = uv[..., self.i_r], uv[..., self.i_e]
        return uv.at[..., self.i_e].set(self._s_of(u, v))

    def valid(self, phi):
        r"""False where :math:`\phi` maps outside the walls or to no e in (0, 1)."""
        phi = jnp.asarray(phi)
        if self.kind == "none":
            return jnp.ones(phi.shape[:-1], bool)
        u, s = phi[..., self.i_r], phi[..., self.i_e]
        uv = phi.at[..., self.i_e].set(self._v_of(u, s))
        return (self._w(uv) < 0.0) & (u > self._u_min())

    def log_det(self, phi):
        r""":math:`\ln|\det\partial\vartheta/\partial\phi|` (module docstring)."""
        phi = jnp.asarray(phi)
        if self.kind == "none":
            return jnp.zeros(phi.shape[:-1], phi.dtype)
        u, s = phi[..., self.i_r], phi[..., self.i_e]
        uv = phi.at[..., self.i_e].set(self._v_of(u, s))
        q = -jnp.expm1(self._w_safe(self._w(uv)))  # 1 - q = e**power
        if self.power == 1:
            ld = -jnp.log(q)
        else:
            ld = jnp.log1p(jnp.sqrt(q)) - jnp.log(2.0) - jnp.log(q)
        return ld + self._log_dv_ds(u, s)

    # --- (u, v) <-> theta
    def _uv_to_theta(self, phi):
        u, v = phi[..., self.i_r], phi[..., self.i_e]
        x = u - jax.nn.softplus(-v)
        w = self._w_safe(u - jax.nn.softplus(v) - self.ln_b)
        if self.power == 1:  # e = 1 - exp(w), logit e = ln e - w
            logit_e = jnp.log(-jnp.expm1(w)) - w
        else:  # e = sqrt(1 - exp(w)), 1 - e = exp(w)/(1 + e)
            e2 = -jnp.expm1(w)
            logit_e = 0.5 * jnp.log(e2) - w + jnp.log1p(jnp.sqrt(e2))
        return phi.at[..., self.i_r].set(x - self.ln_a).at[..., self.i_e].set(logit_e)

    def _theta_to_uv(self, theta):
        lr, le = theta[..., self.i_r], theta[..., self.i_e]
        w = -jax.nn.softplus(le)  # ln(1 - e)
        if self.power == 2:
            w = w + jnp.log1p(jax.nn.sigmoid(le))  # + ln(1 + e)
        x, y = lr + self.ln_a, w + self.ln_b
        return theta.at[..., self.i_r].set(jnp.logaddexp(x, y)).at[..., self.i_e].set(x - y)

    def _w(self, uv):
        return uv[..., self.i_r] - jax.nn.softplus(uv[..., self.i_e]) - self.ln_b

    @staticmethod
    def _w_safe(w):
        # outside the support (w >= 0) the value is discarded; keep it (and its gradient) finite
        return jnp.minimum(w, -1e-12)

    # --- (u, s) <-> (u, v): v between the walls v_lo(u) (R = R_lo) and v_hi(u) (q = q_lo)
    def _u_min(self):
        lo, hi = math.isfinite(self.x_lo), math.isfinite(self.y_lo)
        if lo and hi:
            return float(np.logaddexp(self.x_lo, self.y_lo))
        return self.x_lo if lo else self.y_lo if hi else -math.inf

    def _walls(self, u):
        u = jnp.maximum(u, self._u_min() + 1e-9) if math.isfinite(self._u_min()) else u
        v_lo = -_log_expm1(u - self.x_lo) if math.isfinite(self.x_lo) else None
        v_hi = _log_expm1(u - self.y_lo) if math.isfinite(self.y_lo) else None
        return v_lo, v_hi

    def _v_of(self, u, s):
        v_lo, v_hi = self._walls(u)
        if v_lo is not None and v_hi is not None:
            return v_lo + (v_hi - v_lo) * jax.nn.sigmoid(s)
        if v_lo is not None:
            return v_lo + jnp.exp(s)
        if v_hi is not None:
            return v_hi - jnp.exp(s)
        return s

    def _s_of(self, u, v):
        v_lo, v_hi = self._walls(u)
        if v_lo is not None and v_hi is not None:
            return jnp.log(v - v_lo) - jnp.log(v_hi - v)  # logit of the position in between
        if v_lo is not None:
            return jnp.log(v - v_lo)
        if v_hi is not None:
            return jnp.log(v_hi - v)
        return v

    def _log_dv_ds(self, u, s):
        v_lo, v_hi = self._walls(u)
        if v_lo is not None and v_hi is not None:
            return jnp.log(v_hi - v_lo) + jax.nn.log_sigmoid(s) + jax.nn.log_sigmoid(-s)
        if v_lo is not None or v_hi is not None:
            return s
        return jnp.zeros_like(s)

    # --- start of the chains
    def initial(self, centre, M):
        r"""``(centre, M)`` in :math:`\phi` for the chains' start and first metric, from the
        optimum and the Laplace covariance carried over by the Jacobian: along the ridge the
        data say nothing, so s starts in the middle between the walls (s = 0) with the
        variance :math:`\pi^2/3` of the logistic density that a flat density in v becomes
        (one wall: s = 0, variance 1), uncorrelated with the rest; u gets its Gauss-Newton
        variance ``u_sd**2`` where known (the carried-over Laplace covariance of a
        near-singular fit is capped at the prior's width and would overstate it)."""
        centre, M = np.array(centre, dtype=float), np.array(M, dtype=float)
        if self.kind == "none":
            return centre, M
        k = self.i_e
        both = math.isfinite(self.x_lo) and math.isfinite(self.y_lo)
        walls = math.isfinite(self.x_lo) or math.isfinite(self.y_lo)
        if walls:
            centre[k] = 0.0
        M[k, :] = 0.0
        M[:, k] = 0.0
        M[k, k] = math.pi**2 / 3.0 if both else 1.0
        if math.isfinite(self.u_sd) and self.u_sd > 0:
            j = self.i_r
            M[j, :] = 0.0
            M[:, j] = 0.0
            M[j, j] = self.u_sd**2
        return centre, M

    # --- bookkeeping
    def coordinate_names(self, names) -> list:
        out = list(names)
        if self.kind == "dissipation":
            out[self.i_r] = "u_ln_total_dissipation"
            out[self.i_e] = "s_gas_collisional_split"
        return out

    def to_dict(self, names=None) -> dict:
        if self.kind == "none":
            return dict(kind="none")
        q = "1 - e" if self.power == 1 else "1 - e^2"
        d = dict(kind=self.kind, a=float(np.exp(self.ln_a)), b=float(np.exp(self.ln_b)),
                 q=q, x_lo=_finite_or_none(self.x_lo), y_lo=_finite_or_none(self.y_lo),
                 u_sd=_finite_or_none(self.u_sd),
                 description=f"u = ln(a rdiss_scale + b q), v = ln(a rdiss_scale) - ln(b q), "
                             f"q = {q}, s = logit of v between its walls at the prior's "
                             "lower rdiss_scale and upper e; (a, b): leading eigenvector of "
                             "the Gauss-Newton matrix in (rdiss_scale, q) at the "
                             "least-squares point")
        if names is not None:
            d["coordinates"] = self.coordinate_names(names)
        return d


def _finite_or_none(x):
    return float(x) if math.isfinite(x) else None


IDENTITY = Reparam()


def make_dissipation(names, priors, a: float, b: float, power: int = 1,
                     u_sd: float = math.nan) -> Reparam:
    """The dissipation map with weights ``(a, b)`` and the walls of ``priors`` (the lower
    support bound of ``rdiss_scale`` and the upper one of ``e``; none for an unbounded
    prior)."""
    from .priors import support

    names = tuple(names)
    i_r, i_e = names.index("rdiss_scale"), names.index("e")
    r_lo = support(priors[i_r])[0]  # theta = ln R
    e_hi = support(priors[i_e])[1]  # theta = logit e
    ln_a, ln_b = float(np.log(a)), float(np.log(b))
    x_lo = r_lo + ln_a if math.isfinite(r_lo) else -math.inf
    if math.isfinite(e_hi):
        w = -float(np.logaddexp(0.0, e_hi))  # ln(1 - e_hi)
        if power == 2:
            w += float(np.log1p(1.0 / (1.0 + np.exp(-e_hi))))
        y_lo = w + ln_b
    else:
        y_lo = -math.inf
    return Reparam("dissipation", i_r, i_e, ln_a, ln_b, int(power), float(x_lo), float(y_lo),
                   float(u_sd))


def _gauss_newton_rq(model, params, data, names, fit, backend, column, power):
    """:math:`F = J^T J` in the values ``(rdiss_scale, q = 1 - e**power)`` at the fit's
    point."""
    from . import forward
    from .measured import model_matrix
    from .parameters import jacobian_columns, set_values

    i_r, i_e = names.index("rdiss_scale"), names.index("e")
    p = set_values(params, names, np.asarray(fit.values, dtype=float))
    ev = forward.evaluate(model, p, fit.Y, fit.z, column=column, backend=backend)
    if not bool(ev.ok):
        raise ValueError("the steady solve at the least-squares point failed")
    W = model_matrix(model, data)
    J = W @ np.asarray(jacobian_columns(ev.jac, names)) / np.asarray(data.sigma)[:, None]
    e = float(fit.values[i_e])
    dq_de = -1.0 if power == 1 else -2.0 * e
    Jrq = np.column_stack([J[:, i_r], J[:, i_e] / dq_de])
    return Jrq.T @ Jrq


def dissipation(model, params, data, names, fit, *, priors=(), backend=None,
                column: str = "sqrtT_over_dU") -> Reparam:
    """The (u, v) map for ``names`` (which must hold ``rdiss_scale`` and ``e``), with (a, b)
    from the Gauss–Newton matrix at ``fit`` (module docstring). ``ValueError`` if the map does
    not fit the problem (no such parameters, or the leading direction mixes signs)."""
    from .forward import COUETTE

    names = tuple(names)
    if "rdiss_scale" not in names or "e" not in names:
        raise ValueError("--reparam dissipation needs both rdiss_scale and e sampled")
    i_r, i_e = names.index("rdiss_scale"), names.index("e")
    power = dissipation_power(model)
    F = _gauss_newton_rq(model, params, data, names, fit, backend or COUETTE, column, power)
    if not np.all(np.isfinite(F)):
        raise ValueError("the Gauss-Newton matrix at the least-squares point is not finite")
    lam, V = np.linalg.eigh(0.5 * (F + F.T))
    a, b = V[:, -1]
    if not a * b > 0:
        raise ValueError(f"the best-determined direction of the data in (rdiss_scale, q) "
                         f"is ({a:.3g}, {b:.3g}): not a sum of the two dissipation rates, so the "
                         "dissipation coordinates do not describe this posterior")
    a, b = abs(a), abs(b)
    R, q = float(fit.values[i_r]), 1.0 - float(fit.values[i_e]) ** power
    s = a * R + b * q
    # u = ln(aR + bq) - ln s with aR + bq = s at the fit: sd(u) = sd(aR + bq)/s, and the
    # information on aR + bq along the unit vector (a, b) is lam (the leading eigenvalue)
    u_sd = 1.0 / (np.sqrt(lam[-1]) * s) if lam[-1] > 0 else math.nan
    from .priors import priors_for

    return make_dissipation(names, priors_for(names, priors), a / s, b / s, power, u_sd)


def dissipation_power(model) -> int:
    """``k`` of :math:`q = 1 - e^k` in the model's collisional dissipation: 2 for the ``lun``
    form, else 1 (Jenkins & Richman 1985; also a model without closures, e.g. the linear
    check model)."""
    kt = getattr(model, "kt", None)
    return 2 if getattr(kt, "dissipation", "") == "lun" else 1


def choose(kind: str, model, params, data, names, fit, *, priors=(), backend=None,
           column: str = "sqrtT_over_dU") -> tuple[Reparam, str]:
    """``(reparam, note)`` for ``kind`` in :data:`REPARAMS`. ``"auto"``: the dissipation
    coordinates when both ``rdiss_scale`` and ``e`` are sampled and the map fits (else the
    identity, with the reason in ``note``); ``"dissipation"``: that map or ``ValueError``."""
    if kind not in REPARAMS:
        raise ValueError(f"reparam={kind!r} must be one of {', '.join(REPARAMS)}")
    names = tuple(names)
    if kind == "none" or (kind == "auto" and not {"rdiss_scale", "e"} <= set(names)):
        return IDENTITY, ""
    try:
        return dissipation(model, params, data, names, fit, priors=priors, backend=backend,
                           column=column), ""
    except ValueError as exc:
        if kind == "dissipation":
            raise
        return IDENTITY, f"dissipation coordinates not used: {exc}"
