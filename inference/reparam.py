r"""Sampling coordinates for the posterior: the (gas, collisional) dissipation split.

Why. At small solid fraction the steady granular temperature is set by the balance of shear
work against dissipation, and two sinks act on the same fluctuation energy: the gas, the
viscous dissipation :math:`\Phi_v = 3\rho_s\nu T R_{diss}/\tau_s` of Sangani, Mo, Tsao & Koch
(1996, JFM 313, 309; the paper's Eqs. 7-8) scaled by ``rdiss_scale`` :math:`R`, and inelastic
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
The sampler's target in :math:`\phi` (``u, v`` in place of ``ln R, logit e``; every other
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

import jax
import jax.numpy as jnp
import numpy as np


__all__ = ["Reparam", "IDENTITY", "REPARAMS", "dissipation", "dissipation_power", "choose"]

REPARAMS = ("auto", "none", "dissipation")


@dataclasses.dataclass(frozen=True)
class Reparam:
    r"""A bijection :math:`\phi \mapsto \vartheta` (hashable: part of the compiled program's
    key). ``kind="none"`` is the identity; ``"dissipation"`` replaces the coordinates
    ``i_r`` (ln rdiss_scale) and ``i_e`` (logit e) by (u, v) of the module docstring, with
    ``q = 1 - e**power``."""

    kind: str = "none"
    i_r: int = -1
    i_e: int = -1
    ln_a: float = 0.0
    ln_b: float = 0.0
    power: int = 1

    # --- the map and its Jacobian (jax; last axis = parameters)
    def to_theta(self, phi):
        phi = jnp.asarray(phi)
        if self.kind == "none":
            return phi
        u, v = phi[..., self.i_r], phi[..., self.i_e]
        x = u - jax.nn.softplus(-v)
        w = self._w_safe(u - jax.nn.softplus(v) - self.ln_b)
        if self.power == 1:  # e = 1 - exp(w), logit e = ln e - w
            logit_e = jnp.log(-jnp.expm1(w)) - w
        else:  # e = sqrt(1 - exp(w)), 1 - e = exp(w)/(1 + e)
            e2 = -jnp.expm1(w)
            logit_e = 0.5 * jnp.log(e2) - w + jnp.log1p(jnp.sqrt(e2))
        return phi.at[..., self.i_r].set(x - self.ln_a).at[..., self.i_e].set(logit_e)

    def from_theta(self, theta):
        theta = jnp.asarray(theta)
        if self.kind == "none":
            return theta
        lr, le = theta[..., self.i_r], theta[..., self.i_e]
        w = -jax.nn.softplus(le)  # ln(1 - e)
        if self.power == 2:
            w = w + jnp.log1p(jax.nn.sigmoid(le))  # + ln(1 + e)
        x, y = lr + self.ln_a, w + self.ln_b
        return theta.at[..., self.i_r].set(jnp.logaddexp(x, y)).at[..., self.i_e].set(x - y)

    def valid(self, phi):
        r"""False where :math:`\phi` maps to no e in (0, 1) (:math:`w \ge 0`)."""
        phi = jnp.asarray(phi)
        if self.kind == "none":
            return jnp.ones(phi.shape[:-1], bool)
        return self._w(phi) < 0.0

    def log_det(self, phi):
        r""":math:`\ln|\det\partial\vartheta/\partial\phi|` (module docstring)."""
        phi = jnp.asarray(phi)
        if self.kind == "none":
            return jnp.zeros(phi.shape[:-1], phi.dtype)
        q = -jnp.expm1(self._w_safe(self._w(phi)))  # 1 - q = e**power
        if self.power == 1:
            return -jnp.log(q)
        e = jnp.sqrt(q)
        return jnp.log1p(e) - jnp.log(2.0) - jnp.log(q)

    def _w(self, phi):
        return phi[..., self.i_r] - jax.nn.softplus(phi[..., self.i_e]) - self.ln_b

    @staticmethod
    def _w_safe(w):
        # outside the support (w >= 0) the value is discarded; keep it (and its gradient) finite
        return jnp.minimum(w, -1e-12)

    # --- bookkeeping
    def coordinate_names(self, names) -> list:
        out = list(names)
        if self.kind == "dissipation":
            out[self.i_r] = "u_ln_total_dissipation"
            out[self.i_e] = "v_ln_gas_over_collisional"
        return out

    def to_dict(self, names=None) -> dict:
        if self.kind == "none":
            return dict(kind="none")
        q = "1 - e" if self.power == 1 else "1 - e^2"
        d = dict(kind=self.kind, a=float(np.exp(self.ln_a)), b=float(np.exp(self.ln_b)),
                 q=q, description=f"u = ln(a rdiss_scale + b q), v = ln(a rdiss_scale) - "
                                  f"ln(b q), q = {q}; (a, b): leading eigenvector of the "
                                  "Gauss-Newton matrix in (rdiss_scale, q) at the "
                                  "least-squares point")
        if names is not None:
            d["coordinates"] = self.coordinate_names(names)
        return d


IDENTITY = Reparam()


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


def dissipation(model, params, data, names, fit, *, backend=None,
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
    return Reparam("dissipation", i_r, i_e, float(np.log(a / s)), float(np.log(b / s)), power)


def dissipation_power(model) -> int:
    """``k`` of :math:`q = 1 - e^k` in the model's collisional dissipation: 2 for the ``lun``
    form, else 1 (Jenkins & Richman 1985; also a model without closures, e.g. the linear
    check model)."""
    kt = getattr(model, "kt", None)
    return 2 if getattr(kt, "dissipation", "") == "lun" else 1


def choose(kind: str, model, params, data, names, fit, *, backend=None,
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
        return dissipation(model, params, data, names, fit, backend=backend,
                           column=column), ""
    except ValueError as exc:
        if kind == "dissipation":
            raise
        return IDENTITY, f"dissipation coordinates not used: {exc}"
