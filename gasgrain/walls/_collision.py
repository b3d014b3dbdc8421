r"""Maxwellian collision averages at a wall (private machinery for ``bumpy`` and ``flat``).

Conventions (PHYSICS.md §6, all [R] unless stated)
--------------------------------------------------
Wall frame; ``x`` = slip direction, ``y`` = wall normal pointing into the flow, ``z`` = the
third direction. The velocity of a particle at the contact surface is Maxwellian with mean
``(v, 0, 0)`` and variance ``T`` per component. Everything below is written with ``T = 1``:
velocities are in units of :math:`\sqrt{T}`, so the slip enters only through
:math:`\xi = v/\sqrt{T}`, and the averages are per unit :math:`n m T` (forces) or
:math:`n m T^{3/2}` (energy rates), with ``n`` the number density at contact (the common
factor cancels in the ratios).

A contact normal (bump centre to particle centre) lies in the ``x``-``y`` plane at angle
:math:`\psi` from the wall normal, :math:`\mathbf k = (-\sin\psi, \cos\psi, 0)`. The particle
approaches with normal speed :math:`w = -\mathbf c\cdot\mathbf k \sim N(a, 1)`,
:math:`a = \xi\sin\psi`; its tangential contact velocity has an in-plane component
:math:`g_1 = \mathbf c\cdot\mathbf t_1 \sim N(b, 1)`, :math:`b = \xi\cos\psi`,
:math:`\mathbf t_1 = (\cos\psi, \sin\psi, 0)`, and an out-of-plane component
:math:`g_2 = c_z \sim N(0, 1)`; ``w``, ``g1``, ``g2`` are independent. Particle spin is
neglected in the contact velocity (zero mean spin, and its fluctuations are not modelled).

Per collision (mass ``m``), the impulse on the particle is
:math:`m(1+e)w\,\mathbf k - m\,m_t\,\hat{\mathbf g}_t` with tangential impulse per unit mass
:math:`m_t = \min(\alpha|g_t|,\ \mu(1+e)w)`, :math:`\alpha = \tfrac27(1+\beta_0)`: sticking
(:math:`\alpha|g_t|\le\mu(1+e)w`, the ``(7/2) mu (1+e) c_n/(1+beta0)`` threshold of PHYSICS
§6.1) or Coulomb sliding. The kinetic energy (translation + rotation) lost per collision is
:math:`\tfrac12 m(1-e^2)w^2 + m(m_t|g_t| - \tfrac74 m_t^2)`; the tangential part is
:math:`\tfrac12 m_\mathrm{eff}(1-\beta_0^2)|g_t|^2` when sticking and
:math:`J_t|g_t| - J_t^2/(2m_\mathrm{eff})` when sliding, :math:`m_\mathrm{eff} = \tfrac27 m`,
:math:`J_t = m\,m_t` (the two agree on the switch, so the loss is continuous).

Collision rate per unit area and per unit normal-velocity interval is :math:`n w H(w)`, so
with a mean over the accessible contact angles written as an overbar:

.. math::
    N = \overline{(1+e)E_2\cos\psi - \sin\psi\,\langle w H m_t g_1/|g|\rangle},\quad
    S = \overline{(1+e)E_2\sin\psi + \cos\psi\,\langle w H m_t g_1/|g|\rangle},

    D = \overline{\tfrac12(1-e^2)E_3 + \langle w H (m_t|g| - \tfrac74 m_t^2)\rangle},

where :math:`E_k(a) = \langle w^k H(w)\rangle`. The ``w``-average of the frictional terms is
done in closed form (truncated Gaussian moments, split exactly at the stick/slip switch
:math:`w^* = \alpha|g|/(\mu(1+e))`), and so is the angle of :math:`g_t` (Bessel functions).
The integrand left for the Gauss–Legendre quadrature in :math:`|g_t|` is therefore smooth, and
the result is differentiable in every parameter without any smoothing of the switch (the
switch only moves the split point of an integral whose integrand is continuous there). The
``psi`` mean uses Gauss–Legendre nodes on ``[0, 1]`` scaled by ``theta_b`` and evaluated at
:math:`\pm\psi`.

Cost: ``B x 2 x n_psi x n_r`` evaluations of a few ``erf``/``exp``/Bessel calls per call with
friction (about 1.5e3 per wall face at the defaults), ``B x n_psi`` without. Compiling the
frictional path takes a few seconds on a 2-core CPU (once per static configuration).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jax.scipy.special import erf

from ._bessel import rice_densities


_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)
# Normal speeds above W_CAP (in units of sqrt(T)) never matter for |xi| <= ~900.
W_CAP = 1.0e3
_RICE_HALF_WIDTH = 9.0


@functools.lru_cache(maxsize=None)
def legendre_unit(n: int):
    """Gauss–Legendre nodes and weights on [0, 1] (weights sum to 1)."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    return 0.5 * (x + 1.0), 0.5 * w


