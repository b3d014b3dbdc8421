r"""Experiment design: how much a measured profile says about :math:`R_{diss}`, k1 and e.

For a profile measured at the cell centres with independent Gaussian errors
:math:`\sigma_i = s_{rel}\,y_i + s_{abs}` (relative and absolute parts, in units of ΔU), the
Fisher information about :math:`q = (\ln p_1, \ldots, \ln p_P)` is

.. math::

    F_{kl} = \sum_i \frac{1}{\sigma_i^2}\frac{\partial y_i}{\partial q_k}
    \frac{\partial y_i}{\partial q_l}, \qquad
    \frac{\partial y_i}{\partial q_k} = p_k \frac{\partial y_i}{\partial p_k} = y_i S_{ik}

(Fisher 1925; for least squares the Gauss–Newton matrix :math:`J^TJ` of
:mod:`inference.fit`), with :math:`S` the normalised sensitivities of
:mod:`inference.sensitivity`. The Cramér–Rao bound on the relative error of the target
parameter is :math:`1/\sqrt{F_{tt}}` when every other parameter is known (*conditional*) and
:math:`\sqrt{(F^{-1})_{tt}}` when the others (``names`` without the target) are fitted too
(*marginal*). With purely relative errors the information depends on the profile only through
:math:`S`; an absolute part penalises cold (low-T) profiles.

:func:`fisher_map` evaluates both over a grid of Stokes numbers and mean solid fractions (one
batched, sharded sweep), and reports for each :math:`\bar\nu` the St of largest marginal
information, and the bound at St = 50, the value at which P1 (Fig. 3 discussion) argues that
profiles suffice to determine :math:`R_{diss}`: we call :math:`R_{diss}` *determined* when a
±20 % change is a 2σ effect, :math:`2\sqrt{(F^{-1})_{tt}} \le \ln 1.2`.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from . import forward
from .parameters import expand_names, get_values, jacobian_columns, set_values, stack_params


__all__ = ["FisherMap", "fisher_information", "fisher_map"]

DETECT = float(np.log(1.2))  # a 20 % change of the target, in ln p


def fisher_information(y, dy_dlnp, noise_rel: float, noise_abs: float = 0.0) -> np.ndarray:
    """:math:`F = J^T \\Sigma^{-1} J` for profiles ``y`` (``batch + (n,)``) and Jacobians
    ``dy_dlnp`` (``batch + (n, P)``); returns ``batch + (P, P)``."""
    sigma = noise_rel * np.asarray(y) + noise_abs
    Jw = np.asarray(dy_dlnp) / sigma[..., None]
    return np.einsum("...ik,...il->...kl", Jw, Jw)


@dataclasses.dataclass
class FisherMap:
    """Fisher information over ``(nu_values, stokes_values)`` (numpy arrays, axes nu, St)."""

    names: tuple
    target: str
    nu_values: np.ndarray
    stokes_values: np.ndarray
    noise_rel: float
    noise_abs: float
    F: np.ndarray  # (n_nu, n_st, P, P)
    ok: np.ndarray  # (n_nu, n_st)

    @property
    def rel_error_conditional(self) -> np.ndarray:
        t = self.names.index(self.target)
        with np.errstate(divide="ignore"):
            return 1.0 / np.sqrt(self.F[..., t, t])

    @property
    def rel_error_marginal(self) -> np.ndarray:
        t = self.names.index(self.target)
        out = np.full(self.ok.shape, np.inf)
        for idx in np.ndindex(self.ok.shape):
            try:
                c = np.linalg.inv(self.F[idx])[t, t]
                out[idx] = np.sqrt(c) if c > 0 else np.inf
            except np.linalg.LinAlgError:
                pass
        return out

    def summary(self) -> dict:
        """Best St per nu (largest marginal information), and the bounds at St = 50."""
        marg, cond = self.rel_error_marginal, self.rel_error_conditional
        rows = []
        for a, nu in enumerate(self.nu_values):
            m = np.where(self.ok[a], marg[a], np.inf)
            b = int(np.argmin(m))
            at50 = {}
            if self.stokes_values.min() <= 50 <= self.stokes_values.max():
                lst = np.log(self.stokes_values)
                o = np.argsort(lst)
                e50 = float(np.exp(np.interp(np.log(50.0), lst[o], np.log(m[o]))))
                c50 = float(np.exp(np.interp(np.log(50.0), lst[o], np.log(cond[a][o]))))
                at50 = dict(rel_error_marginal=e50, rel_error_conditional=c50,
                            determined=bool(2 * e50 <= DETECT))
            rows.append(dict(nu_mean=float(nu), best_stokes=float(self.stokes_values[b]),
                             best_rel_error_marginal=float(m[b]), at_stokes_50=at50))
        return dict(target=self.target, names=list(self.names), noise_rel=self.noise_rel,
                    noise_abs=self.noise_abs, criterion="2 sigma(ln p) <= ln 1.2", cases=rows)


def fisher_map(model, params, names=("rdiss_scale", "e"), target: str = "rdiss_scale", *,
               stokes_values=(10, 20, 50, 100, 200, 500), nu_values=(0.05, 0.2),
               noise_rel: float = 0.02, noise_abs: float = 0.0, chunk: int = 8,
               progress: bool = False, backend=forward.COUETTE) -> FisherMap:
    """Fisher information about ``ln(names)`` over a (nu_mean, stokes) grid (module docstring).

    The grid is solved as one batch; within each nu the Stokes numbers run from the largest
    down, so members whose cold solve fails are continued from a drier neighbour.
    """
    names = expand_names(names)
    if target not in names:
        raise ValueError(f"target '{target}' must be among names {names}")
    st = np.sort(np.asarray(stokes_values, dtype=float))[::-1]
    nus = np.asarray(nu_values, dtype=float)
    members = [set_values(params, ("nu_mean", "stokes"), jnp.asarray([nu, s]))
               for nu in nus for s in st]
    pb = stack_params(members)
    ev = forward.evaluate_batch(model, pb, chunk=chunk, progress=progress, backend=backend,
                                wrt=forward.jacobian_choice(model, names))
    p = np.asarray(get_values(pb, names))
    J = np.asarray(jacobian_columns(ev.jac, names)) * p[:, None, :]
    F = fisher_information(ev.y, J, noise_rel, noise_abs)
    shape = (nus.size, st.size)
    return FisherMap(names, target, nus, st, float(noise_rel), float(noise_abs),
                     F.reshape(shape + F.shape[-2:]), ev.ok.reshape(shape))
