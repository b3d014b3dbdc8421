r"""P1 Fig. 3: how much the temperature profile moves when :math:`R_{diss}` changes by ±20 %.

P1 (Louge et al., microgravity Couette cell; Fig. 3) plots the relative variation of the
depth-averaged profile :math:`y = \sqrt{T}/\Delta U` when Sangani's :math:`R_{diss}` (P1 Eqs.
7–8, docs/physics.md §4.1 [C2]) is multiplied by :math:`1 \pm \delta`, :math:`\delta = 0.2`, at the
Fig. 2 conditions (docs/physics.md §5.2) with :math:`\bar\nu` = 0.05 and 0.40, to ask whether
measured profiles determine :math:`R_{diss}` at St ≈ 50. Here it is computed two ways:

- **re-solved**: :math:`\Delta_\pm(r) = y(r; (1\pm\delta)R)/y(r; R) - 1` from two more steady
  solves (``rdiss_scale`` = :math:`1 \pm \delta`);
- **first order**: :math:`\Delta^{(1)}_\pm(r) = \pm\delta\, S(r)`,
  :math:`S = \partial\ln y/\partial\ln R_{diss}` from implicit differentiation at the base
  point (:mod:`inference.sensitivity`).

Their difference is second order: with :math:`S_2 = \partial^2\ln y/\partial(\ln R)^2`,
:math:`\Delta_\pm - \Delta^{(1)}_\pm = \tfrac12(S^2 + S_2 - S)\,\delta^2 + O(\delta^3)`
(expand :math:`\exp[\ln y((1\pm\delta)R) - \ln y(R)]` in :math:`\ln(1\pm\delta)`), so it
shrinks by about 4 when :math:`\delta` is halved; the tests check that order.

On the 2D (r, z) cell (P1 computed Fig. 3 on its 2D solution) :math:`y` is the depth average
of :math:`\sqrt{T}/\Delta U` at each radial cell centre, and :math:`S` comes from the tangent
solves at the 2D root; nothing else changes. :attr:`Fig3Case.r_max_response` says where along
r the re-solved response is largest -- the radius a measurement of :math:`R_{diss}` should
look at.

Validity. Given the scene (``fig3_cases(..., scene=scene)``), each of the three states of a
case (base, :math:`(1\pm\delta)R_{diss}`) gets the validity block ``gasgrain solve`` reports
for a solution (:func:`inference.forward.state_validity`): :attr:`Fig3Case.validity` is the
base state's block, :attr:`Fig3Case.resolved_validity` those of the two re-solves, and
:attr:`Fig3Case.at_packing_limit` says whether any of the three reaches the packing limit (a
jammed layer, where the relative variation is not a prediction), and
:attr:`Fig3Case.base_at_packing_limit` whether the base state does.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from . import forward
from .parameters import jacobian_columns, set_values, stack_params


__all__ = ["Fig3Case", "fig3_cases"]


@dataclasses.dataclass
class Fig3Case:
    """One mean solid fraction of Fig. 3 (numpy arrays over the interior cells)."""

    nu_mean: float
    delta: float
    r_over_d: np.ndarray
    y: np.ndarray  # base profile sqrt(T)/dU
    resolved_plus: np.ndarray  # y((1+delta)R)/y(R) - 1
    resolved_minus: np.ndarray
    first_order_plus: np.ndarray  # +delta S
    first_order_minus: np.ndarray
    sensitivity: np.ndarray  # S = dln y / dln R_diss
    converged: bool
    validity: dict | None = None  # validity block of the base state (None: not assessed)
    resolved_validity: dict = dataclasses.field(default_factory=dict)  # "plus", "minus"

    @property
    def packing_states(self) -> list[str]:
        """Which of the states (``base``, ``plus``, ``minus``) reach the packing limit."""
        blocks = {"base": self.validity, **self.resolved_validity}
        return [k for k, b in blocks.items()
                if b is not None and b["criteria"]["packing"]["violated"]]

    @property
    def at_packing_limit(self) -> bool:
        """True when any of the three states reaches the packing limit somewhere."""
        return bool(self.packing_states)

    @property
    def base_at_packing_limit(self) -> bool:
        """True when the base state itself reaches the packing limit."""
        return "base" in self.packing_states

    @property
    def packing_r_intervals(self) -> list:
        """r/d intervals where the packing criterion is violated, over the three states."""
        blocks = [self.validity, *self.resolved_validity.values()]
        return [list(map(float, iv)) for b in blocks if b is not None
                and b["criteria"]["packing"]["violated"]
                for iv in b["criteria"]["packing"]["r_intervals"]]

    @property
    def max_abs_difference(self) -> float:
        """max over r and both signs of |re-solved - first order| (absolute, in units of y)."""
        return float(max(np.max(np.abs(self.resolved_plus - self.first_order_plus)),
                         np.max(np.abs(self.resolved_minus - self.first_order_minus))))

    @property
    def r_max_response(self) -> float:
        """r/d of the largest |re-solved relative variation| (either sign of delta)."""
        a = np.maximum(np.abs(self.resolved_plus), np.abs(self.resolved_minus))
        return float(self.r_over_d[int(np.argmax(a))])

    @property
    def max_abs_variation(self) -> float:
        """max over r and both signs of |re-solved relative variation|."""
        return float(max(np.max(np.abs(self.resolved_plus)),
                         np.max(np.abs(self.resolved_minus))))

    def summary(self) -> dict:
        return dict(
            nu_mean=self.nu_mean, delta=self.delta, converged=self.converged,
            max_abs_relative_variation=self.max_abs_variation,
            r_over_d_of_max_response=self.r_max_response,
            max_response_plus=float(self.resolved_plus[np.argmax(np.abs(self.resolved_plus))]),
            max_response_minus=float(
                self.resolved_minus[np.argmax(np.abs(self.resolved_minus))]),
            max_abs_difference_resolved_vs_first_order=self.max_abs_difference,
            difference_over_variation=self.max_abs_difference / max(self.max_abs_variation,
                                                                    1e-300),
            sensitivity_range=[float(self.sensitivity.min()), float(self.sensitivity.max())],
            at_packing_limit=self.at_packing_limit, packing_states=self.packing_states,
            base_at_packing_limit=self.base_at_packing_limit,
            validity=self.validity,
            resolved_validity={k: v for k, v in self.resolved_validity.items()},
        )


def fig3_cases(model, params, nu_values=(0.05, 0.40), delta: float = 0.2, *,
               chunk: int = 8, progress: bool = False,
               backend=forward.COUETTE, scene=None) -> list[Fig3Case]:
    """Fig. 3 for each ``nu_values`` at the cell ``model, params`` (module docstring).

    ``params.rdiss_scale`` is the base multiplier (1 = Sangani's value). All ``3 len(nu)``
    solves run as one batch (cold, sharded, continuation repair). With ``scene`` (the
    scene of ``model``), the validity block of every converged state is computed
    (:attr:`Fig3Case.validity`, :attr:`Fig3Case.resolved_validity`).
    """
    if not 0.0 < delta < 1.0:
        raise ValueError(f"delta={delta} must be in (0, 1)")
    R0 = float(params.rdiss_scale)
    members = []
    for nu in nu_values:
        p = set_values(params, ("nu_mean",), jnp.asarray([float(nu)]))
        for f in (1.0, 1.0 + delta, 1.0 - delta):
            members.append(set_values(p, ("rdiss_scale",), jnp.asarray([R0 * f])))
    pb = stack_params(members)
    ev = forward.evaluate_batch(model, pb, chunk=chunk, progress=progress, backend=backend,
                                wrt=forward.jacobian_choice(model, ("rdiss_scale",)))
    S_all = np.asarray(jacobian_columns(ev.jac, ("rdiss_scale",)))[..., 0] * R0 / ev.y
    cases = []
    for k, nu in enumerate(nu_values):
        i0, ip, im = 3 * k, 3 * k + 1, 3 * k + 2
        p0 = jax.tree.map(lambda a: a[i0], pb)
        r = np.asarray(backend.observables(model, p0, ev.Y[i0], ev.z[i0])["r_over_d"])
        y0 = ev.y[i0]
        S = S_all[i0]
        blocks = {}
        if scene is not None:
            for key, i in (("base", i0), ("plus", ip), ("minus", im)):
                blocks[key] = _validity(scene, model, pb, ev, i)
        cases.append(Fig3Case(
            nu_mean=float(nu), delta=float(delta), r_over_d=r, y=y0,
            resolved_plus=ev.y[ip] / y0 - 1.0, resolved_minus=ev.y[im] / y0 - 1.0,
            first_order_plus=delta * S, first_order_minus=-delta * S, sensitivity=S,
            converged=bool(ev.ok[i0] and ev.ok[ip] and ev.ok[im]),
            validity=blocks.get("base"),
            resolved_validity={k: blocks[k] for k in ("plus", "minus") if k in blocks},
        ))
    return cases


def _validity(scene, model, pb, ev, i):
    """The validity block of batch member ``i`` (None when it did not converge)."""
    if not bool(ev.ok[i]):
        return None
    p = jax.tree.map(lambda a: a[i], pb)
    return forward.state_validity(scene, model, p, ev.Y[i], ev.z[i]).block