def phi(z):
    """Standard normal density."""
    return _INV_SQRT_2PI * jnp.exp(-0.5 * z * z)


def e2_odd(a):
    r""":math:`E_2(a) - E_2(-a) = (a^2+1)\,\mathrm{erf}(a/\sqrt2) + 2a\varphi(a)` (exactly odd)."""
    return (a * a + 1.0) * erf(a / np.sqrt(2.0)) + 2.0 * a * phi(a)


def e3_even(a):
    r""":math:`E_3(a) + E_3(-a) = (a^3+3a)\,\mathrm{erf}(a/\sqrt2) + 2(a^2+2)\varphi(a)`."""
    return (a * a * a + 3.0 * a) * erf(a / np.sqrt(2.0)) + 2.0 * (a * a + 2.0) * phi(a)


def upper_moments(h, a):
    r""":math:`U_k = \int_h^\infty w^k \varphi(w - a)\,dw` for k = 1, 2, 3 (unit variance)."""
    z = h - a
    # = ndtr(-z). 1 - erf rather than erfc: XLA expands f64 erfc into ~180 ops (compile time),
    # erf is one op; the absolute error (< 3e-16) is what matters, every U_k enters sums
    # of O(1 + a^2) terms.
    q0 = 0.5 - 0.5 * erf(z / np.sqrt(2.0))
    pz = phi(z)
    j2 = q0 + z * pz
    j3 = (z * z + 2.0) * pz
    u1 = a * q0 + pz
    u2 = a * a * q0 + 2.0 * a * pz + j2
    u3 = a * a * a * q0 + 3.0 * a * a * pz + 3.0 * a * j2 + j3
    return u1, u2, u3


