r"""Flat frictional side walls (docs/physics.md §6.2; Jenkins 1992; Jenkins & Louge 1997).

Same conventions as :mod:`gasgrain.walls.bumpy`: ``s_ratio`` = S/N signed like the slip ``v``
(the wall force on the flow is :math:`-S` along the slip), ``d_ratio`` = :math:`D/(N\sqrt T)`,
and the flux of fluctuation energy into the flow is :math:`Q = S v - D`.

Models
------
``"quadrature"`` (default, [R])
    The collision average of docs/physics.md §6.1 at :math:`\theta_b = 0` with friction:
    Maxwellian with mean slip at the wall, each contact sliding or sticking (Jenkins 1992
    impulse law);
    it contains the all-sliding and all-sticking limits below and the blend between them.
``"sliding"`` ([C2] for Q; MFiX "Jenkins small frictional limit", P2 Eq. A3 dilute form)
    :math:`S = \mu_w N\,\mathrm{sgn}(v)` and

    .. math:: Q = \tfrac38\sqrt{3T}\,N\left[\tfrac72\mu_w^2(1 + e_w) - (1 - e_w)\right].

    Split used here: ``S v`` is the slip work :math:`\mu_w N|v|`, so
    :math:`D = S v - Q = \mu_w N |v| - Q`, i.e.
    :math:`D/(N\sqrt T) = \mu_w|\xi| - \tfrac38\sqrt3[\tfrac72\mu_w^2(1+e_w) - (1-e_w)]`.
    This ``D`` holds the frictional dissipation of the sliding contacts net of the energy
    they put into particle spin (the :math:`\mu_w^2` term); it can be negative at small slip
    when :math:`\tfrac72\mu_w^2(1+e_w) > 1-e_w`. ``sgn`` is smoothed,
    :math:`\xi/\sqrt{\xi^2 + \delta^2}` with ``delta = sign_width`` (default 1e-2 in
    :math:`\xi`), so that the Newton residual stays differentiable at zero slip.
``"sticking"`` ([R], docs/physics.md §6.2 "all sticking")
    :math:`S/N = \tfrac27(1+\beta_0)\sqrt{2/\pi}\,\xi/(1+e_w)`; with the same Maxwellian,
    :math:`D/(N\sqrt T) = (1-e_w)\sqrt{2/\pi}
    + \tfrac27(1-\beta_0^2)(\xi^2+2s^2)/((1+e_w)\sqrt{2\pi})`, with :math:`s^2 = 1`
    (``"translational_only"``) or :math:`1 + \tfrac52\Theta/T` (``"spin_fluctuation"``).
    It is the :math:`\mu_w \to \infty` limit of ``"quadrature"``.

Agreement of ``"sliding"`` and ``"quadrature"``: all contacts slide when the tangential speed
is large against the normal one, i.e. at large slip :math:`|\xi| \gg \mu_w(1+e_w)/\alpha`.
There the quadrature gives (derivation in ``tests/walls/test_flat.py``; with spin replace
:math:`\xi^{-2}` by :math:`s^2\xi^{-2}`) :math:`S/N = \mu_w(1 - \xi^{-2}/2 + \dots)` and
:math:`Q/(N\sqrt T) = \sqrt{2/\pi}[\tfrac72\mu_w^2(1+e_w) - (1-e_w)] - \mu_w/|\xi|
+ O(\xi^{-3})`:
the same bracket as JL97, but with the Maxwellian collision factor
:math:`\sqrt{2/\pi} = 0.798` where JL97 has :math:`\tfrac38\sqrt3 = 0.650` (their dense-gas
collision frequency). ``collision_factor`` selects the factor of ``"sliding"``
(default JL97/MFiX).

Spin and the zero-slip comparison with JL97 (docs/physics.md §6.5)
-------------------------------------------------------------------
``contact_model`` selects the tangential contact velocity of ``"quadrature"`` and
``"sticking"``: ``"translational_only"`` (spin neglected, default for now) or
``"spin_fluctuation"`` (Maxwellian spin of rotational temperature :math:`\Theta`, which widens
each tangential component to variance :math:`s^2T`, :math:`s^2 = 1 + \tfrac52\Theta/T`).
If every contact slides, the Maxwellian average is closed-form at any slip (tested):
:math:`S/N = \mu_w\langle g_1/|g|\rangle` and
:math:`D/(N\sqrt T) = \mu_w\langle|g|\rangle + \sqrt{2/\pi}[(1-e_w) -
\tfrac72\mu_w^2(1+e_w)]` (Rice moments of :math:`g_t \sim N((\xi, 0), s^2 I)`), so that
:math:`Q = Sv - D` contains :math:`\mu_w(\xi\langle g_1/|g|\rangle - \langle|g|\rangle)
\to -\mu_w s^2/|\xi|` at large slip, where JL97's slip-independent flux is recovered (same
bracket). At zero slip the term :math:`\mu_w\langle|g|\rangle = \mu_w s\sqrt{\pi/2}` is
the work of sliding friction against the fluctuating contact velocity; the JL97 form,
derived for contacts that all slide in the direction of a large slip, does not have it. At
:math:`(e_w, \mu_w, \beta_0) = (0.85, 0.1, 0.4)` and zero slip, :math:`D/(N\sqrt T)` is
0.0554 for ``"sliding"`` (JL97), 0.198 for ``"quadrature"`` with ``"translational_only"``,
0.218 with ``"spin_fluctuation"`` at the slaved :math:`\Theta/T = 0.145` of P1's grains and
0.304 at equipartition (:math:`\Theta = T`); frictionless: 0.120.

References
----------
1. J. T. Jenkins, "Boundary conditions for rapid granular flow: flat, frictional walls",
   J. Appl. Mech. 59, 120 (1992). doi:10.1115/1.2899416
2. J. T. Jenkins and M. Y. Louge, "On the flux of fluctuation energy in a collisional grain
   flow at a flat, frictional wall", Phys. Fluids 9, 2835 (1997), Eq. 3. doi:10.1063/1.869396
3. MFiX 21.3.2, ``model/bc_theta.f`` (``JENKINS`` branch: ``HW``, ``CW``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._collision import broadcast_flat, wall_ratios
from ._contact import contact_spread


__all__ = ["flat_wall_ratios", "JENKINS_LOUGE_FACTOR", "MAXWELLIAN_FACTOR"]

JENKINS_LOUGE_FACTOR = 0.375 * np.sqrt(3.0)  # (3/8) sqrt(3), JL97 Eq. 3 / MFiX
MAXWELLIAN_FACTOR = np.sqrt(2.0 / np.pi)  # D/(N sqrt T) of the Maxwellian model at e_w = 0


def quadrature_group(xi, *, e_w, mu_w, beta0_w, contact_model="translational_only",
                     spin_ratio=None):
    """``(shape, group)``: the inputs of the ``"quadrature"`` model of
    :func:`flat_wall_ratios` as one group of ``walls._collision.joint_wall_ratios`` (the
    collision average at theta_b = 0, one contact; flat 1-D arrays)."""
    sr = 0.0 if spin_ratio is None else spin_ratio
    shape, (xi_f, e_f, mu_f, b0_f, sr_f) = broadcast_flat(xi, e_w, mu_w, beta0_w, sr)
    scale = contact_spread(contact_model, None if spin_ratio is None else sr_f, xi_f)
    return shape, (xi_f, jnp.zeros_like(xi_f), e_f, mu_f, b0_f, scale, 1, True)


@functools.partial(jax.jit, static_argnames=("model", "contact_model", "n_r"))
def flat_wall_ratios(
    xi,
    *,
    e_w,
    mu_w,
    beta0_w,
    model="quadrature",
    contact_model="translational_only",
    spin_ratio=None,
    n_r=32,
    sign_width=1.0e-2,
    collision_factor=JENKINS_LOUGE_FACTOR,
):
    r"""Shear and dissipation ratios of a flat frictional wall at slip :math:`\xi = v/\sqrt T`.

    Parameters
    ----------
    xi : array_like
        Slip over thermal speed [-], any sign; tested on [-50, 50].
    e_w : array_like
        Normal restitution of sphere-wall impacts, in (0, 1].
    mu_w : array_like
        Coulomb friction of the wall, >= 0.
    beta0_w : array_like
        Tangential restitution of sticking impacts, in [-1, 1] (``"quadrature"``,
        ``"sticking"``; unused by ``"sliding"``).
    model : {"quadrature", "sliding", "sticking"} (static)
        See the module docstring.
    contact_model : {"translational_only", "spin_fluctuation"} (static)
        Tangential contact velocity of ``"quadrature"`` and ``"sticking"`` (see
        :func:`gasgrain.walls.bumpy.bumpy_wall_ratios`): spin neglected (default for now), or
        a Maxwellian spin fluctuation of rotational temperature ``spin_ratio`` x T, which
        widens the tangential contact velocity to variance :math:`s^2 T`,
        :math:`s^2 = 1 + \tfrac52\Theta/T`. Unused by ``"sliding"`` (whose flux has no
        contact-speed term).
    spin_ratio : array_like, optional
        :math:`\Theta/T` >= 0, required by ``"spin_fluctuation"``.
    n_r : int (static)
        Gauss–Legendre nodes in the tangential contact speed (``"quadrature"``).
    sign_width : float
        Smoothing width :math:`\delta` of ``sgn`` in ``"sliding"`` [-].
    collision_factor : float
        Prefactor of Q in ``"sliding"``: :data:`JENKINS_LOUGE_FACTOR` (default) or
        :data:`MAXWELLIAN_FACTOR` (the large-slip limit of ``"quadrature"``).

    Returns
    -------
    (s_ratio, d_ratio) : arrays, broadcast shape of the inputs
        S/N (odd, sign of the slip) and :math:`D/(N\sqrt T)` (even).

    Examples
    --------
    >>> s, d = flat_wall_ratios(50.0, e_w=0.85, mu_w=0.1, beta0_w=0.4, model="sliding")
    >>> round(float(s), 6)
    0.1
    """
    if model == "quadrature":  # one group of the frictional average (bumpy_and_flat_...)
        shape, group = quadrature_group(xi, e_w=e_w, mu_w=mu_w, beta0_w=beta0_w,
                                        contact_model=contact_model, spin_ratio=spin_ratio)
        s, d = wall_ratios(*group[:6], friction=True, n_psi=1, n_r=n_r, flat=True)
        return s.reshape(shape), d.reshape(shape)
    sr = 0.0 if spin_ratio is None else spin_ratio
    shape, (xi_f, e_f, mu_f, b0_f, sr_f) = broadcast_flat(xi, e_w, mu_w, beta0_w, sr)
    if model != "sliding":
        scale = contact_spread(contact_model, None if spin_ratio is None else sr_f, xi_f)
    if model == "sliding":
        sgn = xi_f / jnp.sqrt(xi_f * xi_f + sign_width * sign_width)
        s = mu_f * sgn
        q = collision_factor * (3.5 * mu_f * mu_f * (1.0 + e_f) - (1.0 - e_f))
        d = s * xi_f - q
    elif model == "sticking":
        s = (2.0 / 7.0) * (1.0 + b0_f) / (1.0 + e_f) * MAXWELLIAN_FACTOR * xi_f
        d = (1.0 - e_f) * MAXWELLIAN_FACTOR + (2.0 / 7.0) * (1.0 - b0_f * b0_f) * (
            xi_f * xi_f + (2.0 if scale is None else 2.0 * scale * scale)
        ) / ((1.0 + e_f) * np.sqrt(2.0 * np.pi))
    else:
        raise ValueError(
            f"unknown flat-wall model {model!r}; use 'quadrature', 'sliding' or 'sticking'"
        )
    return s.reshape(shape), d.reshape(shape)
