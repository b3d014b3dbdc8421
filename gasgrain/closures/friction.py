r"""Sphere-sphere friction through an effective normal restitution (PHYSICS.md §3.4).

Friction enters the kinetic theory only through the collisional dissipation, in which the
normal restitution $e$ is replaced by $e_{\mathrm{eff}}(e, \mu_f)$:

- ``form="first_order"`` (default, [C1], P1's text; Zhang 1993):
  $e_{\mathrm{eff}} = e - \frac{\pi}{2}\mu_f$;
- ``form="exp_fit"`` (option, [R], wide-range fit attributed to Jenkins & Zhang 2002):
  $e_{\mathrm{eff}} = e - \frac32\mu_f\,e^{-3\mu_f}$.

For $(e, \mu_f) = (0.95, 0.1)$: 0.7929 (default) and 0.8389 (option). How the tangential
restitution $\beta_0$ enters is unknown ([?]); it is kept as a parameter of the wall models.

References
----------
.. [1] C. Zhang, "Kinetic theory for rapid granular flows", PhD thesis, Cornell University
   (1993).
.. [2] J. T. Jenkins and C. Zhang, "Kinetic theory for identical, frictional, nearly elastic
   spheres", Phys. Fluids 14, 1228 (2002). doi:10.1063/1.1449466
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

from ._safe import as_float


__all__ = ["effective_restitution", "FRICTION_FORMS"]

FRICTION_FORMS = ("first_order", "exp_fit")


@functools.partial(jax.jit, static_argnames=('form',))
def effective_restitution(e, mu_f, form="first_order"):
    r"""Effective normal restitution of frictional spheres [-].

    Parameters
    ----------
    e : array_like
        Normal restitution [-], $0 < e \le 1$.
    mu_f : array_like
        Coulomb friction coefficient [-], $\mu_f \ge 0$ (small: both forms are expansions
        for nearly elastic, slightly frictional spheres).
    form : {"first_order", "exp_fit"}
        Static choice, see the module docstring.

    Returns
    -------
    e_eff : Array
        Effective restitution [-], to be used in the collisional dissipation only. It reduces
        to ``e`` at ``mu_f = 0`` for both forms. It is not clipped: the first-order form
        becomes negative for $\mu_f > 2e/\pi$, outside its range of validity.

    Examples
    --------
    >>> round(float(effective_restitution(0.95, 0.1)), 4)
    0.7929
    >>> round(float(effective_restitution(0.95, 0.1, form="exp_fit")), 4)
    0.8389
    """
    e, mu_f = as_float(e), as_float(mu_f)
    if form == "first_order":
        return e - 0.5 * math.pi * mu_f
    if form == "exp_fit":
        return e - 1.5 * mu_f * jnp.exp(-3.0 * mu_f)
    raise ValueError(f"unknown friction form {form!r}; valid: {FRICTION_FORMS}")