def friction_terms(a, b, e, mu, beta0, n_r):
    r"""Frictional contributions at one contact angle, averaged over the Maxwellian.

    Parameters
    ----------
    a, b : arrays, same shape
        Mean normal approach speed and mean in-plane tangential velocity [sqrt(T)].
    e, mu, beta0 : arrays of the same shape as ``a`` (or broadcastable, same rank)
        Normal restitution, Coulomb friction, tangential restitution of sticking contacts.
    n_r : int
        Gauss–Legendre nodes in the tangential speed :math:`r = |g_t|`.

    Returns
    -------
    (ft, dt) : arrays shaped like ``a``
        :math:`\langle w H(w)\, m_t g_1/|g|\rangle` and
        :math:`\langle w H(w)(m_t|g| - \tfrac74 m_t^2)\rangle`.

    Notes
    -----
    In polar coordinates :math:`(r, \varphi)` of :math:`g_t = (g_1, g_2)` the angle is
    integrated in closed form: the density of :math:`r` is Rice,
    :math:`r e^{-(r^2+b^2)/2} I_0(rb)`, and :math:`\langle\cos\varphi\,|\,r\rangle = I_1/I_0`
    (:func:`rice_densities`: power series at small :math:`rb`, Hankel's asymptotic series
    beyond, finite for any :math:`rb`). The
    normal speed is integrated in closed form as well (moments of the truncated Gaussian on
    :math:`[0, w^*]` = sliding and :math:`[w^*, \infty)` = sticking,
    :math:`w^* = \alpha r/(\mu(1+e))`). What is left, a smooth (analytic) function of ``r``,
    is integrated with Gauss–Legendre on
    :math:`[\max(0, \sqrt{b^2+1} - L - 1), \sqrt{b^2+1} + L]`, ``L = 9``
    (the Rice tail beyond is below 1e-17). Against a scipy ``quad`` reference (direct
    ``min`` of the two impulses, split at the switch) the relative error with ``n_r = 32`` is
    about 2e-9 for ``mu >= 0.05`` and 1.5e-6 at ``mu = 0.02`` (the switch then sits at small
    ``r``, where the frictional terms are themselves small); 1e-5 with ``n_r = 24``, below
    3e-9 with ``n_r = 48``.
    """
    t, w_r = legendre_unit(n_r)
    nd = jnp.ndim(a)
    t = jnp.asarray(t).reshape((1,) * nd + (-1,))
    a_, b_ = a[..., None], b[..., None]
    e_, mu_, be_ = (jnp.asarray(p)[..., None] for p in (e, mu, beta0))
    # the Rice density peaks near r = |b|; centre the interval on the smooth sqrt(b^2 + 1)
    centre = jnp.sqrt(b_ * b_ + 1.0)
    lo = jnp.maximum(centre - _RICE_HALF_WIDTH - 1.0, 0.0)
    span = centre + _RICE_HALF_WIDTH - lo
    r = lo + span * t  # > 0 at every Gauss node
    rice0, rice1 = rice_densities(r, b_)

    alpha = (2.0 / 7.0) * (1.0 + be_)
    c1 = mu_ * (1.0 + e_)  # Coulomb impulse per unit normal speed
    num = alpha * r
    inside = num < W_CAP * c1  # False where mu = 0: everything slides with zero impulse
    w_star = jnp.where(inside, num / jnp.where(inside, c1, 1.0), W_CAP)
    _, e2, e3 = upper_moments(jnp.zeros_like(a_), a_)  # half-line moments E_k(a)
    u1, u2, u3 = upper_moments(w_star, a_)  # sticking part, w > w*
    l2, l3 = e2 - u2, e3 - u3  # sliding part, w in [0, w*]
    mt = c1 * l2 + alpha * r * u1  # <w H m_t>_w
    diss = c1 * r * l2 - 1.75 * c1 * c1 * l3 + (alpha - 1.75 * alpha * alpha) * r * r * u1
    integrand = jnp.stack([rice1 * mt, rice0 * diss], axis=0)
    out = span[..., 0] * jnp.einsum("k...r,r->k...", integrand, jnp.asarray(w_r))
    return out[0], out[1]


def wall_average(xi, theta_b, e, mu, beta0, *, friction, n_psi, n_r):
    r"""Normal stress, shear and dissipation (units n m T, n m T^{3/2}) at slip ``xi``.

    ``xi, theta_b, e, mu, beta0`` are 1-D arrays of equal length ``B``. The mean over
    :math:`\psi\in[-\theta_b, \theta_b]` uses ``n_psi`` Gauss–Legendre nodes in
    :math:`t = |\psi|/\theta_b \in [0, 1]`; ``theta_b = 0`` (flat wall) is exact with any
    ``n_psi`` (pass ``n_psi=1``). Returns ``(N, S, D)``, each ``(B,)``.

    Differentiation: a ``jax.custom_jvp`` whose rule computes the elementwise partial
    derivatives in all the inputs with a nonzero tangent in one vectorised forward pass
    (``vmap`` of ``jvp`` over one-hot tangents; each output element depends only on the same
    element of each input) and returns their contraction with the tangents. The tangent map
    is then a few multiply-adds, so reverse mode transposes only those, and every outer
    transformation (``jvp``, ``vjp``, ``linearize`` with many tangents) traces and compiles
    the heavy graph once, as one forward-mode pass, instead of transforming it op by op.
    The derivatives are those of the same quadrature (exact, not approximated).
    """
    return _wall_average_cjvp(xi, theta_b, e, mu, beta0, friction, n_psi, n_r)


