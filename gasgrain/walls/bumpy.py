r"""Bumpy moving boundaries: collision average over half-cylinder bumps (docs/physics.md §6.1).

Boundary identity (docs/physics.md §6, [C2] structure). In the wall frame let ``v`` be the slip of
the solids relative to the wall, ``N`` the normal stress on the wall, ``S`` the wall shear and
``D`` the rate of dissipation in wall collisions per unit area. The flux of fluctuation
energy *into the flow* is

.. math:: Q = S v - D,

with ``S`` signed like ``v`` (the wall force on the flow is :math:`-S` along the slip, so
:math:`S v \ge 0` is the work the slip does against the wall) and ``D >= 0``. This module
supplies :math:`S/N` and :math:`D/(N\sqrt T)` as functions of :math:`\xi = v/\sqrt T`.

Model ([R], the reconstruction of docs/physics.md §6.1; P1's explicit ``f_s``, ``b_s`` are
unknown [?]):
Maxwellian with mean slip ``v`` at the contact surface; half-cylinder bumps of diameter
``d_w`` and gap ``s`` whose contact normals lie in the plane (wall normal, slip) at angle
:math:`\psi`, uniformly for :math:`|\psi| \le \theta_b`,
:math:`\sin\theta_b = (d_w + s)/(d + d_w)`; normal restitution ``e_w``; optional bump
friction (Coulomb ``mu_w``, tangential restitution ``beta0_w``; Jenkins 1992 impulse law).
See :mod:`gasgrain.walls._collision` for the impulses and the quadrature.

References
----------
1. M. W. Richman, "Boundary conditions based upon a modified Maxwellian velocity distribution
   for flows of identical, smooth, nearly elastic spheres", Acta Mech. 75, 227 (1988).
2. M. W. Richman and C. S. Chou, "Boundary effects on granular shear flows of smooth disks",
   ZAMP 39, 885 (1988).
3. J. T. Jenkins, "Boundary conditions for rapid granular flow: flat, frictional walls",
   J. Appl. Mech. 59, 120 (1992). doi:10.1115/1.2899416
4. P1: Eqs. 15-16 (bumpy boundaries with large slip and bump friction).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._collision import broadcast_flat, wall_ratios
from ._contact import contact_spread


__all__ = [
    "bump_contact_angle",
    "slip_coefficient",
    "dissipation_coefficient",
    "bumpy_wall_ratios",
]

_SMALL_THETA = 1.0e-3


def bump_contact_angle(bump_diameter=1.0, bump_gap=0.5, d=1.0):
    r"""Largest contact angle :math:`\theta_b` on half-cylinder bumps [rad].

    .. math:: \sin\theta_b = \frac{d_w + s}{d + d_w}, \quad \text{clipped to } \pi/2,

    (docs/physics.md §6.1 [R]; Richman & Chou 1988). The clip applies once the gap lets a sphere
    touch the flat wall between bumps (:math:`s \ge d`); the gradient there is the one-sided
    (zero) one.

    Parameters
    ----------
    bump_diameter : array_like
        Bump diameter :math:`d_w` [m] (default ``d``; docs/physics.md §6.1: ``d_w = d`` [?]).
    bump_gap : array_like
        Gap :math:`s` between neighbouring bumps [m] (default ``0.5 d`` [?]).
    d : array_like
        Sphere diameter [m].

    Examples
    --------
    >>> round(float(bump_contact_angle(1.0, 0.0, 1.0)), 6)  # pi/6
    0.523599
    """
    # NumPy for plain numbers (a scene's set-up: no eager JAX operation, each of which compiles
    # a small program once per process), JAX for arrays and tracers (differentiable)
    xp = jnp if any(isinstance(a, jax.Array) for a in (bump_diameter, bump_gap, d)) else np
    x = (xp.asarray(bump_diameter, float) + bump_gap) / (xp.asarray(d, float) + bump_diameter)
    ok = x < 1.0
    return xp.where(ok, xp.arcsin(xp.where(ok, x, 0.5)), 0.5 * np.pi)


def slip_coefficient(theta_b):
    r"""Small-slip shear coefficient :math:`F(\theta_b)` of a frictionless bumpy wall.

    .. math::
        \frac{S}{N} = \sqrt{\frac{2}{\pi}}\,\frac{v}{\sqrt T}\,F(\theta_b) + O(v^3), \qquad
        F = \frac{\theta_b - \sin\theta_b\cos\theta_b}{\sin\theta_b}

    (docs/physics.md §6.1 [R]). F = 0.1812 at :math:`\theta_b = \pi/6`, 0.4693 at 0.848,
    :math:`\pi/2` at :math:`\pi/2`. For :math:`\theta_b < 10^{-3}` the series
    :math:`\tfrac23\theta_b^2 - \tfrac1{45}\theta_b^4` is used (finite gradient at 0).

    Examples
    --------
    >>> round(float(slip_coefficient(np.pi / 6)), 4)
    0.1812
    """
    th = jnp.asarray(theta_b, float)
    big = th > _SMALL_THETA
    ts = jnp.where(big, th, 1.0)
    exact = (ts - jnp.sin(ts) * jnp.cos(ts)) / jnp.sin(ts)
    series = (2.0 / 3.0) * th**2 - th**4 / 45.0
    return jnp.where(big, exact, series)


def dissipation_coefficient(theta_b):
    r""":math:`\theta_b/\sin\theta_b`: small-slip dissipation, bumpy wall over flat wall.

    .. math:: \frac{D}{N\sqrt T} = (1 - e_w)\sqrt{\frac{2}{\pi}}\,\frac{\theta_b}{\sin\theta_b}
        + O(v^2/T)

    (docs/physics.md §6.1 [R]); equals 1 at :math:`\theta_b = 0` (flat wall).
    """
    th = jnp.asarray(theta_b, float)
    return 1.0 / jnp.sinc(th / np.pi)


def quadrature_group(xi, *, e_w, theta_b, mu_w, beta0_w, contact_model="translational_only",
                     spin_ratio=None, n_quad=24):
    """``(shape, group)``: the inputs of the frictional large-slip average of
    :func:`bumpy_wall_ratios` as one group of ``walls._collision.joint_wall_ratios``
    (flat 1-D arrays, ``shape`` the broadcast shape of the inputs)."""
    sr = 0.0 if spin_ratio is None else spin_ratio
    shape, (xi_f, th_f, e_f, mu_f, b0_f, sr_f) = broadcast_flat(
        xi, theta_b, e_w, mu_w, beta0_w, sr)
    scale = contact_spread(contact_model, None if spin_ratio is None else sr_f, xi_f)
    return shape, (xi_f, th_f, e_f, mu_f, b0_f, scale, n_quad, False)


@functools.partial(
    jax.jit, static_argnames=("friction", "large_slip", "contact_model", "n_quad", "n_r"))
def bumpy_wall_ratios(
    xi,
    *,
    e_w,
    theta_b,
    mu_w=0.0,
    beta0_w=0.0,
    friction=False,
    large_slip=True,
    contact_model="translational_only",
    spin_ratio=None,
    n_quad=24,
    n_r=32,
):
    r"""Shear and dissipation ratios of a bumpy boundary at slip :math:`\xi = v/\sqrt T`.

    With an overbar for the mean over :math:`\psi \in [-\theta_b, \theta_b]`,
    :math:`a = \xi\sin\psi`, :math:`E_2(a) = (a^2+1)\Phi(a) + a\varphi(a)`,
    :math:`E_3(a) = (a^3+3a)\Phi(a) + (a^2+2)\varphi(a)` (docs/physics.md §6.1, [R]):

    .. math::
        \frac{S}{N} = \frac{\overline{E_2\sin\psi}}{\overline{E_2\cos\psi}}, \qquad
        \frac{D}{N\sqrt T} = \frac{1 - e_w}{2}\,
            \frac{\overline{E_3}}{\overline{E_2\cos\psi}},

    and :math:`\overline{E_2\cos\psi} = \tfrac12\,\mathrm{sinc}\,\theta_b
    (1 + \xi^2\sin^2\theta_b/3)` exactly. With ``friction=True`` the tangential impulse of
    each contact (Coulomb sliding / sticking with restitution ``beta0_w``, Jenkins 1992) adds
    to ``N``, ``S`` and ``D`` as in :mod:`gasgrain.walls._collision`; there ``D`` is the loss of
    translational plus rotational energy, and ``contact_model`` says whether the particles'
    spin fluctuation enters the pre-collision contact velocity (docs/physics.md §6.5, [R]).

    Parameters
    ----------
    xi : array_like
        Slip over thermal speed, :math:`v/\sqrt T` [-]; any sign; tested on [-50, 50].
    e_w : array_like
        Normal restitution of sphere-bump impacts, in (0, 1].
    theta_b : array_like
        Bump contact angle [rad], in [0, pi/2] (:func:`bump_contact_angle`).
    mu_w, beta0_w : array_like
        Bump Coulomb friction (>= 0) and tangential restitution (in [-1, 1]); used only with
        ``friction=True``.
    friction : bool (static)
        Add the frictional impulses. ``False`` traces no frictional term.
    contact_model : {"translational_only", "spin_fluctuation"} (static)
        Tangential contact velocity of the frictional impulses (``friction=True`` only;
        :func:`gasgrain.walls.contact_spread`). ``"translational_only"`` (default for now):
        the particle's spin is neglected, :math:`\mathbf g_t = \mathbf c_t`.
        ``"spin_fluctuation"``: the particle carries a Maxwellian spin fluctuation of
        rotational temperature :math:`\Theta = ` ``spin_ratio`` :math:`\times T` (zero mean
        spin), so the tangential contact velocity has variance
        :math:`(1 + \tfrac52\Theta/T)\,T` per component (Jenkins 1992; Jenkins & Louge
        1997; Lun 1991; docs/physics.md §6.5, [R]).
    spin_ratio : array_like, optional
        :math:`\Theta/T` >= 0, required by ``"spin_fluctuation"`` (e.g. the rotational
        temperature slaved to the translational one,
        :func:`gasgrain.closures.friction.rotational_temperature_ratio`).
    large_slip : bool (static)
        ``True``: the full collision average, valid at any slip. ``False``: the small-slip
        (Richman-type linear) boundary condition
        :math:`S/N = \xi\,\partial_\xi(S/N)|_0` and :math:`D/(N\sqrt T)` = its value at
        :math:`\xi = 0`; without friction these are
        :math:`\sqrt{2/\pi}\,\xi F(\theta_b)` and
        :math:`(1-e_w)\sqrt{2/\pi}\,\theta_b/\sin\theta_b`; with friction the slope and the
        constant are those of the frictional average at zero slip (forward-mode derivative).
    n_quad : int (static)
        Gauss–Legendre nodes in :math:`|\psi|` (on :math:`[0, \theta_b]`, both signs used).
        Relative error of the frictionless ratios below 2e-10 for :math:`|\xi| \le 50` at 24
        (4e-9 at 16, 2e-12 at 32; the integrand steepens near psi = 0 at large slip).
    n_r : int (static)
        Gauss–Legendre nodes in the tangential contact speed (friction only; see
        :func:`gasgrain.walls._collision.friction_terms`: relative error of the frictional terms
        about 2e-9 at 32 for ``mu_w >= 0.05``, 1.5e-6 at ``mu_w = 0.02``).

    Returns
    -------
    (s_ratio, d_ratio) : arrays, broadcast shape of the inputs
        ``s_ratio`` = S/N [-], odd in ``xi``, sign of the slip (the wall force on the flow is
        :math:`-N\,s` along the slip); ``d_ratio`` = :math:`D/(N\sqrt T)` [-], even, >= 0.

    Notes
    -----
    Limits (all checked in ``tests/walls``):

    - small slip: :math:`S/N \to \sqrt{2/\pi}\,\xi F(\theta_b)` and
      :math:`D/(N\sqrt T) \to (1-e_w)\sqrt{2/\pi}\,\theta_b/\sin\theta_b`
      (:func:`slip_coefficient`, :func:`dissipation_coefficient`);
    - large slip, frictionless: contacts at :math:`\psi < 0` vanish and
      :math:`E_2 \to a^2`, :math:`E_3 \to a^3` for :math:`\psi > 0`, so, with
      :math:`c = \cos\theta_b`,

      .. math::
          \frac{S}{N} \to \frac{2 - 3c + c^3}{\sin^3\theta_b}
              = \tan\frac{\theta_b}{2}\,\frac{2 + c}{1 + c}, \qquad
          \frac{D}{N\sqrt T\,|\xi|} \to \frac{1 - e_w}{2}\,\frac{S}{N},

      up to :math:`O(\xi^{-2})`; the limit grows monotonically from 0 at :math:`\theta_b = 0`
      to 2 at :math:`\pi/2`. Then :math:`D = \tfrac12(1 - e_w)\,S v` and
      :math:`Q = \tfrac12(1 + e_w)\,S v > 0`: a fast-slipping bumpy wall heats the flow.
    - ``mu_w -> 0`` recovers the frictionless ratios; ``theta_b = 0`` is the flat wall of
      :func:`gasgrain.walls.flat.flat_wall_ratios` (model ``"quadrature"``).

    With friction and large :math:`\mu_w\tan\theta_b` (around 1 and above) the frictional
    impulses on steep bump faces reduce ``N``; the ratios are meant for
    :math:`\mu_w\tan\theta_b \lesssim 0.5`.

    Examples
    --------
    >>> s, d = bumpy_wall_ratios(0.0, e_w=0.85, theta_b=np.pi / 6)
    >>> float(s), round(float(d), 4)  # (1 - e) sqrt(2/pi) (pi/6)/sin(pi/6)
    (0.0, 0.1253)
    """
    if friction and large_slip:  # one group of the frictional average (bumpy_and_flat_...)
        shape, group = quadrature_group(xi, e_w=e_w, theta_b=theta_b, mu_w=mu_w,
                                        beta0_w=beta0_w, contact_model=contact_model,
                                        spin_ratio=spin_ratio, n_quad=n_quad)
        s, d = wall_ratios(*group[:6], friction=True, n_psi=n_quad, n_r=n_r)
        return s.reshape(shape), d.reshape(shape)
    sr = 0.0 if spin_ratio is None else spin_ratio
    shape, (xi_f, th_f, e_f, mu_f, b0_f, sr_f) = broadcast_flat(
        xi, theta_b, e_w, mu_w, beta0_w, sr)

    if not large_slip and not friction:
        s = np.sqrt(2.0 / np.pi) * xi_f * slip_coefficient(th_f)
        d = (1.0 - e_f) * np.sqrt(2.0 / np.pi) * dissipation_coefficient(th_f)
        return s.reshape(shape), d.reshape(shape)

    if friction:
        scale = contact_spread(contact_model, None if spin_ratio is None else sr_f, xi_f)
    else:
        scale = None

    def ratios(x):
        return wall_ratios(x, th_f, e_f, mu_f, b0_f, scale, friction=friction, n_psi=n_quad,
                           n_r=n_r)

    if large_slip:
        s, d = ratios(xi_f)
    else:  # linearised about zero slip, with friction
        zero = jnp.zeros_like(xi_f)
        (_, d0), (slope, _) = jax.jvp(ratios, (zero,), (jnp.ones_like(xi_f),))
        s, d = slope * xi_f, d0
    return s.reshape(shape), d.reshape(shape)