@functools.partial(jax.custom_jvp, nondiff_argnums=(5, 6, 7))
def _wall_average_cjvp(xi, theta_b, e, mu, beta0, friction, n_psi, n_r):
    return _wall_average(xi, theta_b, e, mu, beta0, friction, n_psi, n_r)


def _wall_average_jvp(friction, n_psi, n_r, primals, tangents):
    live = [k for k, t in enumerate(tangents) if not isinstance(t, SymbolicZero)]

    def f(*p):
        return _wall_average(*p, friction, n_psi, n_r)

    if not live:
        out = f(*primals)
        return out, tuple(jnp.zeros_like(o) for o in out)

    def along(onehot):
        tan = [jnp.zeros_like(p) for p in primals]
        for j, k in enumerate(live):
            tan[k] = onehot[j] * jnp.ones_like(primals[k])
        return jax.jvp(f, tuple(primals), tuple(tan))

    eye = jnp.eye(len(live), dtype=primals[0].dtype)
    out, jac = jax.vmap(along, out_axes=(None, 0))(eye)  # jac: 3 arrays (len(live), B)
    tan_out = tuple(
        functools.reduce(lambda acc, j: acc + g[j] * tangents[live[j]], range(1, len(live)),
                         g[0] * tangents[live[0]])
        for g in jac
    )
    return out, tan_out


_wall_average_cjvp.defjvp(_wall_average_jvp, symbolic_zeros=True)


def _wall_average(xi, theta_b, e, mu, beta0, friction, n_psi, n_r):
    """The quadrature of :func:`wall_average` (plain JAX, differentiated by its rule)."""
    t, wt = legendre_unit(n_psi)
    t = jnp.asarray(t)[None, :]
    wt = jnp.asarray(wt)[None, :]
    xi_, th_, e_ = xi[:, None], theta_b[:, None], e[:, None]
    psi = th_ * t
    sp, cp = jnp.sin(psi), jnp.cos(psi)
    a = xi_ * sp
    # Frictionless part (PHYSICS §6.1). N in closed form: E2(a) + E2(-a) = 1 + a^2, so
    # mean(E2 cos psi) = sinc(theta_b) (1 + xi^2 sin^2 theta_b / 3) / 2.
    sin_tb = jnp.sin(theta_b)
    n0 = 0.5 * jnp.sinc(theta_b / np.pi) * (1.0 + xi * xi * sin_tb * sin_tb / 3.0)
    s0 = 0.5 * jnp.sum(wt * e2_odd(a) * sp, axis=-1)
    d0 = 0.5 * jnp.sum(wt * e3_even(a), axis=-1)
    big_n = (1.0 + e) * n0
    big_s = (1.0 + e) * s0
    big_d = 0.5 * (1.0 - e * e) * d0
    if friction:
        b = xi_ * cp
        mu_, be_ = mu[:, None, None], beta0[:, None, None]
        # contacts at +psi (index 0) and -psi (index 1), in one call
        ft, dt = friction_terms(
            jnp.stack([a, -a], axis=1), jnp.stack([b, b], axis=1), e_[:, None], mu_, be_, n_r
        )
        fp, fm, dp, dm = ft[:, 0], ft[:, 1], dt[:, 0], dt[:, 1]
        big_n = big_n - 0.5 * jnp.sum(wt * sp * (fp - fm), axis=-1)
        big_s = big_s + 0.5 * jnp.sum(wt * cp * (fp + fm), axis=-1)
        big_d = big_d + 0.5 * jnp.sum(wt * (dp + dm), axis=-1)
    return big_n, big_s, big_d


def broadcast_flat(*args):
    """Broadcast to a common shape, cast to float, ravel; returns (shape, flat arrays)."""
    arrs = [jnp.asarray(x) for x in args]
    arrs = [x if jnp.issubdtype(x.dtype, jnp.inexact) else x.astype(float) for x in arrs]
    arrs = jnp.broadcast_arrays(*arrs)
    shape = arrs[0].shape
    return shape, [x.reshape(-1) for x in arrs]
